"""Reports of `fbl control`: each controller's time series, control_summary.csv, plots, a text table."""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path

import numpy as np

from fbl_cli.control.reduction import REPRESENTED
from fbl_cli.control.run import THESIS_TARGETS, ControlResult
import matplotlib.pyplot as plt
from fbl_cli.output.decimate import decimate_minmax, pixel_columns
from fbl_cli.output.figure_pool import draw_in_processes
from fbl_cli.output.files import keep_layout, save_figure, write_csv, write_json
from fbl_cli.output.glyphs import drawable


def _series(run, name: str) -> np.ndarray | None:
    col = next((c for c in run.frame.columns if c.split(" [")[0] == name), None)
    return None if col is None else run.frame[col].to_numpy(float)


def _legend(ax, **kwargs) -> None:
    """A legend if anything is labelled (no controller ran far enough to be drawn: none, and no warning)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


REFERENCES = {  # what a controller tracks -> (panel, column, label); the panel: 0 motor angle q, 1 coupler angle
    "step": (0, "reference", "step q_ref"),
    "coupler": (1, "coupler_angle_reference", "\u03b82(q_ref)"),
    "shaped": (0, "shaped_reference", "shaped move q_s"),
}


def tracked_reference(run) -> str:
    """Which reference a controller's time series says it tracks: 'shaped' (a shaped_reference column, the
    designed controller's move), 'coupler' (its error column is theta2(q_ref) - theta2: PD on the coupler
    angle), else 'step' (the motor-angle steps).

    The series has no column naming its fed-back reference: the PD's is read off its error, whichever of
    the two errors it matches on most samples (a run-away wraps the angles near its end).
    """
    if _series(run, "shaped_reference") is not None:
        return "shaped"
    e = _series(run, "error")
    parts = [_series(run, n) for n in ("reference", "motor_angle", "coupler_angle_reference", "coupler_angle")]
    if e is None or any(p is None for p in parts) or not len(e):
        return "step"
    q_err = np.nanmedian(np.abs(e - (parts[0] - parts[1])))
    c_err = np.nanmedian(np.abs(e - (parts[2] - parts[3])))
    return "coupler" if c_err < q_err else "step"


def written_frame(run, second_angle: str):
    """A run's time series as written: on a generic study the controllers' ``coupler_angle`` is a copy of the
    study's own sensor ``second_angle`` (already a column), so the copy is left out and its reference named
    after the sensor; the six-bar's frame as it is."""
    if second_angle == "coupler_angle":
        return run.frame
    columns = {c.split(" [")[0]: c for c in run.frame.columns}
    frame = run.frame.drop(columns=[columns["coupler_angle"]]) if "coupler_angle" in columns else run.frame
    ref = columns.get("coupler_angle_reference")
    return frame if ref is None else frame.rename(columns={ref: ref.replace("coupler_angle", second_angle, 1)})


def _tracking_limits(values: list[np.ndarray]) -> tuple[float, float]:
    """A generic study's tracking panel: its references' span with half of it again on either side (a
    runaway leaves the axes rather than flattening what was tracked)."""
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(1)
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    pad = max(0.5 * (hi - lo), 0.1)
    return lo - pad, hi + pad


