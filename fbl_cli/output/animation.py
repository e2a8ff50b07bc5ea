"""Animations of a run folder: the mechanism moving (``coordinates.npz``) or its mode shapes (``mode_shapes.npz``).

Every link is drawn pin to pin through its LPM nodes, each node's deflection from the link's
chord magnified by a stated factor (the rigid motion is drawn to scale), with the time and the
driving torque. Written as an HTML page with the frames embedded (matplotlib's HTMLWriter, the
player ``FuncAnimation.to_jshtml`` returns) and, from the same rendered frames, a GIF (Pillow, as
matplotlib's PillowWriter); or an MP4 (FFMpegWriter, needs ffmpeg).
"""

from __future__ import annotations

import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.lines import Line2D
from PIL import Image

from fbl_cli.dynamics.modes import ModalResult
from fbl_cli.dynamics.history import (ModeShapes, MotionHistory, body_points, drawing, history_kind,
                                      magnified_points, point_displacement, size)
from fbl_cli.output.files import atomic_path
from fbl_cli.output.glyphs import make_drawable
from fbl_cli.output.player import offline
from fbl_cli.schema.base import path_component_problem
import matplotlib.pyplot as plt
from fbl_cli.output.dynamics_report import MODE_SHARE, mode_label

HISTORY_FILE = "coordinates.npz"
MODES_FILE = "mode_shapes.npz"
DEFLECTION_SHARE = 0.05  # default magnification draws the largest deflection at this share of the mechanism's size
FPS = 15


class AnimateError(Exception):
    """A run folder or option that cannot be animated; the message is one line naming it."""


@dataclass
class AnimationResult:
    """What was animated and where it was written."""

    success: bool
    message: str
    paths: list[Path] = field(default_factory=list)
    magnify: float = 1.0
    frames: int = 0


# ---------------------------------------------------------------- finding the history


def find_history(run_dir: Path, pattern: str | None = None) -> Path:
    """The coordinates.npz or mode_shapes.npz of a simulate, modes or sweep folder (``pattern``: which configuration)."""
    if not run_dir.is_dir():
        raise AnimateError(f"{run_dir}: no such folder")
    for name in (HISTORY_FILE, MODES_FILE):
        if (run_dir / name).is_file():
            if pattern is not None:
                raise AnimateError(f"--pattern {pattern}: {run_dir} holds one run, not a sweep")
            return run_dir / name
    if (run_dir / "configs").is_dir():
        return _sweep_history(run_dir, pattern)
    raise AnimateError(f"{run_dir}: no {HISTORY_FILE}, {MODES_FILE} or configs/ (not an fbl simulate, modes or "
                       "sweep folder, or one written before fbl stored coordinates: run it again)")


