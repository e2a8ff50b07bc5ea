"""fbl_cli.output.dynamics_report and output.files: atomic CSV/JSON/figure writing, text summaries and plots.

The plotting and summary tests use one small real inverse-dynamics run (pattern FFF-FF, 4 LPM units
per link, 0.15 s) and one small modal analysis, shared per module.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

from fbl_cli.output import dynamics_report as report  # noqa: E402
from fbl_cli.output import files  # noqa: E402
from fbl_cli.dynamics.inverse import InverseDynamicsResult, run_inverse_dynamics  # noqa: E402
from fbl_cli.dynamics.modes import run_modes
from fbl_cli.schema.load import load_study  # noqa: E402
from fbl_cli.mechanism import build  # noqa: E402
from small_study import small_study_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "studies" / "thesis.yaml"


def small_study(folder: Path):
    path = folder / "small.yaml"
    path.write_text(yaml.safe_dump(small_study_dict()), encoding="utf-8")
    return load_study(path)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return small_study(tmp_path_factory.mktemp("study"))


@pytest.fixture(scope="module")
def all_flexible(study):
    result = run_inverse_dynamics(study, "FFF-FF")
    assert result.success, result.message
    return result


@pytest.fixture(scope="module")
def modal(study):
    result = run_modes(study, "FFR-RR", 0.5, count=3)
    assert result.success, result.message
    return result


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def sample_frame(n: int = 200, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    return pd.DataFrame({
        "time [s]": t,
        "driving_torque [N m]": rng.normal(size=n),
        "tiny [m]": 1e-9 * rng.normal(size=n),
        "huge [Pa]": 7e10 * (1 + rng.random(n)),
        "mixed [-]": rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, size=n),
        "third [rad]": t / 3.0,
        "step [-]": np.arange(n),
    })


def folder_names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------------------------------------ write_csv


def test_write_csv_round_trip(tmp_path):
    frame = sample_frame()
    path = tmp_path / "timeseries.csv"
    assert files.write_csv(frame, path) == path
    back = pd.read_csv(path)
    assert list(back.columns) == list(frame.columns)
    assert len(back) == len(frame)
    for col in frame.columns:
        np.testing.assert_allclose(back[col].to_numpy(float), frame[col].to_numpy(float), rtol=1e-9, atol=0,
                                   err_msg=col)
    assert (back["step [-]"] == frame["step [-]"]).all()
    assert back["time [s]"].iloc[0] == 0.0 and back["time [s]"].iloc[-1] == 1.0


def test_write_csv_no_index_column_and_is_deterministic(tmp_path):
    frame = sample_frame(20)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    files.write_csv(frame, a)
    files.write_csv(frame.copy(), b)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text().splitlines()[0] == ",".join(frame.columns)


def test_write_csv_leaves_no_temporary_files(tmp_path):
    path = tmp_path / "timeseries.csv"
    files.write_csv(sample_frame(), path)
    files.write_csv(sample_frame(seed=1), path)  # overwrite
    assert folder_names(tmp_path) == ["timeseries.csv"]
    np.testing.assert_allclose(pd.read_csv(path)["driving_torque [N m]"],
                               sample_frame(seed=1)["driving_torque [N m]"], rtol=1e-9)


def _failing_to_csv(*args, **kwargs):
    """Write part of the file, then fail, like a full disk or a crash half-way."""
    target = Path(args[0]) if args else Path(kwargs["path_or_buf"])
    target.write_text("time [s]\n0\n")
    raise OSError("disk full")


def _failing_frame(monkeypatch, writer: str, seed: int = 0) -> pd.DataFrame:
    """A frame whose CSV write fails half-way: through pandas (a text column) or row by row (all numeric,
    ``files.numeric_csv_text``: the text written part way, then the failure)."""
    if writer == "pandas":
        frame = sample_frame(seed=seed).assign(note="x")
        monkeypatch.setattr(frame, "to_csv", _failing_to_csv)
        return frame

    def failing_write_text(self, *args, **kwargs):
        with open(self, "w") as fh:  # part of the file, then the failure
            fh.write("time [s]\n0\n")
        raise OSError("disk full")

    monkeypatch.setattr(files.Path, "write_text", failing_write_text)
    return sample_frame(seed=seed)


@pytest.mark.parametrize("writer", ["pandas", "rows"])
def test_write_csv_failure_creates_nothing(tmp_path, monkeypatch, writer):
    frame = _failing_frame(monkeypatch, writer)
    path = tmp_path / "timeseries.csv"
    with pytest.raises(OSError, match="disk full"):
        files.write_csv(frame, path)
    assert not path.exists()
    assert folder_names(tmp_path) == []


@pytest.mark.parametrize("writer", ["pandas", "rows"])
def test_write_csv_failure_keeps_previous_file(tmp_path, monkeypatch, writer):
    path = tmp_path / "timeseries.csv"
    files.write_csv(sample_frame(seed=3), path)
    before = path.read_bytes()
    frame = _failing_frame(monkeypatch, writer)
    with pytest.raises(OSError):
        files.write_csv(frame, path)
    assert path.read_bytes() == before
    assert folder_names(tmp_path) == ["timeseries.csv"]


@pytest.mark.parametrize("writer", ["pandas", "rows"])
def test_write_csv_keyboard_interrupt_cleans_up(tmp_path, monkeypatch, writer):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    if writer == "pandas":  # a text column: pandas writes it
        frame = sample_frame().assign(note="x")
        monkeypatch.setattr(frame, "to_csv", interrupted)
    else:  # all numeric: written row by row (files.numeric_csv_text)
        frame = sample_frame()
        monkeypatch.setattr(files.Path, "write_text", interrupted)
    with pytest.raises(KeyboardInterrupt):
        files.write_csv(frame, tmp_path / "x.csv")
    assert folder_names(tmp_path) == []


# ----------------------------------------------------------------------------------------- write_json


def test_write_json_round_trip_and_numpy_values(tmp_path):
    path = tmp_path / "metrics.json"
    data = {"pattern": "FFR-RR", "metrics": {"peak_torque [N m]": np.float64(1.25), "steps": 3}}
    files.write_json(data, path)
    assert json.loads(path.read_text()) == {"pattern": "FFR-RR", "metrics": {"peak_torque [N m]": 1.25,
                                                                            "steps": 3}}
    assert path.read_text().endswith("\n")
    assert folder_names(tmp_path) == ["metrics.json"]


def test_write_json_failure_keeps_previous_file(tmp_path):
    path = tmp_path / "metrics.json"
    files.write_json({"a": 1}, path)
    with pytest.raises(TypeError):
        files.write_json({"a": object()}, path)  # not serialisable (float(object()) fails)
    assert json.loads(path.read_text()) == {"a": 1}
    assert folder_names(tmp_path) == ["metrics.json"]


# ---------------------------------------------------------------------------------------- save_figure


def test_save_figure_png_and_svg(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    assert [p.name for p in files.save_figure(fig, tmp_path / "png_only")] == ["png_only.png"]  # the default
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    paths = files.save_figure(fig, tmp_path / "torque", svg=True)
    (tmp_path / "png_only.png").unlink()
    assert [p.name for p in paths] == ["torque.png", "torque.svg"]
    assert folder_names(tmp_path) == ["torque.png", "torque.svg"]
    assert (tmp_path / "torque.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (tmp_path / "torque.svg").read_bytes()[:2000]
    assert not plt.fignum_exists(fig.number)  # closed after saving


def test_save_figure_failure_leaves_nothing(tmp_path, monkeypatch):
    fig, _ = plt.subplots()

    def broken(*args, **kwargs):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError):
        files.save_figure(fig, tmp_path / "torque")
    assert folder_names(tmp_path) == []


# ------------------------------------------------------------------------------------------ summaries


def test_inverse_summary_all_flexible(all_flexible):
    text = report.inverse_summary(all_flexible)
    m = all_flexible.metrics
    assert text.splitlines()[0].startswith("pattern FFF-FF:")
    peak = re.search(r"peak driving torque\s+(-?[\d.]+) N m", text)
    assert peak and float(peak.group(1)) == pytest.approx(m["peak_torque [N m]"], abs=1e-4)
    assert re.search(r"RMS driving torque\s+[\d.]+ N m", text)
    for link in ("a", "b", "c", "r"):
        line = re.search(rf"^\s*link {link}\s+peak deflection\s+([\d.]+) um, residual vibration\s+([\d.]+) um$",
                         text, re.M)
        assert line, (link, text)
        assert float(line.group(1)) == pytest.approx(m[f"peak_deflection_{link} [m]"] * 1e6, abs=1e-3)
    assert "max constraint residual" in text


def test_inverse_summary_mentions_flexible_r1(all_flexible):
    assert re.search(r"^\s*link r1\s+peak deflection", report.inverse_summary(all_flexible), re.M)


def test_inverse_summary_only_flexible_links(study):
    built = build(study, "FFR-RR")
    frame_links = list(built.deflection_sensors)
    assert frame_links == ["a", "b"]
    metrics = {"peak_torque [N m]": 1.0, "rms_torque [N m]": 0.5, "peak_deflection_a [m]": 2e-6,
               "residual_vibration_a [m]": 1e-6, "peak_deflection_b [m]": 3e-6, "residual_vibration_b [m]": 0.0,
               "peak_deflection [m]": 3e-6, "residual_vibration [m]": 1e-6}
    stats = {"bodies": 14, "coordinates": 42, "steps": 10, "max_constraint_residual [m]": 1e-12}
    result = InverseDynamicsResult(True, "ok", "FFR-RR", pd.DataFrame(), metrics, stats)
    text = report.inverse_summary(result)
    assert "peak driving torque   1.0000 N m" in text
    assert re.search(r"link a\s+peak deflection\s+2.000 um", text)
    assert re.search(r"link b\s+peak deflection\s+3.000 um", text)
    assert not re.search(r"link (c|r|r1)\b", text)


def test_inverse_summary_says_whether_each_hold_settled():
    metrics = {"peak_deflection_b [m]": 3e-5, "residual_vibration_b [m]": 3e-10, "quasi_static_drift_b [m]": 1.77e-5}
    for k, (flag, creep, tension) in enumerate([(1.0, 4e-12, 2e-5), (0.0, 0.35, 874.0), (np.nan,) * 3], start=1):
        metrics.update({f"hold_{k}_settled [-]": flag, f"hold_{k}_coupler_creep_rate [rad/s]": creep,
                        f"hold_{k}_r1_tension_rate [N/s]": tension})
    stats = {"bodies": 14, "coordinates": 42, "steps": 10, "max_constraint_residual [m]": 1e-12}
    text = report.inverse_summary(InverseDynamicsResult(True, "ok", "FFR-RR", pd.DataFrame(), metrics, stats))
    assert re.search(r"link b\s+quasi-static drift over a hold\s+17.700 um$", text, re.M)
    assert re.search(r"hold 1: mechanism settled; .* 4e-12 rad/s, .* 2e-05 N/s$", text, re.M)
    assert re.search(r"hold 2: mechanism NOT settled; .* 0.35 rad/s, .* 874 N/s$", text, re.M)
    assert "hold 3: mechanism not judged (too few samples)" in text


def test_inverse_summary_failure():
    result = InverseDynamicsResult(False, "Newton iteration diverged at t = 0.02 s", "FFR-RR", pd.DataFrame())
    text = report.inverse_summary(result)
    assert "FAILED" in text and "Newton iteration diverged" in text and "FFR-RR" in text
    assert "peak driving torque" not in text


def test_modes_summary(modal):
    text = report.modes_summary(modal)
    assert "q = 0.5 rad" in text and "holding torque" in text
    rows = [ln for ln in text.splitlines() if re.match(r"^\s+\d+\s", ln)]
    assert len(rows) == 3 and "nan" not in text
    assert modal.modes.stability_message in text


# -------------------------------------------------------------------------------------------- plots


def _labels(ax):
    return ax.get_xlabel(), ax.get_ylabel()


def _legend_clear_of_axes(fig) -> bool:
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent(fig.canvas.get_renderer())
    return not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)


def test_plot_torque_labelled(all_flexible):
    fig = report.plot_torque(all_flexible, motor_limit=0.45, study_name="small")
    assert isinstance(fig, matplotlib.figure.Figure)
    main_ax, twin = fig.axes[0], fig.axes[1]
    assert _labels(main_ax) == ("time [s]", "driving torque [N m]")
    assert "[deg]" in twin.get_ylabel()
    assert main_ax.get_title() == "Inverse dynamics, study small, pattern FFF-FF"
    torque = main_ax.lines[0]
    np.testing.assert_allclose(torque.get_ydata(), all_flexible.frame["driving_torque [N m]"])
    limits = sorted(ln.get_ydata()[0] for ln in main_ax.lines[1:])
    assert limits == pytest.approx([-0.45, 0.45])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["driving torque [N m]", "motor limit \u00b10.45 N m at the output",
                      "reference angle [deg] (right axis)"]
    assert _legend_clear_of_axes(fig)  # below the plot, never over the curve


def test_plot_torque_without_limit_and_with_one_off_scale(all_flexible):
    fig = report.plot_torque(all_flexible)
    assert len(fig.axes[0].lines) == 1
    fig = report.plot_torque(all_flexible, motor_limit=1e3)
    assert len([ln for ln in fig.axes[0].lines if len(ln.get_xdata())]) == 1  # not drawn: it would flatten the curve
    assert any("1e+03 N m at the output (off scale)" in t.get_text() for t in fig.legends[0].get_texts())


def test_si_unit_picks_the_prefix_from_the_data():
    assert report.si_unit([2e-9, -1e-9]) == (1e-9, "nm")
    assert report.si_unit([1.8e-5, 3e-8]) == (1e-6, "\u00b5m")
    assert report.si_unit([3e-4]) == (1e-6, "\u00b5m") and report.si_unit([2e-3]) == (1e-3, "mm")
    assert report.si_unit([4e-11]) == (1e-9, "nm")  # below a nanometre: still nm
    assert report.si_unit([0.0, np.nan]) == (1.0, "m") and report.si_unit([]) == (1.0, "m")
    assert report.si_unit([3.0], "N") == (1.0, "N") and report.si_unit([0.3], "N") == (1e-3, "mN")


def test_plot_deflections_labelled(all_flexible, study):
    sensors = build(study, "FFF-FF").deflection_sensors
    fig = report.plot_deflections(all_flexible, sensors)
    assert isinstance(fig, matplotlib.figure.Figure)
    axes = fig.axes
    assert len(axes) == len(sensors)
    f = all_flexible.frame
    for ax, link in zip(axes, sensors):
        factor, unit = report.si_unit(np.abs(f[[f"{n} [m]" for n in sensors[link]]].to_numpy()).max())
        assert ax.get_ylabel() == f"link {link} [{unit}]" and unit in ("nm", "\u00b5m")
        assert len(ax.lines) == 2
        horizontal = f[f"{link}_horizontal_deflection [m]"].to_numpy()
        np.testing.assert_allclose(ax.lines[1].get_ydata() * factor, horizontal, rtol=1e-12)
    assert axes[-1].get_xlabel() == "time [s]"
    assert fig._suptitle is not None and "FFF-FF" in fig._suptitle.get_text()


def test_plot_deflections_all_rigid(all_flexible):
    fig = report.plot_deflections(all_flexible, {})
    assert len(fig.axes) == 1
    assert fig.axes[0].get_xlabel() == "time [s]"
    assert any("rigid" in t.get_text() for t in fig.axes[0].texts)


def test_plot_modes(modal):
    fig = report.plot_modes(modal)
    assert isinstance(fig, matplotlib.figure.Figure)
    kinds = list(modal.modes.kind)
    assert kinds == ["real", "oscillatory", "oscillatory"] and not modal.modes.unstable.any()
    assert len(fig.axes) == 2  # the two oscillatory of the 3 modes; the decaying real pole is no vibration
    for k, ax in zip((1, 2), fig.axes):
        title = ax.get_title()
        assert title.startswith(f"mode {k + 1}: ") and "Hz" in title and "1/s" not in title
        assert "nan" not in title
        assert len(ax.lines) == 2 * 5 + 2  # held pose and shape of links a, b, c, r, r1; ground pivots; scale bar
        assert [t.get_text() for t in ax.texts] == ["0.1 m"]  # the scale bar of the 0.27 m six-bar
    assert "q = 0.5 rad" in fig._suptitle.get_text() and "the 2 oscillatory of the 3 lowest" in fig._suptitle.get_text()
    legend = fig.legends[0]
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[0] == "held pose (undeformed)" and "6% of the size" in labels[1]
    note = legend.get_title().get_text()
    assert "mode 1 -100.3 1/s" in note and "decay" in note  # named, not drawn
    key = {t.get_text(): h.get_color() for t, h in zip(legend.get_texts(), legend.legend_handles)}
    ax = fig.axes[0]
    for c, name in enumerate(("a", "b", "c", "r", "r1")):  # the key's colour is the link's in every panel
        assert matplotlib.colors.same_color(key[f"link {name}"], ax.lines[2 * c + 1].get_color())
    assert len(report.plot_modes(modal, count=2).axes) == 1


def test_plot_modes_draws_as_many_as_asked_and_no_empty_panel(study):
    many = run_modes(study, "FFR-RR", 0.5, count=6)
    assert list(many.modes.kind) == ["real", "oscillatory", "oscillatory", "oscillatory", "real", "real"]
    fig = report.plot_modes(many, count=6)
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert len(titled) == 3 and len(fig.axes) == 3  # one row of three: the oscillatory modes 2-4, nothing empty
    assert [ax.get_title().split(":")[0] for ax in titled] == ["mode 2", "mode 3", "mode 4"]
    assert "the 3 oscillatory of the 6 lowest modes" in fig._suptitle.get_text()
    note = fig.legends[0].get_title().get_text()
    assert all(f"mode {k}" in note for k in (1, 5, 6))
    assert report._balanced_grid(5) == (2, 3) and report._balanced_grid(8) == (2, 4) and report._balanced_grid(3) == (1, 3)


def test_plot_modes_draws_an_unstable_real_pole_marked_as_no_vibration(modal):
    md = modal.modes
    kept = md.growth_rate.copy()
    md.growth_rate[0] = 5.0  # a growing real pole, the way the mechanism would run off: worth its shape, marked
    try:
        fig = report.plot_modes(modal)
    finally:
        md.growth_rate[:] = kept
    assert len(fig.axes) == 3 and fig.legends[0].get_title().get_text() == ""
    title = fig.axes[0].get_title()
    assert title.startswith("mode 1: real pole") and "not a vibration" in title
    assert matplotlib.colors.same_color(fig.axes[0].title.get_color(), "C3")


def test_plot_modes_moves_the_nodes_by_the_shape(modal):
    """Each point drawn moved by its linear displacement under the eigenvector (a finite difference of the
    pose, independent of the plot's derivative), scaled so the largest is 6 % of the mechanism's size."""
    from fbl_cli.dynamics.history import body_points, drawing, size

    fig = report.plot_modes(modal, count=2)  # mode 2, the first oscillatory one
    drw = drawing(modal.built)
    order = np.concatenate(drw.chains())
    base = body_points(drw, modal.q)[order]
    h = 1e-7
    shape = modal.modes.shapes[:, 1]
    linear = (body_points(drw, modal.q + h * shape) - body_points(drw, modal.q - h * shape))[order] / (2 * h)
    ax = fig.axes[0]
    assert ax.get_title().startswith("mode 2: ")
    moved = np.vstack([np.column_stack(ln.get_data()) for ln in ax.lines[1:10:2]])  # the coloured lines
    scale = report.MODE_SHARE * size(drw, modal.q) / np.max(np.abs(linear))
    np.testing.assert_allclose(moved - base, scale * linear, atol=1e-6 * scale * np.max(np.abs(linear)))


def test_mode_label_never_prints_nan(modal):
    md = modal.modes
    k = int(np.flatnonzero(md.kind == "oscillatory")[0])
    kept = float(md.damping_ratio[k])
    md.damping_ratio[k] = np.nan
    try:
        assert "not computed" in report.mode_label(md, k) and "nan" not in report.mode_label(md, k)
    finally:
        md.damping_ratio[k] = kept


def test_write_npz_round_trip(all_flexible, tmp_path):
    path = files.write_npz(all_flexible.history.to_arrays(), tmp_path / "coordinates.npz")
    assert folder_names(tmp_path) == ["coordinates.npz"]
    with np.load(path) as data:
        np.testing.assert_array_equal(data["q"], all_flexible.history.q)
        assert str(data["signal_name"]) == "driving_torque [N m]"


def test_modal_frame_for_csv(modal, tmp_path):
    path = files.write_csv(modal.to_frame(), tmp_path / "modes.csv")
    back = pd.read_csv(path)
    assert len(back) == 3
    assert list(back["mode [-]"]) == [1, 2, 3]
    np.testing.assert_allclose(back["natural_frequency [Hz]"], modal.modes.natural_frequency, rtol=1e-9)
    assert list(back["kind"]) == list(modal.modes.kind) and not back.isna().any().any()


def test_motor_sizing_summary_gives_both_readings():
    from fbl_cli.dynamics.motor_sizing import size_motor
    from fbl_cli.schema import Motor

    t = np.linspace(0.0, 1.0, 101)
    sizing = size_motor(t, 0.6 * np.sin(2 * np.pi * t), np.ones_like(t), np.zeros_like(t), Motor())
    text = report.motor_sizing_summary(sizing)
    assert "torque limit 9.45 N m at the output (motor-shaft reading, the study's); 0.45 N m (output reading)" in text
    assert "motor-shaft reading (the study's): feasible" in text
    assert re.search(r"output reading: infeasible: peak torque 0\.6 N m > limit 0\.45 N m", text)


def test_the_time_series_is_handed_out_before_its_metrics_and_is_the_results(study, all_flexible):
    """``series_ready`` (what `fbl simulate` starts its figures from) is called once, with the run's time series
    before the metrics are computed (none in it yet); that frame is the final result's, equal to a run without the
    hook, and the figures drawn from it are the figures of the final result, byte for byte."""
    import fbl_cli.dynamics.inverse as inverse

    seen, order = [], []
    original = inverse.inverse_metrics

    def metrics(*args):
        order.append("metrics")
        return original(*args)

    def ready(series):
        order.append("series")
        seen.append(series)

    inverse.inverse_metrics = metrics
    try:
        result = run_inverse_dynamics(study, "FFF-FF", series_ready=ready)
    finally:
        inverse.inverse_metrics = original
    assert order == ["series", "metrics"] and len(seen) == 1
    series = seen[0]
    assert series.success and series.metrics == {} and series.history is None and series.pattern == "FFF-FF"
    assert series.frame is result.frame
    pd.testing.assert_frame_equal(result.frame, all_flexible.frame, check_exact=True)
    assert json.dumps(result.metrics, sort_keys=True) == json.dumps(all_flexible.metrics, sort_keys=True)  # nan too
    sensors = build(study, "FFF-FF").deflection_sensors
    early, late = (report.plot_deflections(r, sensors, "small") for r in (series, result))
    assert early.axes[0].lines[0].get_ydata().tobytes() == late.axes[0].lines[0].get_ydata().tobytes()