def held_points(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) without the points inside a run of equal values: the same line (a step is its corners), drawn
    from a few points instead of thousands."""
    keep = np.ones(len(y), bool)
    if len(y) > 2:
        keep[1:-1] = (y[1:-1] != y[:-2]) | (y[1:-1] != y[2:])
    return t[keep], y[keep]


def _run_label(run) -> str:
    name = drawable(run.name)
    return name if run.success else f"{name} (failed: {run.message.split(':')[-1].strip()})"


def plot_tracking(result: ControlResult):
    """Motor angle q and coupler angle theta2 of every controller, each panel with the references drawn on it
    and, in the legend, who tracks which: the steps q_ref, theta2(q_ref), the designed controller's shaped move.
    A generic study that names no ``control.sensor`` measures q alone: one panel."""
    if result.second_measured:
        fig, (ax_q, ax_c) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.08, top=0.95, hspace=0.08)  # fixed: no layout pass
        axes = (ax_q, ax_c)
    else:
        fig, ax_q = plt.subplots(figsize=(8, 3.6))
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.92)
        ax_c, axes = None, (ax_q,)
    runs = [r for r in result.runs if not r.frame.empty]
    kinds = {run.name: tracked_reference(run) for run in runs}
    second = result.second_angle
    for kind in ("step", "coupler") if ax_c is not None else ("step",):  # shared by every run: drawn once
        panel, column, name = REFERENCES[kind]
        if kind == "coupler" and second != "coupler_angle":
            name = f"{second}(q_ref)"
        source = next((run for run in runs if _series(run, column) is not None), None)
        if source is not None:
            who = [drawable(n) for n, k in kinds.items() if k == kind]
            line = held_points(_series(source, "time"), _series(source, column))
            axes[panel].plot(*line, "k--", lw=1.1, zorder=3,
                             label=f"{name}: tracked by {', '.join(who)}" if who else f"{name} (tracked by none)")
    panel, column, name = REFERENCES["shaped"]
    for run in runs:  # each designed controller's own move
        if kinds[run.name] == "shaped":
            line = held_points(_series(run, "time"), _series(run, column))
            axes[panel].plot(*line, color="k", ls=(0, (4, 1.5, 1, 1.5)), lw=1.1, zorder=3,
                             label=f"{name}: tracked by {drawable(run.name)}")
    for k, run in enumerate(result.runs):
        if run.frame.empty:
            continue
        t, columns = _series(run, "time"), pixel_columns(fig)  # lines thinned to what the pixels show, peaks kept
        ax_q.plot(*decimate_minmax(t, _series(run, "motor_angle"), columns), color=f"C{k % 10}", lw=1.2,
                  label=_run_label(run))
        if ax_c is not None and _series(run, "coupler_angle") is not None:
            ax_c.plot(*decimate_minmax(t, _series(run, "coupler_angle"), columns), color=f"C{k % 10}", lw=1.2)
    ax_q.set_ylabel("motor angle q [rad]")
    if ax_c is not None:
        ax_c.set_ylabel("coupler angle \u03b82 [rad]" if second == "coupler_angle" else f"{second} [rad]")
    axes[-1].set_xlabel("time [s]")
    for k, ax in enumerate(axes):
        ax.grid(alpha=0.3)
        if second == "coupler_angle":  # the thesis's move: fixed, 1 rad apart, labels enough to read
            ax.set_ylim(-1.2, 3.2)
            ax.set_yticks(range(-1, 4))
        else:
            columns = ("reference", "shaped_reference") if k == 0 else ("coupler_angle_reference",)
            ax.set_ylim(*_tracking_limits([v for run in runs for c in columns
                                           if (v := _series(run, c)) is not None]))
        _legend(ax, fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside, off the data
        # (past the figure's edge: the saved file's tight box takes it in)
    ax_q.set_title(f"{result.pattern}: closed-loop tracking (limit {result.torque_limit:.3g} N m at the output, "
                   f"read at the {result.torque_limit_at.replace('_', ' ')})", fontsize=9)
    return fig


def plot_torque(result: ControlResult):
    """Applied motor torque at the output of every controller, with the limit, named above its line."""
    fig, ax = plt.subplots(figsize=(8, 3.8))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.13, top=0.97)  # fixed: no layout pass per save
    for k, run in enumerate(result.runs):
        if not run.frame.empty:
            ax.plot(*decimate_minmax(_series(run, "time"), _series(run, "applied_torque"), pixel_columns(fig)),
                    color=f"C{k % 10}", lw=1, label=_run_label(run))
    for sign in (1, -1):
        ax.axhline(sign * result.torque_limit, color="r", ls=":", lw=1,
                   label=f"limit \u00b1{result.torque_limit:.3g} N m at the output" if sign > 0 else None)
    # the applied torque is saturated at the limit, so above the line there is never a curve
    ax.annotate(f"limit +{result.torque_limit:.3g} N m", (0.005, result.torque_limit),
                xycoords=("axes fraction", "data"), xytext=(0, 2), textcoords="offset points", va="bottom",
                color="r", fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque at the output [N m]")
    ax.set_ylim(-1.15 * result.torque_limit, 1.2 * result.torque_limit)
    ax.grid(alpha=0.3)
    _legend(ax, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, fontsize=8, frameon=False)  # below: off the data
    return fig


def plot_deflections(result: ControlResult, links: list[str]):
    """Midpoint transverse deflection (x component) of each flexible link, every controller, in µm."""
    fig, axes = plt.subplots(len(links), 1, figsize=(8, 2.4 * len(links)), sharex=True, squeeze=False)
    for ax, link in zip(axes[:, 0], links):
        for run in result.runs:
            d = None if run.frame.empty else _series(run, f"{link}_horizontal_deflection")
            if d is not None:
                ax.plot(*decimate_minmax(_series(run, "time"), d * 1e6, pixel_columns(fig)), lw=0.9,
                        label=drawable(run.name))
        ax.set_ylabel(f"{link} midpoint [µm]")
        ax.grid(alpha=0.3)
    _legend(axes[0, 0], fontsize=8, loc="upper right", ncol=2)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def dominant_rate() -> float:
    """|Re s| [1/s] beyond which a closed-loop pole no longer shapes the response: one that decays to 2 % within
    a tenth of the thesis's settling time (4 / (0.1 * 0.2 s) = 200 1/s)."""
    return 4.0 / (0.1 * THESIS_TARGETS["settling_time [s]"])


