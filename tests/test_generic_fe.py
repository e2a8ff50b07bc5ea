"""Finite-element (``model: fe``) links of the generic `mechanism:` form, against beam theory and the LPM.

References computed independently of fbl in ``reference_beams``: the inextensible elastica's tip under a dead
load (elliptic-integral quadrature) and the Euler-Bernoulli clamped-free frequencies; and the same study's
LPM run, a second discretisation of the same beam.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from fbl_cli.cli.main import main
from fbl_cli.dynamics.history import deflection_columns, drawing
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.dynamics.modes import run_modes
from fbl_cli.dynamics.static_load import run_statics
from fbl_cli.mechanism import build
from fbl_cli.schema import Study
from fbl_cli.schema.load import load_study
from tests.reference_beams import clamped_free_frequencies, elastica_tip

ROOT = Path(__file__).resolve().parents[1]
CANTILEVER = ROOT / "studies" / "cantilever_statics.yaml"
ARM = ROOT / "studies" / "flexible_arm.yaml"
SLIDER_CRANK = ROOT / "studies" / "slider_crank_flexible.yaml"
# the arm's section for EA (its EI and mass stay the study's bending_stiffness and mass_per_length)
ARM_SECTION = {"width": 0.02, "thickness": 0.02, "youngs_modulus": 7e10}


def _with_link(study: Study, index: int, **update) -> Study:
    links = list(study.mechanism.links)
    links[index] = links[index].model_copy(update=update)
    return study.model_copy(update={"mechanism": study.mechanism.model_copy(update={"links": tuple(links)})})


def _rotation(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart by default
        return CliRunner()


def _tip(result) -> tuple[float, float]:
    assert result.success, result.message
    return -result.values["tip_y [m]"], 1.0 - result.values["tip_x [m]"]


@functools.lru_cache(maxsize=None)
def _fe_cantilever(elements: int):
    """The cantilever statics study solved with its link as `elements` FE elements (once per count: the 20-element
    solution serves two tests)."""
    return run_statics(_with_link(load_study(CANTILEVER), 0, model="fe", elements=elements))


def test_cantilever_statics_fe_against_the_elastica_and_the_lpm():
    """P L^2 / EI = 3 (the study's 8 N on a 1 m strip): FE tip drop within 2e-4 L of the elastica's 0.6033 L at
    20 elements (measured +1.3e-4 L), shortening within 1e-4 L, error 4x smaller from 10 to 20 elements
    (O(h^2)); the 20-unit LPM is 5.2e-4 L stiff, the FE soft: the elastica lies between them, 6.5e-4 L apart."""
    study = load_study(CANTILEVER)
    EI = 200e9 * 0.02 * 0.002 ** 3 / 12
    drop, shortening, _ = elastica_tip(8.0 * 1.0 ** 2 / EI)
    fe10, fe20 = _tip(_fe_cantilever(10)), _tip(_fe_cantilever(20))
    lpm20 = _tip(run_statics(study))
    assert fe20[0] == pytest.approx(drop, abs=2e-4)
    assert fe20[1] == pytest.approx(shortening, abs=1e-4)
    assert (fe10[0] - drop) / (fe20[0] - drop) == pytest.approx(4.0, rel=0.1)
    assert lpm20[0] < drop < fe20[0] and fe20[0] - lpm20[0] < 1e-3


def test_fe_statics_shape_is_read_at_the_nodes():
    """The deformed shape of an FE link lists its 21 nodes (arc lengths 0, 0.05, ... 1 m), the last at the tip
    point; the nodes' polyline keeps the beam's 1 m length to 5e-5 m (an inextensible elastica with EA/P = 1e6:
    measured 6e-7 m; read at the piece boundaries, carried rigidly by the nodes, it was 4.2e-4 m long)."""
    result = _fe_cantilever(20)
    assert result.success, result.message
    shape = result.to_frame()
    assert shape["arc_length [m]"].to_numpy() == pytest.approx(np.linspace(0.0, 1.0, 21))
    tip = shape.iloc[-1]
    assert (tip["x [m]"], tip["y [m]"]) == pytest.approx((result.values["tip_x [m]"], result.values["tip_y [m]"]))
    xy = shape[["x [m]", "y [m]"]].to_numpy()
    assert np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() == pytest.approx(1.0, abs=5e-5)


@pytest.mark.parametrize("mass_matrix, f1_bound, f2_bound", [("consistent", 3e-4, 4e-3), ("lumped", 2e-3, 1e-2)])
def test_arm_clamped_free_frequencies_fe_against_euler_bernoulli(mass_matrix, f1_bound, f2_bound):
    """The flexible arm, hub held by its driver, through ``run_modes``: FE f1 low at O(h^2) (4x per doubling) with
    both element masses; measured at 10 and 20 elements, consistent f1 -0.073 / -0.018 %, f2 +1.09 / +0.28 %;
    lumped f1 -0.65 / -0.16 %, f2 -2.8 / -0.73 %."""
    exact = clamped_free_frequencies(14000.0, 1.2, 10.0, 2)
    errors = []
    for elements in (10, 20):
        study = _with_link(load_study(ARM), 0, model="fe", elements=elements, mass_matrix=mass_matrix, **ARM_SECTION)
        result = run_modes(study, None, 0.0, 3)
        assert result.success and result.modes.stable, result.message
        frame = result.to_frame()
        f = frame.loc[frame["kind"] == "oscillatory", "natural_frequency [Hz]"].to_numpy()[:2]
        errors.append(f / exact - 1)
    assert -f1_bound < errors[1][0] < 0 and abs(errors[1][1]) < f2_bound
    assert errors[0][0] / errors[1][0] == pytest.approx(4.0, rel=0.1)


def test_fe_link_builds_nodes_elements_and_sensors():
    """The rod as 8 beam elements: 9 node bodies (its pins are end nodes), 8 elements, no LPM springs; a node
    at mid-span, so its deflection sensor and the mid-span one read the same point; the drawing's points are the
    nodes."""
    study = _with_link(load_study(SLIDER_CRANK), 1, model="fe", elements=8)
    built = build(study)
    assert built.links["rod"].bodies == [f"rod.{k}" for k in range(9)]
    assert [b.name for b in built.model.beams] == [f"rod.e{k}" for k in range(8)]
    assert not [s for s in built.model.rotational_springs if s.name.startswith("rod.")]
    assert built.deflection_sensors["rod"] == [f"rod_deflection_{k}" for k in range(1, 8)]
    assert {"rod_mid_deflection", "rod_tip_deflection"} <= {s.name for s in built.sensors}
    draw = drawing(built)  # drawn pin to pin through the nodes, each inner node with its own deflection column
    rows = np.flatnonzero(draw.point_chain == draw.chain_names.index("rod"))
    q0 = built.model.initial_coordinates()
    drawn = [q0[3 * b:3 * b + 2] + _rotation(q0[3 * b + 2]) @ at for b, at in zip(draw.point_body[rows],
                                                                                 draw.point_local[rows])]
    assert np.array(drawn) == pytest.approx(np.stack([np.linspace(0.05, 0.2, 9), np.zeros(9)], -1), abs=1e-12)
    columns = deflection_columns(built)
    assert [columns[c] if c >= 0 else None for c in draw.point_node[rows]] == \
        [None] + [f"rod_deflection_{k} [m]" for k in range(1, 8)] + [None]


def test_slider_crank_with_an_fe_rod_through_the_cli(tmp_path):
    """`fbl simulate` with the rod ``model: fe`` (8 elements): exit 0, its files; the rod's mid-span deflection
    peak within 2 % of the 8-unit LPM's (measured 0.5 %: 1.132e-4 m vs 1.138e-4 m), every sample within 3 % of
    that peak (measured 1.0 %), the driving torque's peak within 1 %."""
    data = yaml.safe_load(SLIDER_CRANK.read_text(encoding="utf-8"))
    data["mechanism"]["links"][1].update(model="fe", elements=8)
    path, out = tmp_path / "fe.yaml", tmp_path / "out"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    result = _runner().invoke(main, ["simulate", str(path), "-o", str(out), "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert {"timeseries.csv", "metrics.json", "torque.png"} <= {p.name for p in out.iterdir()}
    fe = pd.read_csv(out / "timeseries.csv")
    lpm = run_inverse_dynamics(load_study(SLIDER_CRANK))
    assert lpm.success, lpm.message
    w_fe, w_lpm = fe["rod_mid_deflection [m]"].to_numpy(), lpm.frame["rod_mid_deflection [m]"].to_numpy()
    assert len(w_fe) == len(w_lpm)
    peak = np.abs(w_lpm).max()
    assert np.abs(w_fe).max() == pytest.approx(peak, rel=0.02)
    assert np.abs(w_fe - w_lpm).max() < 0.03 * peak
    assert np.array_equal(fe["rod_deflection_4 [m]"].to_numpy(), w_fe)
    torque = "driving_torque [N m]"
    assert np.abs(fe[torque]).max() == pytest.approx(np.abs(lpm.frame[torque]).max(), rel=0.01)


@pytest.mark.parametrize("change, needles", [
    ({"elements": 0}, ["elements", "greater than or equal to 1"]),
    ({"model": "beam"}, ["model", "'lpm' or 'fe'"]),
    ({"model": "fe", "youngs_modulus": None, "bending_stiffness": 3.73}, ["rod", "model fe needs the section"]),
])
def test_bad_fe_input_is_one_line_exit_2_nothing_written(tmp_path, change, needles):
    data = yaml.safe_load(SLIDER_CRANK.read_text(encoding="utf-8"))
    data["mechanism"]["links"][1].update(change)
    data["mechanism"]["links"][1] = {k: v for k, v in data["mechanism"]["links"][1].items() if v is not None}
    path, out = tmp_path / "bad.yaml", tmp_path / "out"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    result = _runner().invoke(main, ["simulate", str(path), "-o", str(out), "-q"], catch_exceptions=False)
    errors = [ln for ln in result.stderr.splitlines() if ln.lower().startswith("error")]
    assert result.exit_code == 2 and len(errors) == 1, result.stderr
    for needle in needles:
        assert needle in errors[0]
    assert not out.exists()


def test_link_model_at_its_defaults_leaves_the_dump_alone():
    """``model: lpm``, ``elements: 10`` and ``mass_matrix: consistent`` written out dump as a link without them
    (the study hash is unchanged); an FE link keeps the keys it changes and round-trips."""
    study = load_study(SLIDER_CRANK)
    explicit = _with_link(study, 1, model="lpm", elements=10, mass_matrix="consistent")
    assert explicit.model_dump(mode="json") == study.model_dump(mode="json")
    assert not {"model", "elements", "mass_matrix"} & set(study.model_dump(mode="json")["mechanism"]["links"][1])
    fe = _with_link(study, 1, model="fe", elements=8, mass_matrix="lumped")
    dumped = fe.model_dump(mode="json")["mechanism"]["links"][1]
    assert (dumped["model"], dumped["elements"], dumped["mass_matrix"]) == ("fe", 8, "lumped")
    assert Study.model_validate(fe.model_dump(mode="json")) == fe
