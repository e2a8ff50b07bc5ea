"""The rigid six-bar table on a second geometry (studies/sixbar_large.yaml), which does not reach the
default +-1.9 rad: its reach against an independent closed-form construction, then the study swept
and controlled end to end through the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from fbl_cli.cli.main import main
from fbl_cli.control.plant import pose_tables
from fbl_cli.control.rigid import REACH_MARGIN, rigid_reach
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema.load import load_study

from reference_sixbar import RigidSixBar

STUDY = Path(__file__).resolve().parents[1] / "studies" / "sixbar_large.yaml"


@pytest.fixture(scope="module")
def large():
    return load_study(STUDY)


def _circle_intersections(c1, r1, c2, r2):
    """Both intersections of two circles (centre, radius), or None."""
    d = np.hypot(*(c2 - c1))
    x = (r1 ** 2 - r2 ** 2 + d ** 2) / (2 * d)
    h2 = r1 ** 2 - x ** 2
    if h2 < 0:
        return None
    u = (c2 - c1) / d
    n = np.array([-u[1], u[0]])
    return c1 + x * u + math.sqrt(h2) * n, c1 + x * u - math.sqrt(h2) * n


def motor_angle_along_the_branch(study, coupler_angles):
    """The rigid six-bar's motor angle q as a function of the coupler angle theta2 (which rises monotonically
    along the driven branch), by two circle intersections each, with no multibody model and no Newton.

    With theta2 given, C = A + b e(theta2), so A is where the circle |A - O_a| = a meets |A - (O_c - b e)| = c
    (the solution above the base); M = A + b e / 2; R is on the circle of radius r about O_r = 0 at distance
    r1 from M. q is measured from +y toward +x; at the toggle (theta2 = 0, q = 0) two branches cross, and the
    one taken is the one on which q and theta2 rise together, followed by linear extrapolation from the two
    previous solutions. NaN where the loops cannot close.
    """
    L, base = study.links, study.base.length
    Oa, Oc = np.array([-base / 2, 0.0]), np.array([base / 2, 0.0])
    q_prev, slope, th_prev, out = 0.0, None, 0.0, []
    for th in coupler_angles:
        e = np.array([math.cos(th), math.sin(th)])
        ends = _circle_intersections(Oa, L.a.length, Oc - L.b.length * e, L.c.length)
        if ends is None:
            out.append(np.nan)
            continue
        A = max(ends, key=lambda p: p[1])
        M = A + L.b.length * e / 2
        Rs = _circle_intersections(np.zeros(2), L.r.length, M, L.r1.length)
        if Rs is None:
            out.append(np.nan)
            continue
        qs = [math.atan2(R[0], R[1]) for R in Rs]
        if slope is None:
            q_new = max(qs)  # leaving the toggle: the branch with q > 0 for theta2 > 0
        else:
            q_new = min(qs, key=lambda q: abs(q - q_prev - slope * (th - th_prev)))
        if th > th_prev:
            slope = (q_new - q_prev) / (th - th_prev)
        q_prev, th_prev = q_new, th
        out.append(q_new)
    return np.array(out)


def test_rigid_reach_is_the_fold_of_the_closed_form_branch(large):
    """The closed form's largest q along the branch (1.8469 rad, past the crank's own turning point near
    1.72 rad, where a crank-parametrised search stops): the march stops within one 0.01 rad step below it.
    The thesis's geometry reaches past 1.9 rad."""
    theta = np.linspace(0.0, math.pi, 20001)
    q = motor_angle_along_the_branch(large, theta)
    reach = float(np.nanmax(q))
    assert 1.80 < reach < 1.90
    marched = rigid_reach(large, 1.9)
    assert reach - 0.0101 <= marched <= reach
    assert rigid_reach(load_study(STUDY.parent / "thesis.yaml"), 1.9) == pytest.approx(1.9)


