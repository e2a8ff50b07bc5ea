"""Text and figure of a static study (``dynamics.static_load``): the deformed shape under the loads."""

from __future__ import annotations


def statics_summary(result) -> str:
    """Lines for the terminal: how the equilibrium was found, each link's tip displacement, every point and moment."""
    lines = [f"static equilibrium: {result.message}"]
    shape = result.shape
    for link, rows in shape.groupby("link", sort=False):
        tip = rows.iloc[-1]
        lines.append(f"  link {link} end moved by ({tip['x [m]'] - tip['x0 [m]']:.6g}, "
                     f"{tip['y [m]'] - tip['y0 [m]']:.6g}) m")
    for name, value in result.values.items():
        if name.split(" [")[0].endswith(("_x", "_y", "_moment", "_mid_deflection", "_tip_deflection", "_angle")):
            lines.append(f"  {name:<32} {value:.6g}")
    return "\n".join(lines)


def plot_static_shape(result, study_name: str = ""):
    """Each link's centre line in the build pose (grey) and deformed under the loads, true scale."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for link, rows in result.shape.groupby("link", sort=False):
        ax.plot(rows["x0 [m]"], rows["y0 [m]"], color="0.75", lw=3, label=None)
        ax.plot(rows["x [m]"], rows["y [m]"], "o-", ms=3, label=f"link {link}, deformed")
    ax.plot([], [], color="0.75", lw=3, label="build pose (unloaded)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Static equilibrium under the study's loads{', ' + study_name if study_name else ''} (true scale)")
    return fig