POLE_SETS = (("closed_loop_poles_reduced", "x", "C0", "LQR + Kalman on the reduced model"),
             ("closed_loop_poles_full", ".", "C1", "LQR + Kalman on the full model"))


def plot_design(run):
    """Hankel singular values, full against reduced Bode magnitude and step response; closed-loop poles in the
    dominant region (|Re s| < ``dominant_rate``), and every pole on a split (linear, then log) real axis."""
    d = run.design
    fig = plt.figure(figsize=(13, 8.2))
    grid = fig.add_gridspec(2, 3, left=0.06, right=0.99, bottom=0.07, top=0.91, wspace=0.27, hspace=0.36)  # fixed
    ax_h, ax_b, ax_s = (fig.add_subplot(grid[0, k]) for k in range(3))
    ax_p, ax_all = fig.add_subplot(grid[1, :2]), fig.add_subplot(grid[1, 2])
    hsv = np.asarray(d["hankel_singular_values"])
    ax_h.semilogy(np.arange(1, len(hsv) + 1), hsv, "o", ms=3)
    ax_h.axvline(d["kept_stable_order"] + 0.5, color="r", ls=":", lw=1)
    ax_h.set_xlabel("stable state (balanced) [-]")
    ax_h.set_ylabel("Hankel singular value [-]")
    ax_h.set_title(f"kept {d['kept_stable_order']} + {d['unstable_order']} unstable (exact)", fontsize=10)
    w, units = np.asarray(d["omega"]), ["µm" if "deflection" in o else "rad" for o in d["outputs"]]
    errors = d.get("channel_median_error", [math.nan] * len(units))
    for k, (name, unit) in enumerate(zip(d["outputs"], units)):
        ax_b.loglog(w, np.asarray(d["full_magnitude"])[k], color=f"C{k}",
                    label=f"{name} [{unit}/(N m)]\n  median error {errors[k]:.1%}"
                          + ("" if errors[k] <= REPRESENTED else f" > {REPRESENTED:.0%}: NOT represented"))
        ax_b.loglog(w, np.asarray(d["reduced_magnitude"])[k], "--", color=f"C{k}")
        ax_s.plot(d["step_time"], np.asarray(d["full_step"])[:, k], color=f"C{k}")
        ax_s.plot(d["step_time"], np.asarray(d["reduced_step"])[:, k], "--", color=f"C{k}")
    ax_b.set_xlabel("ω [rad/s]")
    ax_b.set_ylabel("|G| (solid full, dashed reduced)")
    ax_b.legend(fontsize=7, loc="lower left")
    ax_s.set_xlabel("time [s]")
    ax_s.set_ylabel("unit torque step response")
    ax_s.set_title("open loop, unstable: grows like its real pole", fontsize=10)
    _pole_maps(ax_p, ax_all, d)
    for ax in (ax_h, ax_b, ax_s, ax_p, ax_all):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{drawable(run.name)}: balanced reduction ({d['full_order']} -> {d['reduced_order']} states, "
                 f"bound {d['error_bound']:.2g}) and the linear design", fontsize=11)
    keep_layout(fig)  # the fixed grid fits the canvas: written as it is, drawn once
    return fig


