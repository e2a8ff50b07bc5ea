"""Plots and text summaries of `fbl simulate` (inverse and forward dynamics, motor sizing) and `fbl modes`.

matplotlib (0.3-0.5 s to import) loads in the plotting functions: the summaries need none of it, and
`fbl simulate` draws in a process that loaded it while the run was computed (``output.figure_process``).
"""

from __future__ import annotations

import numpy as np

from fbl_cli.dynamics.forward import ForwardDynamicsResult
from fbl_cli.dynamics.inverse import InverseDynamicsResult
from fbl_cli.dynamics.modes import ModalResult
from fbl_cli.dynamics.history import body_points, drawing, point_displacement, size
from fbl_cli.dynamics.inverse import column_name
from fbl_cli.output.decimate import decimate_minmax, pixel_columns


SI_PREFIXES = ((1.0, ""), (1e-3, "m"), (1e-6, "\u00b5"), (1e-9, "n"))  # below 1 nm: still nm


def si_unit(values, unit: str = "m") -> tuple[float, str]:
    """(factor, unit) for showing ``values`` [unit]: the largest SI prefix leaving the largest |value| >= 1.

    E.g. deflections of 2e-9 m read in nm, 1.8e-5 m in \u00b5m (the micro sign); all zero or nan: the bare unit.
    """
    v = np.abs(np.asarray(values, float))
    top = float(np.nanmax(v)) if v.size and np.any(np.isfinite(v)) else 0.0
    if not top > 0:
        return 1.0, unit
    for factor, prefix in SI_PREFIXES:
        if top >= factor:
            return factor, prefix + unit
    return SI_PREFIXES[-1][0], SI_PREFIXES[-1][1] + unit


def _who(name: str, pattern: str) -> str:
    """'study thesis, pattern FFR-RR' (whichever is known)."""
    parts = ([f"study {name}"] if name else []) + ([f"pattern {pattern}"] if pattern else [])
    return ", ".join(parts)


def plot_torque(result: InverseDynamicsResult, motor_limit: float | None = None, study_name: str = ""):
    """Driving torque (force) with the reference on a second axis; the legend below the axes, clear of the curves."""
    import matplotlib.pyplot as plt

    f = result.frame
    t = f[column_name(f, "time")].to_numpy(float)
    kind = "torque" if any(c.startswith("driving_torque") for c in f.columns) else "force"
    column = column_name(f, f"driving_{kind}")
    unit = column.split("[")[1].rstrip("]")
    fig, ax = plt.subplots(figsize=(8, 4.4), layout="constrained")
    columns = pixel_columns(fig)
    ax.plot(*decimate_minmax(t, f[column].to_numpy(float), columns), color="C0", label=f"driving {kind} [{unit}]")
    top = float(np.max(np.abs(f[column]))) if len(f) else 0.0
    if motor_limit and top and motor_limit > 2.0 * top:  # drawn, it would flatten the curve
        ax.plot([], [], ls="none", label=f"motor limit {motor_limit:.3g} {unit} at the output (off scale)")
    elif motor_limit:
        for sign in (1, -1):
            ax.axhline(sign * motor_limit, color="C3", ls="--", lw=0.8,
                       label=f"motor limit \u00b1{motor_limit:.3g} {unit} at the output" if sign > 0 else None)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"driving {kind} [{unit}]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ref = next(c for c in f.columns if c.split(" [")[0] in ("motor_angle_reference", "driver_reference"))
    if ref.endswith("[rad]"):
        ax2.plot(*decimate_minmax(t, np.degrees(f[ref].to_numpy(float)), columns), color="0.5", ls=":",
                 label="reference angle [deg] (right axis)")
        ax2.set_ylabel("reference angle [deg]")
    else:
        ref_unit = ref.split("[")[1].rstrip("]")
        ax2.plot(*decimate_minmax(t, f[ref].to_numpy(float), columns), color="0.5", ls=":",
                 label=f"reference [{ref_unit}] (right axis)")
        ax2.set_ylabel(f"reference [{ref_unit}]")
    who = _who(study_name, result.pattern)
    ax.set_title(f"Inverse dynamics, {who}" if who else "Inverse dynamics")
    handles = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)), fontsize=8, frameon=False)
    return fig


