"""fbl animate and the coordinate history it reads (analysis.history): what is stored, how it is drawn, the CLI.

One cheap inverse-dynamics run (small study: 4 LPM units, 0.15 s) is shared; animations use a
few frames.
"""

from __future__ import annotations

import gc
import json
import re

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from PIL import Image

from fbl_cli.output import animation as an
from fbl_cli.output import dynamics_report as report
from fbl_cli.output import files
from fbl_cli.output import sweep_store as sr
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.dynamics.modes import run_modes
from fbl_cli.sweep.grid import define_sweep
from fbl_cli.dynamics.history import (MAX_BYTES, MotionHistory, body_points, decimation, magnified_points,
                                      motion_history)
from fbl_cli.sweep.worker import run_configuration
from fbl_cli.sweep.run import run_sweep
from fbl_cli.cli.main import main
from fbl_cli.schema.load import load_study, study_hash
from fbl_cli.mechanism import build
from small_study import small_study_dict


@pytest.fixture(scope="module")
def study_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "small.yaml"
    path.write_text(yaml.safe_dump(small_study_dict()), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def study(study_path):
    return load_study(study_path)


@pytest.fixture(scope="module")
def run(study):
    result = run_inverse_dynamics(study, "FFF-FF")
    assert result.success, result.message
    return result


def _frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


# ---------------------------------------------------------------- the stored history


def test_history_keeps_the_run_and_names_every_node(run):
    h = run.history
    assert h.pattern == "FFF-FF" and h.every == 1 and h.signal_name == "driving_torque [N m]"
    np.testing.assert_array_equal(h.t, run.frame["time [s]"].to_numpy())
    assert h.q.dtype == np.float32 and h.deflection.dtype == np.float32
    sensors = [c for c in run.frame.columns if re.match(r"^(a|b|c|r|r1)_deflection_\d+ \[m\]$", c)]
    assert list(h.deflection_names) == sensors  # every LPM node of the five flexible links
    np.testing.assert_allclose(h.deflection, run.frame[sensors].to_numpy(), rtol=1e-6, atol=1e-12)
    assert h.drawing.chain_names == ("a", "b", "c", "r", "r1")
    assert sorted(h.drawing.point_node[h.drawing.point_node >= 0]) == list(range(len(sensors)))


def test_drawn_nodes_are_the_sensors_nodes(run):
    """Each drawn node's offset from its link's chord, recomputed from the stored coordinates, is the stored
    deflection: the drawing puts each deflection on the node the sensor measured."""
    h, drw = run.history, run.history.drawing
    worst, largest = 0.0, 0.0
    for k in range(0, len(h.t), 10):
        pts = body_points(drw, h.q[k])
        for idx in drw.chains():
            p0, p1 = pts[idx[0]], pts[idx[-1]]
            e = (p1 - p0) / np.linalg.norm(p1 - p0)
            offset = (pts[idx] - p0) @ np.array([-e[1], e[0]])  # the six-bar's links are straight in the build pose
            node = drw.point_node[idx]
            d = np.where(node >= 0, h.deflection[k][node.clip(0)], 0.0)
            worst = max(worst, float(np.max(np.abs(offset - d))))
            largest = max(largest, float(np.max(np.abs(d))))
    assert largest > 1e-5 and worst < 5e-8  # float32 coordinates: ~1e-8 m


@pytest.mark.parametrize("magnify", [1.0, 300.0])
def test_magnified_nodes_sit_k_times_their_deflection_off_the_chord(run, magnify):
    h, drw = run.history, run.history.drawing
    k = int(np.argmax(np.max(np.abs(h.deflection), axis=1)))
    pts = magnified_points(drw, h.q[k], h.deflection[k], magnify)
    base = body_points(drw, h.q[k])
    for idx in drw.chains():
        p0, p1 = pts[idx[0]], pts[idx[-1]]
        np.testing.assert_array_equal([p0, p1], base[[idx[0], idx[-1]]])  # pins are not moved
        e = (p1 - p0) / np.linalg.norm(p1 - p0)
        node = drw.point_node[idx]
        expected = np.where(node >= 0, magnify * h.deflection[k][node.clip(0)], 0.0)
        np.testing.assert_allclose((pts[idx] - p0) @ np.array([-e[1], e[0]]), expected, atol=5e-8)
    if magnify == 1.0:
        np.testing.assert_array_equal(pts, base)


def test_decimation_keeps_a_2_s_run_under_a_megabyte(study, tmp_path):
    """The thesis step (0.7 ms) over 2 s, all links flexible at the thesis's LPM counts: every 4th sample."""
    data = small_study_dict()
    for name, units in {"a": 20, "b": 16, "c": 20, "r": 16, "r1": 10}.items():
        data["links"][name]["lpm_units"] = units
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(data))
    built = build(load_study(path), "FFF-FF")
    n, samples = built.model.n_coordinates, 2858
    names = [f"{s} [m]" for ss in built.deflection_sensors.values() for s in ss]
    t = np.arange(samples) * 7e-4
    rng = np.random.default_rng(1)
    q = np.tile(built.model.initial_coordinates(), (samples, 1)) + 1e-3 * rng.standard_normal((samples, n))
    frame = pd.DataFrame({"time [s]": t, "driving_torque [N m]": np.sin(t),
                          **{c: 1e-5 * rng.standard_normal(samples) for c in names}})
    h = motion_history(built, t, q, frame)
    width = n + len(names) + 1
    assert decimation(samples, width) == h.every == 4 and width == 264 + 83 + 1  # r1: 11 nodes, the slide one too
    assert len(h.t) * width * 4 <= MAX_BYTES and h.t[-1] == t[-1]  # the last sample is always kept
    path = files.write_npz(h.to_arrays(), tmp_path / "coordinates.npz")
    assert path.stat().st_size < MAX_BYTES
    with np.load(path) as stored:
        back = MotionHistory.from_arrays(stored)
    np.testing.assert_array_equal(back.q, h.q)
    assert back.every == 4 and back.deflection_names == h.deflection_names