def test_the_table_of_a_geometry_short_of_the_default_range_ends_inside_its_reach(large):
    """pose_tables shortens the table to the reach less REACH_MARGIN, and what it holds is the rigid six-bar's
    V'(q) (virtual work of the independent reference, where its crank parametrisation holds)."""
    table = pose_tables(large)
    assert table.success
    assert table.q_max == pytest.approx(rigid_reach(large, 1.9) - REACH_MARGIN)
    assert table.q_max > math.pi / 2  # covers the move
    ref = RigidSixBar.of_study(large)
    for q in (0.4, 1.0, 1.5):
        assert table.gravity_torque(q) == pytest.approx(ref.dV(q), rel=2e-3, abs=1e-5)


def _invoke(*args):
    try:
        runner = CliRunner(mix_stderr=False)
    except TypeError:
        runner = CliRunner()
    return runner.invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_second_sixbar_swept_with_the_rigid_torque_of_virtual_work(large, tmp_path):
    """`fbl sweep` on the second geometry: both configurations ok, ranked; the all-rigid one's driving torque
    away from the toggle is the independent reference's J qdd + J'/2 qd^2 + V' (0.5 % of its peak, as for the
    thesis in test_mechanism; near q = 0 the r1 spring's mechanism mode, which a 1-DOF model lacks, adds to it)."""
    out = tmp_path / "sweep"
    result = _invoke("sweep", STUDY, "--patterns", "RRR-RR,FFR-RR", "-o", out, "-j", "1")
    assert result.exit_code == 0, result.output
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["status"]) == ["ok", "ok"]
    rigid = next(p for p in (out / "configs").iterdir() if p.name.startswith("RRR-RR"))
    f = pd.read_csv(rigid / "timeseries.csv")
    t, got = f["time [s]"].to_numpy(), f["driving_torque [N m]"].to_numpy()
    q, qd, qdd = Reference.from_schema(large.reference).evaluate(t)
    away = (np.abs(q) > 0.1) & (np.arange(len(t)) % 10 == 0)  # every 7 ms: the reference is slow
    ref = RigidSixBar.of_study(large)
    expected = np.array([ref.driving_torque(*x) for x in zip(q[away], qd[away], qdd[away])])
    assert np.max(np.abs(got[away] - expected)) < 0.005 * np.max(np.abs(expected))  # 0.49 % measured


def test_second_sixbar_controlled_end_to_end(tmp_path):
    """`fbl control -c designed` on the second geometry: the table shortened to its reach, the loop ok, tracking
    the quarter turn and back, and on the home branch (the coupler back at its home angle)."""
    out = tmp_path / "control"
    result = _invoke("control", STUDY, "-c", "designed", "-o", out, "-q", "--no-margins")
    assert result.exit_code == 0, result.output
    summary = pd.read_csv(out / "control_summary.csv")
    row = summary.set_index("controller").loc["designed"]
    assert row["status"] == "ok", row["message"]
    f = pd.read_csv(out / "designed_timeseries.csv")
    assert f["motor_angle [rad]"].max() == pytest.approx(math.pi / 2, abs=0.05)
    assert f["motor_angle [rad]"].iloc[-1] == pytest.approx(0.0, abs=0.01)
    assert f["coupler_angle [rad]"].iloc[-1] == pytest.approx(0.0, abs=0.01)
    assert json.loads((out / "control.json").read_text())


def test_one_angle_reads_the_table_piece_it_lies_in(large):
    """A controller reads the table one angle at a time, which evaluates only the piece the angle lies in: the same
    value, bit for bit, as that angle read among others (every piece evaluated, then chosen), in each piece (below
    -guard, the bridge across the toggle, above +guard) and held beyond the table's ends."""
    tables = pose_tables(large)
    g, top = tables.guard, tables.q_max
    angles = np.array([-top - 0.1, -top, -0.5 * top, -1.5 * g, -g, -0.5 * g, 0.0, 0.5 * g, g, 1.5 * g, 0.5 * top,
                       top + 0.1])
    for name in ("coupler_angle", "gravity_torque"):
        together = tables.at(name, angles)
        alone = [tables.at(name, float(q)) for q in angles]
        assert all(isinstance(v, float) for v in alone)
        assert np.array_equal(np.array(alone), together), name
        assert np.array_equal([tables.slope(name, float(q)) for q in angles], tables.slope(name, angles)), name
