"""fbl_cli.sweep_plots: every sweep figure on a large sweep (32 patterns x 8 grid points) and on one configuration.

The sweeps are synthetic (metrics and torques from formulas, stored through sweep_report like
a real run): the figures are what is under test, read as a new user would (marks, units,
legend size, labels that do not overlap), not the physics.
"""

from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.transforms import Bbox  # noqa: E402

from fbl_cli.output import sweep_plots as sp  # noqa: E402
from fbl_cli.output import sweep_store as sr  # noqa: E402
from fbl_cli.output.files import FIGURE_DPI  # noqa: E402
from fbl_cli.sweep.ranking import THESIS_CHOICE  # noqa: E402
from fbl_cli.sweep.worker import ConfigurationResult, metric_columns  # noqa: E402
from fbl_cli.schema import LINK_NAMES, Motor, RankingWeights  # noqa: E402

MASS = {"a": 0.062, "b": 0.037, "c": 0.062, "r": 0.021, "r1": 0.039}
VIBRATION = {"a": 6e-10, "b": 2e-10, "c": 2e-9, "r": 1.4e-10, "r1": 3e-11}
AXIS = "r1_spring.stiffness"


def _pattern(letters: str) -> str:
    return letters[:3] + "-" + letters[3:]


def _metrics(pattern: str, g: float) -> dict[str, float]:
    """Thesis-like magnitudes: a flexible b rings (0.89 N m, 30 um), else 0.26 N m and sub-um; vibration in nm."""
    flex = dict(zip(LINK_NAMES, pattern.replace("-", "")))
    b = flex["b"] == "F"
    m = {c: 0.0 for c in metric_columns()}
    m["rigid_mass [kg]"] = sum(MASS[n] for n, f in flex.items() if f == "R")
    m["peak_torque [N m]"] = (0.89 if b else 0.26) * (1 + 0.02 * g)
    for k, (n, f) in enumerate(flex.items()):
        if f == "F":
            m[f"peak_deflection_{n} [m]"] = (3e-5 if n == "b" else 4e-7 * (k + 1)) * (1 + 0.1 * g)
            m[f"residual_vibration_{n} [m]"] = VIBRATION[n] * (1 + g)
            m[f"quasi_static_drift_{n} [m]"] = (1.8e-5 if n == "b" else 1.2e-7 * (k + 1)) * (1 + 0.05 * g)
    for name in ("peak_deflection", "residual_vibration", "quasi_static_drift"):
        m[f"{name} [m]"] = max(m[f"{name}_{n} [m]"] for n in LINK_NAMES)
    m["feasible [-]"] = 1.0
    return m


def _torque(pattern: str, g: float) -> pd.DataFrame:
    t = np.linspace(0.0, 2.0, 801)
    ring = 0.63 * np.exp(-20 * t) * np.sin(2 * np.pi * 60 * t) if pattern[1] == "F" else 0.0
    return pd.DataFrame({"time [s]": t, "driving_torque [N m]": 0.26 * np.sin(np.pi * t) * (1 + 0.02 * g) + ring})


def make_sweep(folder, patterns, grid, infeasible=()) -> tuple[pd.DataFrame, object]:
    """Store one result per (pattern, grid value) as a sweep would, and return the summary table and ranking;
    the ``infeasible`` patterns break the torque limit."""
    results = []
    for order, (pattern, g) in enumerate(itertools.product(patterns, grid)):
        values = ((AXIS, 1e6 * 10 ** g),) if len(grid) > 1 else ()
        key = f"{pattern}-{order:04d}"
        metrics = _metrics(pattern, g)
        if pattern in infeasible:
            metrics.update({"feasible [-]": 0.0, "infeasible_reason [-]": "peak torque 0.9 N m > limit 0.45 N m"})
        res = ConfigurationResult(key, order, pattern, values, f"h{order}", True, "ok", metrics,
                                  _torque(pattern, g))
        sr.write_result(folder, res)
        results.append(res)
    return sr.summary_table(results, RankingWeights())


ALL = [_pattern("".join(p)) for p in itertools.product("RF", repeat=5)]


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    folder = tmp_path_factory.mktemp("large")
    table, ranking = make_sweep(folder, ALL, list(np.linspace(0.0, 1.0, 8)))
    return folder, table, ranking


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    folder = tmp_path_factory.mktemp("single")
    table, ranking = make_sweep(folder, [THESIS_CHOICE], [0.0])
    return folder, table, ranking


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _series(folder, table):
    return {k: sr.read_torque(folder, k) for k in table["config"]}