def _pole_maps(ax_p, ax_all, d) -> None:
    """The dominant region on ``ax_p`` (the poles beyond it counted in its title), every pole on ``ax_all``."""
    rate, settle = dominant_rate(), THESIS_TARGETS["settling_time [s]"]
    sets = [(np.asarray(d.get(name, []), complex), marker, colour, label) for name, marker, colour, label in POLE_SETS]
    near = [p[p.real > -rate] for p, *_ in sets]
    slow = np.concatenate(near) if near else np.array([], complex)
    right = max(0.1 * rate, 1.2 * float(slow.real.max(initial=0.0)))
    height = max(0.5 * rate, 1.25 * float(np.abs(slow.imag).max(initial=0.0)))
    fast = []
    for (p, marker, colour, label), shown in zip(sets, near):
        ax_p.plot(shown.real, shown.imag, marker, color=colour, ms=8 if marker == "x" else 9, mew=1.5, label=label)
        ax_all.plot(p.real, p.imag, marker, color=colour, ms=6, mew=1.2)
        if len(p) > len(shown):
            fast.append(f"{len(p) - len(shown)} of {len(p)} {label.split(' on the ')[1].split(' ')[0]}")
    ax_p.axvline(0, color="k", lw=0.6)
    ax_p.axvline(-4.0 / settle, color="0.4", ls="--", lw=0.9,
                 label=f"Re s = -{4.0 / settle:g} 1/s: right of it, slower than the {settle:g} s settling (2 %)")
    ax_p.set_xlim(-1.05 * rate, right)
    ax_p.set_ylim(-height, height)
    ax_p.set_xlabel("Re s [1/s]")
    ax_p.set_ylabel("Im s [rad/s]")
    ax_p.set_title(f"closed-loop poles (sampled, s = ln z / Ts), dominant region Re s > -{rate:g} 1/s"
                   + (f"\nfaster, not shown here: {', '.join(fast)} (right panel)" if fast else ""), fontsize=10)
    ax_p.legend(fontsize=8, loc="upper left")
    everything = np.concatenate([p for p, *_ in sets]) if sets else np.array([], complex)
    ax_all.axvspan(-rate, right, color="0.9", lw=0, zorder=0, label="the dominant region (left panel)")
    ax_all.axvline(0, color="k", lw=0.6)
    ax_all.set_xscale("symlog", linthresh=rate, linscale=1.0)
    ax_all.set_xlim(1.3 * float(everything.real.min(initial=-rate)), right)
    ax_all.set_xlabel(f"Re s [1/s] (linear within \u00b1{rate:g}, log beyond)")
    ax_all.set_ylabel("Im s [rad/s]")
    ax_all.set_title(f"all {len(everything)} closed-loop poles", fontsize=10)
    ax_all.legend(fontsize=8, loc="upper left")


def _fmt(v, spec=".3g") -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return format(v, spec)


def plant_line(plant: dict) -> str:
    """One line on how the plant differs from the model the controllers were built on (control.plant)."""
    p = plant
    parts = [f"{k} {v['nominal']:g} -> {v['plant']:g}" if isinstance(v["plant"], (int, float)) else
             f"{k} {v['nominal']} -> {v['plant']}" for k, v in p.get("fields", {}).items()]
    parts += [f"payload {x['mass']:g} kg on {x['link']} at {x['at']:g} of its length" for x in p.get("payloads", [])]
    if p.get("measurement_delay [s]"):
        parts.append(f"measurement delay {1e3 * p['measurement_delay [s]']:g} ms")
    if p.get("computation_delay [-]"):
        parts.append("one-sample computation delay")
    if p.get("encoder_counts [-]"):
        parts.append(f"encoder {p['encoder_counts [-]']} counts/turn")
    if p.get("torque_constant_factor [-]", 1.0) != 1.0:
        parts.append(f"torque constant x{p['torque_constant_factor [-]']:g}")
    return "plant != model (controllers from the nominal study): " + ", ".join(parts)