def _sweep_history(run_dir: Path, pattern: str | None) -> Path:
    """The configuration of a sweep folder named by key or pattern; by default the recommended one."""
    try:
        manifest = json.loads((run_dir / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = {"configurations": [{"key": p.name, "pattern": p.name.rsplit("-", 1)[0], "status": "ok"}
                                       for p in sorted((run_dir / "configs").iterdir()) if p.is_dir()]}
    configs = [c for c in manifest.get("configurations", []) if c.get("status") == "ok"]
    if pattern is None:
        key = manifest.get("recommended") or (configs[0]["key"] if len(configs) == 1 else None)
        if key is None:
            raise AnimateError(f"--pattern: {run_dir} is a sweep without a recommended configuration; "
                               "name one (a pattern or a key from summary.csv)")
    else:
        keys = [c["key"] for c in configs if pattern in (c["key"], c.get("pattern"))]
        if len(keys) != 1:
            listed = ", ".join(keys[:6]) + (" ..." if len(keys) > 6 else "")
            raise AnimateError(f"--pattern {pattern}: " + (
                f"{len(keys)} configurations of the sweep match ({listed}); give the key" if keys else
                f"no successful configuration of {run_dir} has this pattern or key"))
        key = keys[0]
    problem = path_component_problem(key) if isinstance(key, str) else "is not text"
    if problem:  # a key becomes a folder name: a manifest naming another folder is not fbl's
        raise AnimateError(f"{run_dir / 'manifest.json'}: configuration key {key!r}: {problem}")
    path = run_dir / "configs" / key / HISTORY_FILE
    if not path.is_file():
        raise AnimateError(f"{path}: not found (a sweep written before fbl stored coordinates: re-run it "
                           "with --no-resume)")
    return path


def load(path: Path) -> MotionHistory | ModeShapes:
    """The history stored at ``path``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            kind = history_kind(data)
            if kind == "motion":
                return MotionHistory.from_arrays(data)
            if kind == "modes":
                return ModeShapes.from_arrays(data)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:  # zlib: garbled deflate
        raise AnimateError(f"{path}: unreadable: {' '.join(str(exc).split()) or type(exc).__name__} "
                           "(a truncated or foreign file: run the command that wrote it again)") from None
    raise AnimateError(f"{path}: not an fbl coordinate history ({kind})")


# ---------------------------------------------------------------- drawing


def nice_factor(x: float) -> float:
    """The largest of 1, 2, 5 x 10^n not above x (at least 1)."""
    if not x > 1.0 or not math.isfinite(x):
        return 1.0
    e = math.floor(math.log10(x))
    return max(m * 10.0 ** e for m in (1, 2, 5) if m * 10.0 ** e <= x)


def auto_magnify(history: MotionHistory) -> float:
    """A round factor drawing the largest node deflection at DEFLECTION_SHARE of the mechanism's size."""
    peak = float(np.max(np.abs(history.deflection))) if history.deflection.size else 0.0
    return nice_factor(DEFLECTION_SHARE * size(history.drawing, history.q[0]) / peak) if peak > 0 else 1.0


def _colours(names: tuple[str, ...]) -> dict[str, str]:
    return {n: f"C{k % 10}" for k, n in enumerate(dict.fromkeys(names))}


def _artists(ax, history_drawing, nodes: bool):
    """One line per chain, its nodes as dots, the pins as rings, the ground pivots as triangles."""
    colours = _colours(history_drawing.chain_names)
    lines = [ax.plot([], [], color=colours[n], lw=2.0, solid_capstyle="round", zorder=2)[0]
             for n in history_drawing.chain_names]
    dots = ax.plot([], [], ls="none", marker="o", ms=2.2, color="k", zorder=3)[0] if nodes else None
    pins = ax.plot([], [], ls="none", marker="o", ms=5, mfc="w", mec="k", mew=1.0, zorder=4)[0]
    g = history_drawing.ground
    ax.plot(g[:, 0], g[:, 1], ls="none", marker="^", ms=9, color="0.3", zorder=1)
    return lines, dots, pins, colours


def _place(pts: np.ndarray, drw, lines, dots, pins) -> None:
    chains = drw.chains()
    for line, idx in zip(lines, chains):
        line.set_data(pts[idx, 0], pts[idx, 1])
    ends = np.array([i for idx in chains for i in (idx[0], idx[-1])], int)
    pins.set_data(pts[ends, 0], pts[ends, 1])
    if dots is not None:
        node = drw.point_node >= 0
        dots.set_data(pts[node, 0], pts[node, 1])


def _limits(ax, clouds: list[np.ndarray], ground: np.ndarray) -> None:
    allp = np.vstack(clouds + [ground])
    lo, hi = allp.min(0), allp.max(0)
    pad = 0.08 * float(max(hi - lo)) or 0.1
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")


def link_key(drw) -> dict[str, str]:
    """Six-bar chain -> its key: 'link a: 20 LPM units', 'link r1: 10 LPM units, 11 nodes' (r1's two halves
    meet at a node of their own), 'link r: rigid'; as the study's ``lpm_units`` counts them.

    A link of N units is N + 1 bodies with N nodes between; r1 is two such halves of N/2 units.
    """
    out = {}
    for c, name in enumerate(drw.chain_names):
        mine = drw.point_chain == c
        nodes = int(np.sum((drw.point_node >= 0) & mine))
        units = len(np.unique(drw.point_body[mine])) - (2 if name == "r1" else 1)
        if not nodes or units < 1:
            out[name] = f"link {name}: rigid"
        else:
            out[name] = f"link {name}: {units} LPM units" + (f", {nodes} nodes" if nodes != units else "")
    return out


def _legend(fig, drw, colours) -> None:
    names = list(colours)
    if len(names) > 10:
        return
    six = len(set(drw.chain_names)) == len(drw.chain_names) and bool(np.any(drw.point_node >= 0) or len(names) == 5)
    key = link_key(drw) if six else {n: n for n in names}
    handles = [Line2D([], [], color=colours[n], lw=2, label=key[n]) for n in names]
    handles += [Line2D([], [], ls="none", marker="o", ms=5, mfc="w", mec="k", label="pin"),
                Line2D([], [], ls="none", marker="^", ms=8, color="0.3", label="ground pivot")]
    if np.any(drw.point_node >= 0):
        handles.insert(len(names), Line2D([], [], ls="none", marker="o", ms=2.5, color="k", label="LPM node"))
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)


def frame_indices(t: np.ndarray, frames: int) -> np.ndarray:
    """Stored samples nearest to ``frames`` equally spaced times over the run."""
    times = np.linspace(t[0], t[-1], max(2, frames))
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    return np.where(np.abs(t[prev] - times) < np.abs(t[idx] - times), prev, idx)


def _signal_label(name: str) -> tuple[str, str]:
    base, _, unit = name.partition(" [")
    return base.replace("_", " "), unit.rstrip("]")


def motion_animation(history: MotionHistory, magnify: float, frames: int, title: str):
    """FuncAnimation of a run: the mechanism (deflection x ``magnify``) and, below, the driving load with a cursor."""
    idx = frame_indices(history.t, frames)
    drw = history.drawing
    pts = [magnified_points(drw, history.q[k], history.deflection[k], magnify) for k in idx]
    has_signal = len(history.signal) == len(history.t) and len(history.t) > 0
    fig, axes = plt.subplots(2 if has_signal else 1, 1, figsize=(8.2, 6.6 if has_signal else 5.2), dpi=90,
                             gridspec_kw={"height_ratios": [3.2, 1]} if has_signal else None, squeeze=False,
                             layout="constrained")
    ax = axes[0, 0]
    lines, dots, pins, colours = _artists(ax, drw, bool(np.any(drw.point_node >= 0)))
    _limits(ax, pts, drw.ground)
    _legend(fig, drw, colours)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.25)
    stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, family="monospace",
                    bbox={"boxstyle": "round", "fc": "w", "ec": "0.7", "alpha": 0.9})
    ax.set_title(title, fontsize=10)
    cursor = marker = None
    label, unit = _signal_label(history.signal_name) if has_signal else ("", "")
    if has_signal:
        sx = axes[1, 0]
        sx.plot(history.t, history.signal, color="C0", lw=1.0)
        cursor = sx.axvline(history.t[0], color="C3", lw=1.0)
        marker = sx.plot([], [], "o", color="C3", ms=5)[0]
        sx.set_xlabel("time [s]")
        sx.set_ylabel(f"{label} [{unit}]")
        sx.grid(alpha=0.3)
        sx.set_xlim(history.t[0], history.t[-1])

    def update(j):
        k = idx[j]
        _place(pts[j], drw, lines, dots, pins)
        text = f"t = {history.t[k]:6.3f} s"
        if has_signal:
            value = float(history.signal[k])
            text += f"\n{label} {value:+.3f} {unit}"
            cursor.set_xdata([history.t[k]])
            marker.set_data([history.t[k]], [value])
        stamp.set_text(text)
        return lines + [pins, stamp]

    return _freeze(fig, update, len(idx))