def _extents(fig, artists):
    """Window extents of the texts themselves (an annotation's own would include its leader line)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [matplotlib.text.Text.get_window_extent(a, renderer) for a in artists if a.get_visible() and a.get_text()]


def _legend_box(fig):
    fig.canvas.draw()  # the layout places the legend and the axes
    return fig.legends[0].get_window_extent(fig.canvas.get_renderer())


def _no_overlaps(boxes) -> bool:
    return not any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2))


def _limits():
    return sp.torque_limit_lines(Motor(torque_limit=0.45, torque_limit_at="output"))


# ---------------------------------------------------------------- torque overlay


def test_overlay_of_hundreds_shows_the_marked_strong_and_the_rest_as_a_band(large):
    folder, table, ranking = large
    marked = sp.roles(table, ranking)
    assert len(table) == 256 and {"recommended", "thesis", "highest peak torque", "lowest peak torque"} <= {
        r for rs in marked.values() for r in rs}
    fig = sp.plot_torque_overlay(table, _series(folder, table), _limits(), marked)
    ax = fig.axes[0]
    strong = [ln for ln in ax.lines if ln.get_linewidth() >= 1.0 and len(ln.get_xdata()) > 2]
    assert len(strong) == len(marked)  # the other 252 are not drawn one by one
    assert len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 1  # their band
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(labels) <= 10
    assert any(lab.startswith("recommended") for lab in labels) and any("thesis" in lab for lab in labels)
    assert any("range of the other" in lab for lab in labels)
    assert any("motor limit" in lab for lab in labels)
    assert ax.get_xlabel() == "time [s]" and ax.get_ylabel().startswith("driving torque [N m]")
    assert not _legend_box(fig).overlaps(ax.get_window_extent())  # the legend never covers a curve


def test_overlay_band_spans_the_others(large):
    folder, table, ranking = large
    marked = sp.roles(table, ranking)
    others = [s for k, s in _series(folder, table).items() if k not in marked]
    t, lo, hi = sp._band(others)
    stack = np.vstack([y for _, y in others])
    np.testing.assert_array_equal(lo, stack.min(0))
    np.testing.assert_array_equal(hi, stack.max(0))
    shifted = [(t + 0.1 * k, y) for k, (t, y) in enumerate(others[:3])]  # different time bases: interpolated
    tt, lo2, hi2 = sp._band(shifted)
    assert tt[0] == pytest.approx(0.0) and tt[-1] == pytest.approx(2.2)
    inside = (tt > 0.2) & (tt < 2.0)
    ref = np.vstack([np.interp(tt[inside], a, b) for a, b in shifted])
    np.testing.assert_allclose(hi2[inside], ref.max(0), atol=1e-12)


def test_overlay_draws_the_study_s_limit_as_a_line_and_names_both_readings(single):
    folder, table, ranking = single
    limits = sp.torque_limit_lines(Motor())  # thesis reading: 9.45 N m at the output, 10x a 0.9 N m peak
    series = _series(folder, table)
    fig = sp.plot_torque_overlay(table, series, limits, sp.roles(table, ranking))
    ax = fig.axes[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ticks = {t.get_text(): y for t, y in zip(ax.get_yticklabels(), ax.get_yticks())}
    drawn = {round(float(ln.get_ydata()[0]), 9) for ln in ax.lines if ln.get_label() != "_nolegend_"
             and len(ln.get_ydata()) == 2 and ln.get_ydata()[0] == ln.get_ydata()[1]
             and tuple(ln.get_xdata()) == (0, 1)}
    for text in ("9.45", "-9.45"):  # the study's limit: a line where the axis reads 9.45 (past its break)
        assert round(float(ticks[text]), 9) in drawn
    assert 0.45 in drawn and -0.45 in drawn  # the other reading to scale
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("the study's (0.45 N m at the motor shaft)" in lab and "9.45" in lab for lab in labels)
    assert any("not the study's" in lab and "\u00b10.45" in lab for lab in labels)
    assert any(lab.startswith("recommended, thesis: FFR-RR") for lab in labels)
    top = max(float(np.max(np.abs(y))) for _, y in series.values())
    assert ax.get_yscale() == "linear"  # the curves on an affine axis: no slower to draw
    assert all(float(ticks[t]) == pytest.approx(float(t)) for t in ticks if abs(float(t)) <= top)  # to scale
    cut = [ln for ln in ax.lines if ln.get_marker() not in ("None", None, "")]
    assert len(cut) == 2  # the break, marked on both spines above and below
    (note,) = [t for t in ax.texts if "9.45" in t.get_text()]
    box, line_y = note.get_window_extent(renderer), ax.transData.transform((0, ticks["9.45"]))[1]
    assert line_y < box.y0 and box.y1 <= ax.get_window_extent().y1  # above its line, not on it, in the axes
    assert ax.get_ylim()[1] > ticks["9.45"] > top


def test_overlay_draws_the_extremes_thin_on_top_of_the_thesis_and_recommended(large):
    folder, table, ranking = large
    marked = sp.roles(table, ranking)
    fig = sp.plot_torque_overlay(table, _series(folder, table), _limits(), marked)
    by_role = {}
    for ln in fig.axes[0].lines:
        for role in sp.COLOURS:
            if ln.get_label().startswith(role):
                by_role[role] = ln
    assert set(by_role) == set(sp.COLOURS)
    for top in ("highest peak torque", "lowest peak torque"):
        for under in ("thesis", "recommended"):
            assert by_role[top].get_zorder() > by_role[under].get_zorder()
            assert by_role[top].get_linewidth() < by_role[under].get_linewidth()  # the one under shows around it
        assert by_role[top].get_linestyle() != "-"
    assert by_role["recommended"].get_zorder() > by_role["thesis"].get_zorder()
    assert by_role["recommended"].get_linewidth() < by_role["thesis"].get_linewidth()


# ---------------------------------------------------------------- heatmaps


def test_heatmap_of_hundreds_has_units_log_scales_thinned_rows_and_the_thesis_outlined(large):
    folder, table, ranking = large
    fig = sp.plot_deflection_heatmap(table, sp.roles(table, ranking))
    panels = [ax for ax in fig.axes if ax.get_images()]
    assert len(panels) == 3 and fig.get_figheight() <= 13.0
    bars = [ax for ax in fig.axes if not ax.get_images()]
    units = [ax.get_xlabel() for ax in bars]
    assert units == ["[nm], log colour scale"] * 3  # one unit on every panel, the smallest values' (nm)
    assert all(isinstance(ax.get_images()[0].norm, LogNorm) for ax in panels)
    ticks = panels[0].get_yticklabels()
    assert 0 < len(ticks) <= 60 and _no_overlaps(_extents(fig, ticks))
    thesis_rows = set(np.flatnonzero((table["pattern"] == THESIS_CHOICE).to_numpy()))
    for ax in panels:
        outlines = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_edgecolor()[:3] ==
                    matplotlib.colors.to_rgb(sp.COLOURS["thesis"])]
        framed = {int(round(p.get_y() + 0.5)) + k for p in outlines for k in range(int(round(p.get_height())))}
        assert framed == thesis_rows  # the 8 grid points of FFR-RR, framed, nothing else
    assert not panels[0].texts  # 256 rows: colours only, no cell text


def test_heatmap_cells_show_values_in_the_colour_bar_unit(tmp_path):
    table, ranking = make_sweep(tmp_path, ["FFR-RR", "RRR-RR", "RRF-RR"], [0.0])
    fig = sp.plot_deflection_heatmap(table, sp.roles(table, ranking))
    texts = {(round(t.get_position()[0]), round(t.get_position()[1])): t.get_text() for t in fig.axes[0].texts}
    assert texts[(1, 0)] == "30000"  # FFR-RR link b: 3e-5 m in nm, the unit of the vibration panel too
    units = {ax.get_xlabel().split(",")[0] for ax in fig.axes if not ax.get_images()}
    assert units == {"[nm]"}
    assert sp.cell_text(1234.5) == "1230" and sp.cell_text(0.0389) == "0.0389" and sp.cell_text(2.5e6) == "2.5e+06"
    assert texts[(2, 0)] == "R" and set(texts[(j, 1)] for j in range(5)) == {"R"}
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "n/a: not computed" not in legend  # said only when a cell is n/a


def test_heatmap_laid_out_by_hand_keeps_every_label_on_its_canvas(tmp_path):
    """The heatmap's fixed layout (``sweep_heatmap._panels``) leaves room for its widest row label (a grid axis
    in the label), written at the project's dpi: every row label, title, colour-bar label and the legend lie on the
    canvas, the row labels left of the first panel (with 0.12 in of margin the first letter was cropped)."""
    table, ranking = make_sweep(tmp_path, ["FFR-RR", "RRR-RR", "FRF-RF"], [0.0, 1.0, 2.0])
    fig = sp.plot_deflection_heatmap(table, sp.roles(table, ranking))
    fig.set_dpi(FIGURE_DPI)  # as save_figure writes it
    panels = [ax for ax in fig.axes if ax.get_images()]
    rows = panels[0].get_yticklabels()
    texts = list(rows) + [ax.title for ax in panels] + [ax.xaxis.label for ax in fig.axes if not ax.get_images()]
    canvas = fig.bbox
    boxes = _extents(fig, texts) + [_legend_box(fig)]
    assert all(canvas.x0 <= b.x0 and b.x1 <= canvas.x1 and canvas.y0 <= b.y0 and b.y1 <= canvas.y1 for b in boxes)
    left = panels[0].get_window_extent().x0
    assert max(b.x1 for b in _extents(fig, rows)) < left and _no_overlaps(_extents(fig, rows))
    assert len(rows) == 9 and any("=" in t.get_text() for t in rows)  # the grid value in the label


# ---------------------------------------------------------------- Pareto


def _annotations(ax):
    return [t for t in ax.texts if isinstance(t, matplotlib.text.Annotation)]


@pytest.mark.parametrize("which", ["large", "single"])
def test_pareto_labels_never_overlap_and_units_follow_the_data(which, request):
    folder, table, ranking = request.getfixturevalue(which)
    fig = sp.plot_pareto(table, sp.roles(table, ranking), 9.45)
    axes = fig.axes
    assert [ax.get_ylabel().split("\n")[0] for ax in axes][:2] == (
        ["residual vibration [nm], log scale", "quasi-static drift [\u00b5m], log scale"] if which == "large" else
        ["residual vibration [nm]", "quasi-static drift [\u00b5m]"])
    assert axes[2].get_ylabel().startswith("peak driving torque [N m]")
    for ax in axes:
        notes = _annotations(ax)
        boxes = _extents(fig, notes)
        assert notes and _no_overlaps(boxes)
        frame = ax.get_window_extent()
        assert all(frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1 for b in boxes)
        assert any(THESIS_CHOICE in t.get_text() for t in notes)  # the thesis is always labelled
        gx, gy = (0.45 * g * fig.dpi / 72 for g in sp.LABEL_GAP)
        assert _no_overlaps([Bbox.from_extents(b.x0 - gx, b.y0 - gy, b.x1 + gx, b.y1 + gy) for b in boxes])  # apart:
        # two labels never read as one
        markers = np.vstack([ax.transData.transform(c.get_offsets()) for c in ax.collections if len(c.get_offsets())])
        covered = [t.get_text() for t, b in zip(notes, boxes) if any(b.contains(*p) for p in markers)]
        assert not covered  # no label over any marker's centre
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert f"thesis {THESIS_CHOICE}" in labels and "recommended" in labels


@pytest.mark.parametrize("which", ["large", "single"])
def test_pareto_is_written_as_laid_out_drawn_once_with_everything_on_its_canvas(which, request, tmp_path):
    """The layout is done once before the labels are placed; the file is that canvas (no tight box measured,
    which drew the figure a second time), and every panel, label, legend entry and title lies on it."""
    from fbl_cli.output.files import FIGURE_DPI, save_figure

    folder, table, ranking = request.getfixturevalue(which)
    fig = sp.plot_pareto(table, sp.roles(table, ranking), 9.45)
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    boxes = [ax.get_tightbbox(renderer) for ax in fig.axes] + [fig.legends[0].get_window_extent(renderer),
                                                               fig._suptitle.get_window_extent(renderer)]
    boxes += _extents(fig, [t for ax in fig.axes for t in _annotations(ax)])
    assert all(canvas.x0 <= b.x0 and b.x1 <= canvas.x1 and canvas.y0 <= b.y0 and b.y1 <= canvas.y1 for b in boxes)
    draws = []
    fig.canvas.mpl_connect("draw_event", lambda event: draws.append(event))
    png = save_figure(fig, tmp_path / "pareto")[0]
    assert len(draws) == 1
    height, width = plt.imread(png).shape[:2]
    assert (width, height) == (round(fig.get_figwidth() * FIGURE_DPI), round(fig.get_figheight() * FIGURE_DPI))


def test_pareto_ring_of_the_recommended_never_hides_the_thesis_star(single):
    folder, table, ranking = single  # one configuration: the thesis's, recommended
    fig = sp.plot_pareto(table, sp.roles(table, ranking), 9.45)
    for ax in fig.axes:
        (ring,) = [c for c in ax.collections if c.get_label() == "recommended"]
        (star,) = [c for c in ax.collections if c.get_label() == f"thesis {THESIS_CHOICE}"]
        assert np.allclose(ring.get_offsets(), star.get_offsets())  # on one spot
        assert star.get_zorder() > ring.get_zorder()
        inner = 0.5 * np.sqrt(ring.get_sizes()[0]) - 0.5 * ring.get_linewidths()[0]
        outer = 0.5 * np.sqrt(star.get_sizes()[0]) + 0.5 * star.get_linewidths()[0]
        assert outer < inner  # the star inside the ring, not under its line


def test_pareto_labels_name_the_grid_value_and_merge_coincident_points(tmp_path):
    table, ranking = make_sweep(tmp_path, ["FFR-RR", "FRR-RR", "RRF-RR"], [0.0, 5.0])
    fig = sp.plot_pareto(table, sp.roles(table, ranking))
    texts = [t.get_text() for t in _annotations(fig.axes[2])]
    assert "FFR-RR (stiffness=1e+06)" in texts and "FFR-RR (stiffness=1e+11)" in texts
    # FRR-RR and RRF-RR: same rigid mass (a and c weigh alike) and the same torque: one label for both
    assert "FRR-RR, RRF-RR (stiffness=1e+06)" in texts and "FRR-RR, RRF-RR (stiffness=1e+11)" in texts


def test_place_labels_leaves_out_what_cannot_fit():
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    pts = np.full((20, 2), 0.5) + np.linspace(0, 0.01, 20)[:, None]
    fig.canvas.draw()
    left = sp.place_labels(ax, pts, [f"a rather long label number {k}" for k in range(20)], pts, np.full(20, 3.0))
    boxes = _extents(fig, _annotations(ax))
    assert left == 20 - len(boxes) and 0 < left < 20 and _no_overlaps(boxes)


# ---------------------------------------------------------------- ranking


@pytest.mark.parametrize("which", ["large", "single"])
def test_ranking_marks_the_thesis_and_its_legend_covers_no_bar(which, request):
    folder, table, ranking = request.getfixturevalue(which)
    fig = sp.plot_ranking(table, ranking, sp.roles(table, ranking))
    ax = fig.axes[0]
    ticks = [t for t in ax.get_yticklabels() if t.get_text()]
    thesis = [t for t in ticks if THESIS_CHOICE in t.get_text()]
    assert len(thesis) == int((table["pattern"] == THESIS_CHOICE).sum())  # every one, even among hundreds
    assert all(matplotlib.colors.to_rgb(t.get_color()) == matplotlib.colors.to_rgb(sp.COLOURS["thesis"])
               for t in thesis)
    assert len(ticks) <= sp.LISTED_BARS + 10 and _no_overlaps(_extents(fig, ticks))
    assert ticks[0].get_text().startswith("1. ")
    assert not _legend_box(fig).overlaps(ax.get_window_extent())
    assert any("recommended" in t.get_text() for t in ax.texts)


def test_ranking_lists_an_infeasible_thesis_below_the_bars(tmp_path):
    table, ranking = make_sweep(tmp_path, ["FFR-RR", "RRR-RR", "FRF-FF", "RFR-RR"], [0.0], {"FFR-RR", "RFR-RR"})
    fig = sp.plot_ranking(table, ranking, sp.roles(table, ranking))
    ax = fig.axes[0]
    ticks = [t.get_text() for t in ax.get_yticklabels()]
    # FRF-FF first: lighter to build rigid than RRR-RR at the same torque; its nm of vibration weigh nothing
    assert ticks == ["1. FRF-FF", "2. RRR-RR", "\u2013 FFR-RR", "\u2013 RFR-RR"]  # the thesis first of the rest
    notes = [t.get_text() for t in ax.texts if "infeasible" in t.get_text()]
    assert notes == ["  infeasible, not ranked: peak torque 0.9 N m > limit 0.45 N m"] * 2
    assert "2 infeasible, not ranked" in ax.get_title()
    everything = make_sweep(tmp_path / "all", ["FFR-RR", "RRR-RR"], [0.0], {"FFR-RR", "RRR-RR"})
    fig = sp.plot_ranking(everything[0], everything[1])
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["\u2013 FFR-RR", "\u2013 RRR-RR"]


def test_write_plots_on_a_single_configuration(single):
    folder, table, ranking = single
    paths = sp.write_plots(folder, table, ranking, Motor(), sr.read_torques(folder, table), svg=True)
    assert sorted(p.name for p in paths) == sorted(f"{n}.{e}" for n in ("torque", "deflection_heatmap", "pareto",
                                                                       "ranking") for e in ("png", "svg"))
    for path in paths:  # every figure drawn: a PNG with ink on most rows, an SVG with the same title
        if path.suffix == ".png":
            pixels = plt.imread(path)[..., :3]
            ink = (pixels.min(axis=2) < 0.9).any(axis=1)  # a row with something darker than paper
            assert min(pixels.shape[:2]) > 200 and ink.mean() > 0.5, path.name  # one row of cells: 291 px tall
        else:
            svg = path.read_text()
            assert svg.lstrip().startswith("<?xml") and svg.count("<path") > 10, path.name


def test_overlay_of_hundreds_stays_small_on_disk(large, tmp_path):
    folder, table, ranking = large
    fig = sp.plot_torque_overlay(table, _series(folder, table), _limits(), sp.roles(table, ranking))
    path = sp.save_figure(fig, tmp_path / "torque", svg=True)[1]
    assert path.stat().st_size < 1e6  # a band, not 256 curves of 801 points (about 5 MB as SVG)


def test_short_and_group_labels_and_scale():
    axis = [f"{AXIS} [N/m]"]
    row = pd.Series({"pattern": "FFR-RR", axis[0]: 1e7})
    other = pd.Series({"pattern": "FFR-RR", axis[0]: 1e6})
    assert sp.short_label(row, axis) == "FFR-RR, stiffness=1e+07"
    assert sp.group_label([row, other], axis) == "FFR-RR (stiffness=1e+06..1e+07)"
    assert sp.group_label([pd.Series({"pattern": "FRR-RR"}), pd.Series({"pattern": "RRF-RR"})], []) == "FRR-RR, RRF-RR"
    many = [pd.Series({"pattern": p, axis[0]: 1e6}) for p in ("FRR-RR", "RRF-RR", "FRF-RR", "RFR-RR")]
    assert sp.group_label(many, axis) == "FRR-RR, RRF-RR, 2 more (stiffness=1e+06)"
    assert sp._scale(np.array([1e-9, 2e-9, 0.0])) == "linear" and sp._scale(np.array([1e-9, 1e-6])) == "log"


def test_figures_drawn_in_parallel_are_the_files_drawn_one_after_the_other(single, tmp_path):
    folder, table, ranking = single
    series = sr.read_torques(folder, table)
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    one = sp.write_plots(tmp_path / "one", table, ranking, Motor(), series, jobs=1)
    two = sp.write_plots(tmp_path / "two", table, ranking, Motor(), series, jobs=2)
    assert [p.name for p in one] == [p.name for p in two] == [f"{n}.png" for n in sp.FIGURES]
    for a, b in zip(one, two):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_the_warm_up_changes_no_figure_and_no_setting(large, tmp_path):
    """``warm_up`` (run while the workers compute, so that the figures' processes inherit what it loads) leaves
    matplotlib's settings as they were, and the figures drawn after it are the files drawn before."""
    folder, table, ranking = large
    series = sr.read_torques(folder, table)
    (tmp_path / "before").mkdir()
    (tmp_path / "after").mkdir()
    before = sp.write_plots(tmp_path / "before", table, ranking, Motor(), series, jobs=1)
    settings = dict(matplotlib.rcParams)
    figures = plt.get_fignums()
    sp.warm_up()
    assert dict(matplotlib.rcParams) == settings and plt.get_fignums() == figures  # nothing left open in pyplot
    after = sp.write_plots(tmp_path / "after", table, ranking, Motor(), series, jobs=1)
    for a, b in zip(before, after, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
