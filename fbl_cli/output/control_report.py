"""Reports of `fbl control`: each controller's time series, control_summary.csv, plots, a text table."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fbl_cli.control.run import THESIS_TARGETS, ControlResult
import matplotlib.pyplot as plt
from fbl_cli.output.files import save_figure, write_csv, write_json
from fbl_cli.output.glyphs import drawable


def _series(run, name: str) -> np.ndarray | None:
    col = next((c for c in run.frame.columns if c.split(" [")[0] == name), None)
    return None if col is None else run.frame[col].to_numpy(float)


def _legend(ax, **kwargs) -> None:
    """A legend if anything is labelled (no controller ran far enough to be drawn: none, and no warning)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def plot_tracking(result: ControlResult):
    """Motor angle q and coupler angle theta2 of every controller against the reference."""
    fig, (ax_q, ax_c) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    first = result.runs[0] if result.runs else None
    if first is not None and not first.frame.empty:
        t = _series(first, "time")
        ax_q.plot(t, _series(first, "reference"), "k--", lw=1, label="reference")
        ax_c.plot(t, _series(first, "coupler_angle_reference"), "k--", lw=1, label="θ2(q_ref)")
    for run in result.runs:
        if run.frame.empty:
            continue
        t = _series(run, "time")
        ax_q.plot(t, _series(run, "motor_angle"), lw=1.2, label=drawable(run.name))
        ax_c.plot(t, _series(run, "coupler_angle"), lw=1.2, label=drawable(run.name))
    ax_q.set_ylabel("motor angle q [rad]")
    ax_c.set_ylabel("coupler angle θ2 [rad]")
    ax_c.set_xlabel("time [s]")
    for ax in (ax_q, ax_c):
        ax.grid(alpha=0.3)
        ax.set_ylim(-1.2, 3.2)
    _legend(ax_q, fontsize=8, loc="upper right", ncol=2)
    ax_q.set_title(f"{result.pattern}: closed-loop tracking (limit {result.torque_limit:.3g} N m at the output, "
                   f"read at the {result.torque_limit_at.replace('_', ' ')})", fontsize=9)
    fig.tight_layout()
    return fig