def _freeze(fig, update, frames: int):
    """The FuncAnimation, its layout computed once on the first frame (so frames do not jitter, and draw faster)."""
    update(0)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    return animation.FuncAnimation(fig, update, frames=frames, interval=1000 / FPS, blit=False, repeat=True)


def motion_title(history: MotionHistory, magnify: float) -> str:
    who = f"pattern {history.pattern}" if history.pattern else "generic mechanism"
    if not history.deflection.size:
        return f"{who}: no flexible link (nothing magnified); rigid motion to scale"
    return (f"{who}: deflection from each link's chord x {magnify:g}, rigid motion to scale\n"
            + (f"(every {_ordinal(history.every)} sample of the run kept: {history.every * history.run_step * 1e3:.3g} ms)"
               if history.every > 1 else f"(every sample of the run: {history.run_step * 1e3:.3g} ms)"))


def _ordinal(k: int) -> str:
    return f"{k}{'th' if 10 <= k % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(k % 10, 'th')}"


def mode_animation(shapes: ModeShapes, frames: int):
    """FuncAnimation of each mode swinging about the held pose (one cycle per loop, not to time scale)."""
    drw, q0 = shapes.drawing, shapes.q
    count = shapes.shapes.shape[1]
    cols = min(count, 4)
    rows = math.ceil(count / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 3.3 * rows + 0.8), dpi=90, squeeze=False,
                             layout="constrained")
    extent = size(drw, q0)
    base = body_points(drw, q0)
    phases = np.sin(2 * np.pi * np.arange(max(2, frames)) / max(2, frames))
    panels = []
    for k, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if k >= count:
            continue
        disp = point_displacement(drw, q0, shapes.shapes[:, k])
        disp = MODE_SHARE * extent / (np.max(np.abs(disp)) or 1.0) * disp
        for idx in drw.chains():
            ax.plot(base[idx, 0], base[idx, 1], color="0.8", lw=2.5, zorder=1)
        lines, dots, pins, _ = _artists(ax, drw, True)
        _limits(ax, [base - disp, base + disp], drw.ground)
        ax.set_title(f"mode {k + 1}: {shapes.labels[k]}", fontsize=9)
        panels.append((disp, lines, dots, pins))
    fig.legend(handles=[Line2D([], [], color="0.8", lw=2.5, label="held pose (undeformed)"),
                        Line2D([], [], color="C0", lw=2, label="mode shape (links coloured)")],
               loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(f"Pattern {shapes.pattern}, motor held at q = {shapes.angle:.4g} rad: largest displacement "
                 f"{MODE_SHARE:.0%} of the mechanism's size ({extent:.3g} m)\n(linear shapes, amplitude arbitrary; "
                 "one cycle per loop, not to time scale)", fontsize=9)

    def update(j):
        out = []
        for disp, lines, dots, pins in panels:
            _place(base + phases[j] * disp, drw, lines, dots, pins)
            out += lines
        return out

    return _freeze(fig, update, len(phases))


def mode_shapes(result: ModalResult, count: int) -> ModeShapes:
    """The ``count`` lowest mode shapes of a modal result, labelled, with the drawing, to store."""
    md = result.modes
    count = min(count, md.shapes.shape[1])
    labels = tuple(mode_label(md, k).replace("\n", " ") for k in range(count))
    return ModeShapes(np.asarray(result.q, float), md.shapes[:, :count].real.astype(float), labels,
                      drawing(result.built), result.pattern, float(result.angle))


# ---------------------------------------------------------------- writing


class _PageAndFrames(animation.HTMLWriter):
    """matplotlib's HTML writer (frames embedded as PNG) that also keeps each frame as an image, for the GIF:
    one rendering serves both."""

    def setup(self, fig, outfile, dpi=None, frame_dir=None):
        super().setup(fig, outfile, dpi, frame_dir)
        self.images = []

    def grab_frame(self, **savefig_kwargs):
        super().grab_frame(**savefig_kwargs)  # renders the figure on its Agg canvas at the writer's dpi
        self.images.append(Image.fromarray(np.asarray(self.fig.canvas.buffer_rgba())).convert("RGB"))


def check_out(out: Path) -> None:
    """Refuse an output the writers cannot make (before anything is drawn)."""
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise AnimateError(f"--out {out}: the animation is written as .gif or .mp4")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise AnimateError("--out: an .mp4 needs ffmpeg on the PATH (not found); write a .gif")


def write_animation(anim, out: Path, title: str) -> list[Path]:
    """The animation as ``out`` (.gif or .mp4) and, beside it, an HTML page with every frame embedded."""
    check_out(out)
    suffix = out.suffix.lower()
    out.parent.mkdir(parents=True, exist_ok=True)
    html = out.with_suffix(".html")
    fig = anim._fig
    make_drawable(fig)
    tee = _PageAndFrames(fps=FPS, embed_frames=True, default_mode="loop", embed_limit=200)
    with atomic_path(html) as tmp:
        anim.save(str(tmp), writer=tee, dpi=fig.dpi)
        tmp.write_text(page(tmp.read_text(encoding="utf-8"), title), encoding="utf-8")
    with atomic_path(out) as tmp:
        if suffix == ".gif":
            tee.images[0].save(tmp, format="GIF", save_all=True, append_images=tee.images[1:],
                               duration=int(1000 / FPS), loop=0)
        else:
            anim.save(str(tmp), writer=animation.FFMpegWriter(fps=FPS), dpi=fig.dpi)
    plt.close(fig)
    return [out, html]


def page(player: str, title: str) -> str:
    """A standalone HTML page around matplotlib's JavaScript player (what ``FuncAnimation.to_jshtml`` returns).

    Nothing is loaded from the network: the frames are embedded and the buttons are text (``offline``).
    """
    heading = title.replace("&", "&amp;").replace("<", "&lt;").replace("\n", "<br>")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{heading.split('<br>')[0]}</title>"
            f"</head>\n<body>\n<p>{heading}</p>\n{offline(player)}\n</body></html>\n")