def summary_text(result: ControlResult, bounds: dict[str, float] | None = None) -> str:
    """Each controller beside the thesis's rise 0.1 s, settling 0.2 s, no overshoot (at most 2 %, the settling
    band), vibration 0.06 s; '-' where a figure does not apply (a step never risen has no overshoot)."""
    head = (f"{'controller':16s} {'rise1/2 [s]':>13s} {'settle1/2 [s]':>15s} {'oversh1/2 [%]':>14s} "
            f"{'peak T [N m]':>12s} {'branch':>6s} {'vib [s]':>8s} {'targets':>7s} {'status':>8s}")
    lines = [f"pattern {result.pattern}, torque limit {result.torque_limit:.4g} N m at the output "
             f"({result.torque_limit_at.replace('_', ' ')} reading)", head, "-" * len(head)]
    if result.plant.get("perturbed"):
        lines.insert(1, plant_line(result.plant))
    for r in result.runs:
        m = r.metrics
        if not m:
            lines.append(f"{r.name:16s} {r.status.upper()}: {r.reason or r.message}")
            continue
        g = lambda key: m.get(key, float("nan"))  # noqa: E731
        lines.append(
            f"{r.name:16s} {_fmt(g('step1_rise_time [s]'))+'/'+_fmt(g('step2_rise_time [s]')):>13s} "
            f"{_fmt(g('step1_settling_time [s]'))+'/'+_fmt(g('step2_settling_time [s]')):>15s} "
            f"{_fmt(g('step1_overshoot [%]'), '.1f')+'/'+_fmt(g('step2_overshoot [%]'), '.1f'):>14s} "
            f"{_fmt(g('peak_applied_torque [N m]')):>12s} {_fmt(m.get('right_branch [-]')):>6s} "
            f"{_fmt(g('vibration_suppression_time [s]')):>8s} {_fmt(m.get('meets_thesis_targets [-]')):>7s} {r.status:>8s}")
    lines.append(f"{'thesis':16s} {THESIS_TARGETS['rise_time [s]']:>13g} {THESIS_TARGETS['settling_time [s]']:>15g} "
                 f"{'<= ' + format(THESIS_TARGETS['overshoot [%]'], 'g'):>14s} {'':>12s} {'':>6s} "
                 f"{THESIS_TARGETS['vibration_suppression_time [s]']:>8g}")
    for r in result.runs:
        if r.status != "ok" and r.metrics:
            lines.append(f"{r.name} {r.status}: {r.reason or r.message}")
        for warning in r.design.get("warnings", []):
            lines.append(f"{r.name} warning: {warning}")
    for name, value in (bounds or {}).items():
        lines.append(f"bound: {name} = {value:.4g}")
    return "\n".join(lines)


def loop_json(result: ControlResult) -> dict:
    """control.json's ``loop_analysis`` (margins per controller and pose), when it was run."""
    a = result.loop_analysis
    warnings = {r.name: r.design["warnings"] for r in result.runs if r.design.get("warnings")}
    return ({} if a is None else {"loop_analysis": a.to_dict()}) | ({"warnings": warnings} if warnings else {})


def write_control(result: ControlResult, out: Path, links: list[str], origin: dict | None = None,
                  svg: bool = False, jobs: int = 1) -> list[str]:
    """Every file of a control run into ``out``; returns the names written.

    ``origin``: the run's provenance and study hash (``output.provenance``), recorded in control.json.
    With ``jobs`` > 1 the figures are drawn in up to that many forked processes while this one writes
    the CSV and JSON files (``output.figure_pool``): the same files as one after the other.
    """
    out.mkdir(parents=True, exist_ok=True)
    analysis = result.loop_analysis
    margins = analysis is not None and bool(analysis.margins)
    figures = {"tracking": lambda: plot_tracking(result), "torque": lambda: plot_torque(result)}
    if links:
        figures["deflection"] = lambda: plot_deflections(result, links)
    for run in result.runs:
        if "hankel_singular_values" in run.design:
            figures[f"{run.name}_design"] = partial(plot_design, run)
    if margins:
        from fbl_cli.output.loop_plots import plot_loop_margins
        figures["loop_margins"] = partial(plot_loop_margins, analysis)
    order = sorted(figures, key=lambda name: name != "loop_margins")  # the longest to draw first
    written = []

    def tables():
        for run in result.runs:
            if not run.frame.empty:
                write_csv(written_frame(run, result.second_angle), out / f"{run.name}_timeseries.csv")
                written.append(f"{run.name}_timeseries.csv")
        write_csv(result.to_frame(), out / "control_summary.csv")
        write_json({"pattern": result.pattern, "torque_limit [N m]": result.torque_limit,
                    "torque_limit_at": result.torque_limit_at, "bounds": result.bounds, "plant": result.plant,
                    "design": {r.name: {k: v for k, v in r.design.items() if np.ndim(v) == 0}
                               for r in result.runs}, **loop_json(result), **(origin or {})}, out / "control.json")
        written.extend(["control_summary.csv", "control.json"])
        if margins:
            write_csv(analysis.to_frame(), out / "loop_margins.csv")
            write_csv(analysis.bode_frame(), out / "loop_bode.csv")
            written.extend(["loop_margins.csv", "loop_bode.csv"])

    draw_in_processes([partial(_save, figures[name], out / name, svg) for name in order], jobs, tables)
    return written + [f"{name}.png" + ("/svg" if svg else "") for name in figures]


def _save(draw, path: Path, svg: bool) -> list[Path]:
    """Draw one figure and write it (PNG, and SVG with ``svg``); the files written."""
    fig = draw()
    files = save_figure(fig, path, svg)
    plt.close(fig)
    return files