def test_nice_factor_and_auto_magnify(run):
    assert [an.nice_factor(x) for x in (0.3, 1.0, 7.0, 19.9, 20.0, 3.4e4)] == [1.0, 1.0, 5.0, 10.0, 20.0, 2e4]
    h = run.history
    k = an.auto_magnify(h)
    drawn = k * float(np.max(np.abs(h.deflection)))
    share = drawn / an.size(h.drawing, h.q[0])
    assert an.DEFLECTION_SHARE / 2.5 < share <= an.DEFLECTION_SHARE  # a round factor at most the share


# ---------------------------------------------------------------- the command


def test_cli_animates_a_simulate_run(study_path, tmp_path):
    out = tmp_path / "sim"
    runner = CliRunner()
    res = runner.invoke(main, ["simulate", str(study_path), "-p", "FFR-RR", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "coordinates.npz").is_file() and "coordinates.npz" in res.output
    res = runner.invoke(main, ["animate", str(out), "--magnify", "250", "--frames", "3"])
    assert res.exit_code == 0, res.output
    assert "deflection x 250 (given)" in res.output
    gif, html = out / "animation.gif", out / "animation.html"
    assert _frames(gif) == 3
    text = html.read_text(encoding="utf-8")
    assert text.count("data:image/png;base64") == 3  # every frame embedded
    assert "deflection from each link's chord x 250" in text
    # offline: matplotlib's player links Font Awesome from a CDN; the page has no network address and
    # draws each of the player's icons as text instead
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", text, re.I), "a network address"
    icons = set(re.findall(r'class="fa fa-([a-z-]+)', text))
    assert icons and all(f".fa-{name}::before" in text for name in icons), icons


def test_the_key_counts_lpm_units_as_the_study_does(run):
    from fbl_cli.dynamics.history import drawing

    assert an.link_key(run.history.drawing) == {n: f"link {n}: 4 LPM units" for n in ("a", "b", "c", "r")} | {
        "r1": "link r1: 4 LPM units, 5 nodes"}  # small study: lpm_units 4; r1's halves meet at a node
    thesis = drawing(build(load_study("studies/thesis.yaml"), "FFR-RF"))
    assert an.link_key(thesis) == {"a": "link a: 20 LPM units", "b": "link b: 16 LPM units", "c": "link c: rigid",
                                   "r": "link r: rigid", "r1": "link r1: 10 LPM units, 11 nodes"}


@pytest.mark.filterwarnings("ignore:Animation was deleted without rendering")
def test_the_title_states_the_factor_time_and_torque(run):
    h = run.history
    anim = an.motion_animation(h, 250.0, 3, an.motion_title(h, 250.0))
    fig = anim._fig
    mech, signal = fig.axes[0], fig.axes[1]
    assert "x 250" in mech.get_title() and "pattern FFF-FF" in mech.get_title()
    anim._func(2)
    stamp = [t.get_text() for t in mech.texts][0]
    assert stamp.startswith(f"t = {h.t[-1]:6.3f} s") and "driving torque" in stamp and "N m" in stamp
    assert signal.get_ylabel() == "driving torque [N m]" and signal.get_xlabel() == "time [s]"
    nodes = [ln for ln in mech.lines if ln.get_marker() == "o" and ln.get_markersize() < 3][0]
    assert len(nodes.get_xdata()) == len(h.deflection_names)  # every LPM node drawn
    plt.close(fig)
    del anim, fig
    gc.collect()  # drawn by hand, never saved: matplotlib warns when it goes


def test_cli_animates_a_sweep_configuration(study, tmp_path):
    out = tmp_path / "sweep"
    definition = define_sweep(study, "FFR-RR,RRR-RR")
    result = run_sweep(definition, sr.SweepFolder(out), lambda ts, cb: [cb(run_configuration(t)) for t in ts])
    assert result.success
    table, ranking, _ = sr.write_sweep(out, result, study_hash(study), "local", 1)
    best = table.loc[ranking.best, "config"]
    tasks = definition.tasks
    assert all((out / "configs" / t.key / "coordinates.npz").is_file() for t in tasks)
    runner = CliRunner()
    res = runner.invoke(main, ["animate", str(out), "--pattern", "FFR-RR", "--frames", "2"])
    assert res.exit_code == 0, res.output
    key = next(t.key for t in tasks if t.pattern == "FFR-RR")
    assert _frames(out / "configs" / key / "animation.gif") == 2
    res = runner.invoke(main, ["animate", str(out), "--frames", "2", "-o", str(tmp_path / "best.gif")])
    assert res.exit_code == 0, res.output  # by default the recommended configuration
    assert f"animated {table.loc[ranking.best, 'pattern']} from {out / 'configs' / best}" in res.output
    assert _frames(tmp_path / "best.gif") == 2 and (tmp_path / "best.html").is_file()


def test_cli_animates_mode_shapes(study, tmp_path):
    result = run_modes(study, "FFR-RR", 0.5, count=3)
    files.write_npz(an.mode_shapes(result, 3).to_arrays(), tmp_path / "mode_shapes.npz")
    res = CliRunner().invoke(main, ["animate", str(tmp_path), "--frames", "4"])
    assert res.exit_code == 0, res.output
    assert "animated 3 mode shapes of FFR-RR" in res.output and _frames(tmp_path / "mode_shapes.gif") == 4
    html = (tmp_path / "mode_shapes.html").read_text()
    assert html.count("data:image/png;base64") == 4


@pytest.mark.filterwarnings("ignore:Animation was deleted without rendering")
def test_mode_animation_swings_each_point_by_its_linear_displacement(study):
    result = run_modes(study, "FFR-RR", 0.5, count=2)
    shapes = an.mode_shapes(result, 2)
    anim = an.mode_animation(shapes, 4)  # phases 0, 1, 0, -1
    anim._func(1)
    drw = shapes.drawing
    base = body_points(drw, shapes.q)
    h = 1e-7
    for panel, k in zip(anim._fig.axes, range(2)):
        lines = [ln for ln in panel.lines if ln.get_color() != "0.8" and ln.get_linestyle() == "-"][:5]
        drawn = np.vstack([np.column_stack(ln.get_data()) for ln in lines])
        order = np.concatenate(drw.chains())
        s = shapes.shapes[:, k]
        fd = (body_points(drw, shapes.q + h * s) - body_points(drw, shapes.q - h * s))[order] / (2 * h)
        scale = an.MODE_SHARE * an.size(drw, shapes.q) / np.max(np.abs(fd))
        np.testing.assert_allclose(drawn - base[order], scale * fd, atol=1e-6 * scale * np.max(np.abs(fd)))
    plt.close(anim._fig)
    del anim
    gc.collect()  # drawn by hand, never saved: matplotlib warns when it goes


@pytest.mark.parametrize("args, message", [
    (["{tmp}/nowhere"], "no such folder"),
    (["{tmp}"], "no coordinates.npz, mode_shapes.npz or configs/"),
    (["{sim}", "-o", "{tmp}/a.avi"], "written as .gif or .mp4"),
    (["{sim}", "--pattern", "FFR-RR"], "holds one run, not a sweep"),
    (["{sim}", "--magnify", "0"], "--magnify"),
])
def test_cli_bad_input_exit_2(args, message, tmp_path, run):
    sim = tmp_path / "sim"
    sim.mkdir()
    files.write_npz(run.history.to_arrays(), sim / "coordinates.npz")
    res = CliRunner().invoke(main, ["animate", *[a.format(tmp=tmp_path, sim=sim) for a in args]])
    assert res.exit_code == 2 and message in res.output, res.output
    assert not (sim / "animation.gif").exists() and not list(tmp_path.glob("*.avi"))


def test_sweep_without_the_named_pattern_or_with_two_of_it(tmp_path, run):
    for key in ("FFR-RR-aaaa", "FFR-RR-bbbb"):
        (tmp_path / "configs" / key).mkdir(parents=True)
        files.write_npz(run.history.to_arrays(), tmp_path / "configs" / key / "coordinates.npz")
    manifest = {"recommended": None, "configurations": [{"key": k, "pattern": "FFR-RR", "status": "ok"}
                                                         for k in ("FFR-RR-aaaa", "FFR-RR-bbbb")]}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(an.AnimateError, match="2 configurations of the sweep match"):
        an.find_history(tmp_path, "FFR-RR")
    with pytest.raises(an.AnimateError, match="no successful configuration"):
        an.find_history(tmp_path, "RRR-RR")
    with pytest.raises(an.AnimateError, match="without a recommended configuration"):
        an.find_history(tmp_path, None)
    assert an.find_history(tmp_path, "FFR-RR-bbbb") == tmp_path / "configs" / "FFR-RR-bbbb" / "coordinates.npz"


def test_a_history_with_garbled_compressed_data_is_unreadable_not_a_traceback(run, tmp_path):
    """A compressed member whose first deflate block has the reserved type (0xFF: BFINAL 1, BTYPE 11) makes zlib
    itself fail (zlib.error, not zipfile's CRC check): `load` names the file as unreadable (AnimateError)."""
    import struct
    import zipfile

    from fbl_cli.output.animation import AnimateError, load

    path = files.write_npz(run.history.to_arrays(), tmp_path / "coordinates.npz")
    assert isinstance(load(path), MotionHistory)  # intact, it loads
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("q.npy")
    name_length, extra_length = struct.unpack("<HH", raw[info.header_offset + 26:info.header_offset + 30])
    raw[info.header_offset + 30 + name_length + extra_length] = 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(AnimateError, match="unreadable"):
        load(path)