def plot_torque(result: ControlResult):
    """Applied motor torque at the output of every controller, with the limit."""
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for run in result.runs:
        if not run.frame.empty:
            ax.plot(_series(run, "time"), _series(run, "applied_torque"), lw=1, label=drawable(run.name))
    for sign in (1, -1):
        ax.axhline(sign * result.torque_limit, color="r", ls=":", lw=1)
    ax.text(0.99, 0.98, f"limit ±{result.torque_limit:.3g} N m", color="r", transform=ax.transAxes,
            ha="right", va="top", fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque at the output [N m]")
    ax.set_ylim(-1.1 * result.torque_limit, 1.1 * result.torque_limit)
    ax.grid(alpha=0.3)
    _legend(ax, fontsize=8, loc="lower right", ncol=2)
    fig.tight_layout()
    return fig


def plot_deflections(result: ControlResult, links: list[str]):
    """Midpoint transverse deflection (x component) of each flexible link, every controller, in µm."""
    fig, axes = plt.subplots(len(links), 1, figsize=(8, 2.4 * len(links)), sharex=True, squeeze=False)
    for ax, link in zip(axes[:, 0], links):
        for run in result.runs:
            d = None if run.frame.empty else _series(run, f"{link}_horizontal_deflection")
            if d is not None:
                ax.plot(_series(run, "time"), d * 1e6, lw=0.9, label=drawable(run.name))
        ax.set_ylabel(f"{link} midpoint [µm]")
        ax.grid(alpha=0.3)
    _legend(axes[0, 0], fontsize=8, loc="upper right", ncol=2)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def plot_design(run):
    """Hankel singular values, full against reduced Bode magnitude and step response, closed-loop poles."""
    d = run.design
    fig, (ax_h, ax_b, ax_s, ax_p) = plt.subplots(1, 4, figsize=(17, 3.9))
    hsv = np.asarray(d["hankel_singular_values"])
    ax_h.semilogy(np.arange(1, len(hsv) + 1), hsv, "o", ms=3)
    ax_h.axvline(d["kept_stable_order"] + 0.5, color="r", ls=":", lw=1)
    ax_h.set_xlabel("stable state (balanced) [-]")
    ax_h.set_ylabel("Hankel singular value [-]")
    ax_h.set_title(f"kept {d['kept_stable_order']} + {d['unstable_order']} unstable (exact)", fontsize=9)
    w, units = np.asarray(d["omega"]), ["µm" if "deflection" in o else "rad" for o in d["outputs"]]
    for k, (name, unit) in enumerate(zip(d["outputs"], units)):
        ax_b.loglog(w, np.asarray(d["full_magnitude"])[k], color=f"C{k}", label=f"{name} [{unit}/(N m)]")
        ax_b.loglog(w, np.asarray(d["reduced_magnitude"])[k], "--", color=f"C{k}")
        ax_s.plot(d["step_time"], np.asarray(d["full_step"])[:, k], color=f"C{k}")
        ax_s.plot(d["step_time"], np.asarray(d["reduced_step"])[:, k], "--", color=f"C{k}")
    ax_b.set_xlabel("ω [rad/s]")
    ax_b.set_ylabel("|G| (solid full, dashed reduced)")
    ax_b.legend(fontsize=7)
    ax_s.set_xlabel("time [s]")
    ax_s.set_ylabel("unit torque step response")
    ax_s.set_title("open loop, unstable: grows like its real pole", fontsize=8)
    for name, marker in (("closed_loop_poles_reduced", "x"), ("closed_loop_poles_full", ".")):
        p = np.asarray(d.get(name, []), complex)
        slow = p[np.abs(p) < 1e4]
        ax_p.plot(slow.real, slow.imag, marker, label=name.replace("closed_loop_poles_", "LQR + Kalman on the "))
    ax_p.axvline(0, color="k", lw=0.5)
    ax_p.set_xlabel("Re s [1/s]")
    ax_p.set_ylabel("Im s [rad/s]")
    ax_p.set_title("closed-loop poles with |s| < 1e4 (sampled, s = ln z / Ts)", fontsize=8)
    ax_p.legend(fontsize=7)
    for ax in (ax_h, ax_b, ax_s, ax_p):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{drawable(run.name)}: balanced reduction ({d['full_order']} -> {d['reduced_order']} states, "
                 f"bound {d['error_bound']:.2g}) and the linear design", fontsize=10)
    fig.tight_layout()
    return fig


def _fmt(v, spec=".3g") -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return format(v, spec)


def summary_text(result: ControlResult, bounds: dict[str, float] | None = None) -> str:
    """Each controller beside the thesis's rise 0.1 s, settling 0.2 s, no overshoot (at most 2 %, the settling
    band), vibration 0.06 s; '-' where a figure does not apply (a step never risen has no overshoot)."""
    head = (f"{'controller':16s} {'rise1/2 [s]':>13s} {'settle1/2 [s]':>15s} {'oversh1/2 [%]':>14s} "
            f"{'peak T [N m]':>12s} {'branch':>6s} {'vib [s]':>8s} {'targets':>7s}")
    lines = [f"pattern {result.pattern}, torque limit {result.torque_limit:.4g} N m at the output "
             f"({result.torque_limit_at.replace('_', ' ')} reading)", head, "-" * len(head)]
    for r in result.runs:
        m = r.metrics
        if not r.success and not m:
            lines.append(f"{r.name:16s} FAILED: {r.message}")
            continue
        g = lambda key: m.get(key, float("nan"))  # noqa: E731
        lines.append(
            f"{r.name:16s} {_fmt(g('step1_rise_time [s]'))+'/'+_fmt(g('step2_rise_time [s]')):>13s} "
            f"{_fmt(g('step1_settling_time [s]'))+'/'+_fmt(g('step2_settling_time [s]')):>15s} "
            f"{_fmt(g('step1_overshoot [%]'), '.1f')+'/'+_fmt(g('step2_overshoot [%]'), '.1f'):>14s} "
            f"{_fmt(g('peak_applied_torque [N m]')):>12s} {_fmt(m.get('right_branch [-]')):>6s} "
            f"{_fmt(g('vibration_suppression_time [s]')):>8s} {_fmt(m.get('meets_thesis_targets [-]')):>7s}"
            + ("" if r.success else f"  ({r.message})"))
    lines.append(f"{'thesis':16s} {THESIS_TARGETS['rise_time [s]']:>13g} {THESIS_TARGETS['settling_time [s]']:>15g} "
                 f"{'<= ' + format(THESIS_TARGETS['overshoot [%]'], 'g'):>14s} {'':>12s} {'':>6s} "
                 f"{THESIS_TARGETS['vibration_suppression_time [s]']:>8g}")
    for name, value in (bounds or {}).items():
        lines.append(f"bound: {name} = {value:.4g}")
    return "\n".join(lines)


def write_control(result: ControlResult, out: Path, links: list[str]) -> list[str]:
    """Every file of a control run into ``out``; returns the names written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for run in result.runs:
        if not run.frame.empty:
            write_csv(run.frame, out / f"{run.name}_timeseries.csv")
            written.append(f"{run.name}_timeseries.csv")
    write_csv(result.to_frame(), out / "control_summary.csv")
    write_json({"pattern": result.pattern, "torque_limit [N m]": result.torque_limit,
                "torque_limit_at": result.torque_limit_at, "bounds": result.bounds,
                "design": {r.name: {k: v for k, v in r.design.items() if np.ndim(v) == 0}
                           for r in result.runs}}, out / "control.json")
    written += ["control_summary.csv", "control.json"]
    figures = {"tracking": plot_tracking(result), "torque": plot_torque(result)}
    if links:
        figures["deflection"] = plot_deflections(result, links)
    for run in result.runs:
        if "hankel_singular_values" in run.design:
            figures[f"{run.name}_design"] = plot_design(run)
    for name, fig in figures.items():
        save_figure(fig, out / name)
        plt.close(fig)
        written.append(f"{name}.png/svg")
    return written
