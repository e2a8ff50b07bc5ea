"""How large a sweep is, known before any configuration is made, and the bound fbl holds it to.

The count comes from the axes' lengths (a range's values are made only when the grid is expanded),
so a grid of 1e12 points is refused at once with its estimated cost instead of expanding for hours.
``check_grid`` checks a study's `sweep:` block as `fbl sweep` would, for `fbl validate`.
"""

from __future__ import annotations

import math
from typing import Sequence

from fbl_cli.schema import LINK_NAMES, Study, Sweep, flexible_links
from fbl_cli.schema.size import STEP_SECONDS_PER_BODY, _human_seconds, link_bodies
from fbl_cli.sweep.grid import Axis, SweepError, SweepTask, apply_values, axes_from_spec, combine, resolve_patterns

MAX_CONFIGURATIONS = 10_000
"""Most configurations a sweep runs unless `--max-configurations` says more: each is validated and hashed
before anything runs (~2 ms a grid point), then simulated (seconds to minutes each)."""

PREPARE_SECONDS_PER_POINT = 2e-3
"""Wall time to apply and validate one grid point (measured ~1.9 ms on the thesis study, 2 shared cores)."""

PREPARE_SECONDS_PER_CONFIGURATION = 3e-4
"""Wall time to hash one configuration (measured ~0.3 ms)."""


def grid_points(axes: Sequence[Axis], mode: str) -> int:
    """How many grid points the axes combine to, from their lengths alone (nothing is expanded)."""
    if mode == "zip" and axes:
        lengths = {a.path: a.size for a in axes}
        if len(set(lengths.values())) != 1:
            raise SweepError(f"zipped axes need equal lengths; got {lengths}")
        return axes[0].size
    if mode not in ("product", "zip"):
        raise SweepError(f"combine must be 'product' or 'zip'; got {mode!r}")
    return math.prod(a.size for a in axes)


def size_problem(study: Study, patterns: Sequence[str], axes: Sequence[Axis], mode: str,
                 maximum: int = MAX_CONFIGURATIONS, jobs: int = 1) -> str | None:
    """Why a sweep is too large to run (more than ``maximum`` configurations), with its estimated cost, or None."""
    points = grid_points(axes, mode)
    total = points * len(patterns)
    if total <= maximum:
        return None
    sizes = " x ".join(f"{a.size:,}" for a in axes) or "1"
    prepare = points * PREPARE_SECONDS_PER_POINT + total * PREPARE_SECONDS_PER_CONFIGURATION
    run = ""
    if study.reference.segments:
        end = sum(seg.duration + seg.hold for seg in study.reference.segments)
        per = STEP_SECONDS_PER_BODY * study.model_bodies() * end / study.integrator.step
        jobs = max(1, jobs)
        run = f", then up to {_human_seconds(total * per / jobs)} to run on {jobs} job{'s' if jobs != 1 else ''}"
    return (f"the sweep has {total:,} configurations ({len(patterns)} patterns x {points:,} grid points, axes "
            f"{sizes}{', zipped' if mode == 'zip' and axes else ''}): about {_human_seconds(prepare)} to prepare"
            f"{run}; fbl runs at most {maximum:,} (--max-configurations N raises the bound)")


def configuration_bodies(task: SweepTask) -> int:
    """Bodies of the model ``task`` builds: its pattern's flexible links in N + 1 pieces, the others in one."""
    study = task.study
    if study.links is None:
        return study.mechanism.with_pattern(task.pattern).body_count(every_link_flexible=False)
    flex = flexible_links(task.pattern)
    return sum(link_bodies(getattr(study.links, n).pieces, flex[n], halves=n == "r1") for n in LINK_NAMES)


def expected_seconds(task: SweepTask) -> float:
    """About how long ``task``'s integration takes [s]: steps x bodies x ``STEP_SECONDS_PER_BODY`` (a
    motion table's length unknown here: one second). Only its order matters: the sweep hands out the
    longest configurations first, so that no long one is left to run alone at the end."""
    study = task.study
    end = sum(seg.duration + seg.hold for seg in study.reference.segments) or 1.0
    return STEP_SECONDS_PER_BODY * configuration_bodies(task) * end / study.integrator.step


FULL_CHECK_POINTS = 200
"""`check_grid` applies every grid point up to this many (~0.4 s); beyond, each axis value on its own."""


def check_grid(study: Study, max_configurations: int = MAX_CONFIGURATIONS) -> tuple[int, int]:
    """What `fbl sweep` refuses of the study's `sweep:` block before it runs (SweepError): its size, every
    axis path and value; (configurations, grid points).

    Up to FULL_CHECK_POINTS grid points each is applied as the sweep would; beyond, each listed value
    and each range's ends on their own (the sweep still checks every point before it runs any).
    """
    spec = study.sweep or Sweep()
    axes, pats = axes_from_spec(spec), resolve_patterns(spec.patterns)
    problem = size_problem(study, pats, axes, spec.combine, max_configurations)
    if problem:
        raise SweepError(f"sweep: {problem}")
    points = grid_points(axes, spec.combine)
    base = study.model_copy(update={"sweep": None})
    if points <= FULL_CHECK_POINTS:
        combos = combine(axes, spec.combine)
    else:
        combos = [((a.path, v),) for a in axes for v in (a.given if a.span is None else a.span[:2])]
    for combo in combos:
        try:
            apply_values(base, combo)
        except SweepError as exc:
            shown = ", ".join(f"{p}={v!r}" for p, v in combo)
            raise SweepError(f"sweep.grid: {exc} (grid point {shown})") from None
    return points * len(pats), points
