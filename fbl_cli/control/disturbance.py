"""Disturbance rejection (issue 14 item 7): a force step on a link of the plant during a hold, and how the
motor angle recovers from it.

The force (``control.disturbance``) acts on the plant only, at a point of a link's centre line, from its time
on; a payload step is its weight m g (the study's gravity) as that force (the picked-up mass's inertia is not
added). The controllers know nothing of it. ``recovery`` measures the time from the disturbance until the motor
angle stays inside the 2 % band of its step (the band the settling time uses) and the peak deviation from the
step's target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.schema import Study, flexible_links

BAND = 0.02  # of the step's size, as the settling time


def disturbance_force(study: Study) -> tuple[float, float]:
    """The disturbance's force [N] (global x, y): as given, or the weight of its mass under the study's gravity."""
    d = study.control.disturbance
    if d.force is not None:
        return float(d.force[0]), float(d.force[1])
    return float(d.mass * study.gravity[0]), float(d.mass * study.gravity[1])


def add_disturbance(built, study: Study) -> None:
    """Add the study's ``control.disturbance`` to a built six-bar's or generic study's model (a force step at the
    point of the link it names, zero before its time) and recompile it. The model's other elements are untouched."""
    d = study.control.disturbance
    if study.links is None:  # a generic study: the mechanism's link by name (its halves if it has an axial spring)
        length = study.mechanism.link(d.link).centre_line_length()
        split = d.link not in built.links
    else:
        length = getattr(study.links.as_built(flexible_links(built.pattern)), d.link).centre_line_length()
        split = d.link == "r1"
    s = d.position * length
    if split:  # two halves joined by the slide: the half that holds the point
        body, at = built.links[f"{d.link}a" if s < length / 2 else f"{d.link}b"].point(s)
    else:
        body, at = built.links[d.link].point(s)
    fx, fy = disturbance_force(study)
    start = float(d.at)
    built.model.add(mb.Force("disturbance", body, at, lambda t: (fx, fy) if t >= start else (0.0, 0.0)))
    built.model.compile()


@dataclass(frozen=True)
class Recovery:
    """How the motor angle recovers from a disturbance: ``time`` [s] from it until the angle stays inside the band
    (inf: never by the end of the window; 0: it never left) and the ``peak_deviation`` [rad] from the target."""

    time: float
    peak_deviation: float
    band: float

    def to_dict(self) -> dict[str, float]:
        return {"disturbance_recovery_time [s]": self.time, "disturbance_peak_deviation [rad]": self.peak_deviation,
                "disturbance_band [rad]": self.band}


def recovery(t: np.ndarray, q: np.ndarray, at: float, target: float, band: float, end: float) -> Recovery:
    """Recovery of ``q`` toward ``target`` after a disturbance at ``at``, inside [at, end]: the first time after
    which |q - target| <= band to the end of the window, measured from ``at``; nan when the record holds fewer
    than two samples there."""
    w = (t >= at) & (t <= end)
    if np.count_nonzero(w) < 2:
        return Recovery(math.nan, math.nan, band)
    tw, dev = t[w], np.abs(q[w] - target)
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return Recovery(0.0, float(dev.max()), band)
    last = int(outside[-1])
    time = math.inf if last == len(tw) - 1 else float(tw[last + 1] - at)
    return Recovery(time, float(dev.max()), band)


def disturbance_metrics(t: np.ndarray, q: np.ndarray, study: Study) -> dict[str, float]:
    """``disturbance_recovery_time [s]``, ``disturbance_peak_deviation [rad]`` and the band [rad] for the study's
    disturbance, in the hold of the step it falls in (to the next step or the end of the run)."""
    cfg = study.control
    d = cfg.disturbance
    k = max(i for i, s in enumerate(cfg.steps) if s.at <= d.at)
    start = cfg.steps[k - 1].target if k > 0 else 0.0
    end = cfg.steps[k + 1].at if k + 1 < len(cfg.steps) else cfg.duration
    band = BAND * abs(cfg.steps[k].target - start)
    return recovery(t, q, d.at, cfg.steps[k].target, band, end).to_dict()