def plot_deflections(result: InverseDynamicsResult, deflection_sensors: dict[str, list[str]], study_name: str = ""):
    """Per flexible link: the largest transverse node deflection and the midpoint's horizontal component."""
    import matplotlib.pyplot as plt

    f = result.frame
    t = f[column_name(f, "time")].to_numpy(float)
    links = list(deflection_sensors)
    fig, axes = plt.subplots(max(1, len(links)), 1, figsize=(8, 1.0 + 2.2 * max(1, len(links))), sharex=True,
                             squeeze=False, layout="constrained")
    columns = pixel_columns(fig)
    for ax, link in zip(axes[:, 0], links):
        nodes = np.column_stack([f[column_name(f, n)] for n in deflection_sensors[link]])
        worst = np.argmax(np.max(np.abs(nodes), axis=0))
        six_bar = any(c.startswith(f"{link}_horizontal_deflection ") for c in f.columns)  # else generic: the tip's
        second = f[column_name(f, f"{link}_{'horizontal' if six_bar else 'tip'}_deflection")].to_numpy(float)
        factor, unit = si_unit(np.concatenate([nodes[:, worst], second]))
        ax.plot(*decimate_minmax(t, nodes[:, worst] / factor, columns),
                label=f"transverse, node {worst + 1} of {nodes.shape[1]} (largest)")
        ax.plot(*decimate_minmax(t, second / factor, columns), alpha=0.8,
                label="horizontal (x) component, midpoint" if six_bar else "tip, transverse to the tangent at the start")
        ax.set_ylabel(f"link {link} [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncol=2)
        ax.margins(y=0.25)  # room for the legend above the curves
    if not links:
        axes[0, 0].text(0.5, 0.5, "all links rigid: no deflection", ha="center", transform=axes[0, 0].transAxes)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Link deflection from the pin-to-pin chord, " + (_who(study_name, result.pattern) or "the mechanism"))
    return fig


def inverse_summary(result: InverseDynamicsResult) -> str:
    """Peak/RMS torque, peak deflection per link, residual vibration: one line each."""
    if not result.success:
        return f"pattern {result.pattern}: FAILED: {result.message}"
    m = result.metrics
    lines = [f"pattern {result.pattern or '(generic mechanism)'}: {result.stats['bodies']} bodies, "
             f"{result.stats['coordinates']} coordinates, {result.stats['steps']} steps"]
    if "peak_torque [N m]" in m:
        lines += [f"  peak driving torque   {m['peak_torque [N m]']:.4f} N m",
                  f"  RMS driving torque    {m['rms_torque [N m]']:.4f} N m"]
    if "peak_force [N]" in m:
        lines += [f"  peak driving force    {m['peak_force [N]']:.4f} N",
                  f"  RMS driving force     {m['rms_force [N]']:.4f} N"]
    for key, value in m.items():
        if key.startswith("peak_deflection_"):
            link = key.split("_")[2].split(" ")[0]
            lines.append(f"  link {link:<3} peak deflection {value * 1e6:9.3f} um, residual vibration "
                         f"{m[f'residual_vibration_{link} [m]'] * 1e6:9.3f} um")
            if f"quasi_static_drift_{link} [m]" in m:
                drift = m[f"quasi_static_drift_{link} [m]"]
                lines.append(f"  link {link:<3} quasi-static drift over a hold {drift * 1e6:9.3f} um")
    lines += _hold_lines(m)
    lines.append(f"  max constraint residual {result.stats['max_constraint_residual [m]']:.2e} m")
    return "\n".join(lines)


def plot_motion(result: ForwardDynamicsResult):
    """A forward-dynamics run: joint angles, joint slides (if any) and the change of mechanical energy."""
    import matplotlib.pyplot as plt

    f = result.frame
    t = f[column_name(f, "time")]
    groups = [("joint angle [rad]", [c for c in f.columns if c.endswith("_angle [rad]")]),
              ("joint slide [m]", [c for c in f.columns if c.endswith("_slide [m]")])]
    groups = [g for g in groups if g[1]]
    fig, axes = plt.subplots(len(groups) + 1, 1, figsize=(8, 2.6 * (len(groups) + 1)), sharex=True, squeeze=False)
    for ax, (label, columns) in zip(axes[:, 0], groups):
        for c in columns:
            ax.plot(t, f[c], label=c.split(" [")[0])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    energy = f["mechanical_energy [J]"]
    ax = axes[-1, 0]
    ax.plot(t, energy - energy.iloc[0], color="C3")
    ax.set_ylabel("energy change [J]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    start = "static equilibrium" if result.start == "equilibrium" else "the given initial conditions"
    fig.suptitle(f"Forward dynamics from {start}")
    return fig


def forward_summary(result: ForwardDynamicsResult) -> str:
    """Start, size, each joint coordinate's range and the energy change: one line each."""
    if not result.success:
        return f"forward dynamics: FAILED: {result.message}"
    m, s = result.metrics, result.stats
    start = "static equilibrium" if result.start == "equilibrium" else "the given initial conditions"
    lines = [f"forward dynamics (generic mechanism) from {start}: {s['bodies']} bodies, {s['coordinates']} "
             f"coordinates, {s['steps']} steps"]
    for key, low in m.items():
        if key.startswith("min_"):
            name, unit = key[4:].split(" [")
            lines.append(f"  {name:<20} from {low:.6g} to {m[f'max_{name} [{unit}']:.6g} {unit.rstrip(']')}")
    lines.append(f"  mechanical energy     {m['initial_energy [J]']:.6g} J at the start, {m['final_energy [J]']:.6g} J "
                 f"at the end, largest change {m['max_energy_change [J]']:.3g} J")
    lines.append(f"  max constraint residual {s['max_constraint_residual [m]']:.2e} m")
    return "\n".join(lines)


def motor_sizing_summary(sizing) -> str:
    """The motor sizing of one run (``fbl_cli.dynamics.motor_sizing.MotorSizing``): a line per quantity and the verdict."""
    if not sizing.success:
        return f"  motor sizing: {sizing.message}"
    m, mo = sizing.metrics(), sizing.motor
    other = "output" if mo.torque_limit_at == "motor_shaft" else "motor_shaft"
    other_limit = mo.output_torque_limit(other)
    reading = lambda r: "motor-shaft" if r == "motor_shaft" else "output"  # noqa: E731
    lines = [f"  peak torque with rotor {m['peak_torque_with_rotor [N m]']:.4f} N m at the output, "
             f"{m['peak_motor_torque [N m]']:.4g} N m at the motor shaft (rotor J N^2 = "
             f"{mo.reflected_inertia():.3g} kg m^2)",
             f"  torque limit {mo.output_torque_limit():.4g} N m at the output ({reading(mo.torque_limit_at)} "
             f"reading, the study's); {other_limit:.4g} N m ({reading(other)} reading)",
             f"  motor speed  {m['peak_motor_speed [rad/s]']:.4g} rad/s peak, max {mo.max_speed:.4g} rad/s",
             f"  current      {m['peak_current [A]']:.4g} A peak; voltage {m['peak_voltage [V]']:.4g} V peak "
             f"(R I + Ke N w), supply {mo.supply_voltage:.4g} V",
             f"  RMS motor torque {m['rms_motor_torque [N m]']:.4g} N m at the shaft, continuous rating "
             f"{mo.continuous_torque:.4g} N m ({m['continuous_torque_ratio [-]']:.3g} x)"]
    for name, tag in ((mo.torque_limit_at, " (the study's)"), (other, "")):
        why = sizing.reasons_under(name)
        verdict = "feasible" if not why else "infeasible: " + "; ".join(why)
        lines.append(f"  {reading(name)} reading{tag}: {verdict}")
    lines += [f"  warning: {w}" for w in sizing.warnings]
    return "\n".join(lines)


def _hold_lines(m: dict[str, float]) -> list[str]:
    """One line per hold: settled as a mechanism or not, with the coupler and r1 tension rates at its end."""
    lines, k = [], 1
    while f"hold_{k}_settled [-]" in m:
        flag = m[f"hold_{k}_settled [-]"]
        state = "not judged (too few samples)" if flag != flag else ("settled" if flag else "NOT settled")
        lines.append(f"  hold {k}: mechanism {state}; at its end the coupler angle changes at "
                     f"{m[f'hold_{k}_coupler_creep_rate [rad/s]']:.3g} rad/s, the r1 tension at "
                     f"{m[f'hold_{k}_r1_tension_rate [N/s]']:.3g} N/s")
        k += 1
    return lines


MODE_SHARE = 0.06  # a mode shape's largest displacement, drawn, as a share of the mechanism's size


def drawn_modes(md, count: int) -> tuple[list[int], list[int]]:
    """(drawn, listed) of the ``count`` lowest modes: the shapes worth drawing (oscillatory modes, and a real
    pole that does not decay: its shape is the way the mechanism runs off) and the decaying real poles, which
    are no vibration (-3.9e4 1/s: the LPM damping of a unit), named only."""
    drawn = [k for k in range(count) if md.kind[k] != "real" or bool(md.unstable[k])]
    return drawn, [k for k in range(count) if k not in drawn]


def _balanced_grid(n: int, most: int = 4) -> tuple[int, int]:
    """(rows, cols) holding n panels, at most ``most`` a row, the rows as even as can be (5: 3 + 2, 6: 3 + 3)."""
    rows = max(1, -(-n // most))
    return rows, max(1, -(-n // rows))


def plot_modes(result: ModalResult, count: int = 4):
    """Shapes of the oscillatory modes among the ``count`` lowest (links pin to pin through their LPM nodes) over
    the held pose, as even rows of up to 4; a decaying real pole is not a vibration: named below, not drawn.

    Each point moves by its linear displacement under the shape (``history.point_displacement``),
    the largest MODE_SHARE of the mechanism's size; a scale bar gives the size; a key names the link colours.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    drw, q0, md = drawing(result.built), result.q, result.modes
    count = min(count, md.shapes.shape[1])
    drawn, listed = drawn_modes(md, count)
    rows, cols = _balanced_grid(len(drawn))
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols + (1.5 if cols == 1 else 0), 3.2 * rows + 1.1),
                             squeeze=False, layout="constrained")
    for ax in axes.ravel()[len(drawn):] if drawn else ():
        fig.delaxes(ax)  # no empty panels
    base = body_points(drw, q0)
    extent = size(drw, q0)
    bar = 10.0 ** np.floor(np.log10(0.4 * extent))
    colours = [f"C{c % 10}" for c in range(len(drw.chain_names))]
    for ax, k in zip(axes.ravel(), drawn):
        ax.set_aspect("equal")
        ax.axis("off")
        disp = point_displacement(drw, q0, md.shapes[:, k].real)
        moved = base + MODE_SHARE * extent / (np.max(np.abs(disp)) or 1.0) * disp
        for c, idx in enumerate(drw.chains()):
            ax.plot(base[idx, 0], base[idx, 1], color="0.78", lw=3, solid_capstyle="round")
            ax.plot(moved[idx, 0], moved[idx, 1], color=colours[c], lw=1.5)
        ax.plot(drw.ground[:, 0], drw.ground[:, 1], ls="none", marker="^", ms=7, color="0.3")
        lo = np.vstack([base, moved]).min(0)
        ax.plot([lo[0], lo[0] + bar], [lo[1] - 0.08 * extent] * 2, color="k", lw=1.5)
        ax.text(lo[0] + bar / 2, lo[1] - 0.1 * extent, f"{bar:g} m", ha="center", va="top", fontsize=7)
        vibration = md.kind[k] == "oscillatory"
        ax.set_title(f"mode {k + 1}: {mode_label(md, k)}" + ("" if vibration else "\nnot a vibration"), fontsize=9,
                     color="k" if vibration else "C3")
    if not drawn:
        ax = axes[0, 0]
        ax.axis("off")
        ax.text(0.5, 0.5, f"no oscillatory mode among the {count} lowest", ha="center", va="center",
                transform=ax.transAxes, fontsize=9)
    handles = [Line2D([], [], color="0.78", lw=3, label="held pose (undeformed)"),
               Line2D([], [], color="k", lw=1.5, label=f"mode shape, largest displacement {MODE_SHARE:.0%} of "
                                                       f"the size ({extent:.3g} m)")]
    if len(drw.chain_names) <= 10:  # the key of the link colours
        six = bool(result.pattern)
        handles += [Line2D([], [], color=colours[c], lw=1.5, label=f"link {n}" if six else n)
                    for c, n in enumerate(drw.chain_names)]
    note = None
    if listed:
        note = ("not drawn, real poles that decay without oscillating (no vibration to draw): "
                + "; ".join(f"mode {k + 1} {md.growth_rate[k]:.4g} 1/s" for k in listed) + " (all in modes.csv)")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8, frameon=False,
               title=note, title_fontsize=8)
    what = f"the {len(drawn)} oscillatory of the {count} lowest modes" if listed else f"the {count} lowest modes"
    fig.suptitle(f"Pattern {result.pattern}, motor held at q = {result.angle:.4g} rad: {what} "
                 "(linear shapes, amplitude arbitrary)", fontsize=10)
    return fig


def mode_label(md, k: int) -> str:
    """Two lines naming one mode by its kind: frequency and damping, or a real pole's rate."""
    if md.kind[k] == "oscillatory":
        zeta = md.damping_ratio[k]
        damping = f"damping ratio {zeta:.3g}" if np.isfinite(zeta) else "damping ratio not computed"
        return f"{md.natural_frequency[k]:.1f} Hz\n({damping})"
    if md.kind[k] == "real":
        return f"real pole {md.growth_rate[k]:+.4g} 1/s\n({'unstable' if md.unstable[k] else 'decaying'})"
    return "neutral\n(pole at 0)"


def modes_summary(result: ModalResult) -> str:
    """Holding torque, stability and one line per mode (kind, frequencies, damping, growth rate)."""
    if not result.success:
        return f"pattern {result.pattern} at q = {result.angle:.4g} rad: FAILED: {result.message}"
    md = result.modes
    lines = [f"pattern {result.pattern}, motor held at q = {result.angle:.4g} rad: holding torque "
             f"{result.holding_torque:.5f} N m",
             f"  {md.stability_message}",
             "  mode  kind         natural [Hz]  damped [Hz]  damping ratio  growth rate [1/s]"]
    for k in range(len(md.kind)):
        lines.append(f"  {k + 1:4d}  {md.kind[k]:<11}  {md.natural_frequency[k]:12.2f}  "
                     f"{md.damped_frequency[k]:11.2f}  {md.damping_ratio[k]:13.4g}  {md.growth_rate[k]:17.5g}"
                     + ("  unstable" if md.unstable[k] else ""))
    return "\n".join(lines)