def animate_run(run_dir: Path, pattern: str | None = None, magnify: float | None = None, out: Path | None = None,
                frames: int = 60) -> AnimationResult:
    """Animate the run stored in ``run_dir`` (see ``find_history``); raises AnimateError on bad input."""
    path = find_history(run_dir, pattern)
    if out is not None:
        check_out(out)
    data = load(path)
    if isinstance(data, ModeShapes):
        if magnify is not None:
            raise AnimateError("--magnify: mode shapes have no physical amplitude; they are drawn at "
                               f"{MODE_SHARE:.0%} of the mechanism's size")
        anim = mode_animation(data, frames)
        title = f"Mode shapes of {data.pattern} at q = {data.angle:.4g} rad"
        paths = write_animation(anim, out or path.with_name("mode_shapes.gif"), title)
        return AnimationResult(True, f"animated {data.shapes.shape[1]} mode shapes of {data.pattern}, "
                                     f"{frames} frames a cycle", paths, 1.0, frames)
    if len(data.t) < 2:
        raise AnimateError(f"{path}: fewer than two samples")
    k = auto_magnify(data) if magnify is None else float(magnify)
    title = motion_title(data, k)
    paths = write_animation(motion_animation(data, k, frames, title), out or path.with_name("animation.gif"), title)
    how = ("no flexible link, nothing magnified" if not data.deflection.size else
           f"deflection x {k:g} ({'chosen' if magnify is None else 'given'})")
    return AnimationResult(True, f"animated {data.pattern or 'the generic mechanism'} from {path}: {frames} frames "
                                 f"over {data.t[-1] - data.t[0]:.3g} s, {how}", paths, k, frames)
