"""Sweeps: a grid of configurations (pattern x study-field axes), hashing, and parallel execution.

Nothing here touches the disk: results come back to the caller's ``on_result`` callback in
the calling process, which stores them (see ``fbl_cli.sweep_report``). Each configuration runs
in a worker process (local pool or Dask), so a crash or a kill costs that configuration only.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import logging
import math
import multiprocessing
import re
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np
import pandas as pd
import yaml
from pydantic import BaseModel, ValidationError

from .. import __version__
from .. import multibody as mb
from ..mechanism import build, closure_error
from ..motion import Reference
from ..schema import ALL_PATTERNS, LINK_NAMES, Study, Sweep, SweepRange, flexible_links, parse_pattern
from .inverse import run_inverse_dynamics
from .trim import ramp_reference
from .metrics import energy_drawn, peak, rms, rms_columns, time_above, windowed_residual, windowed_settling

METRICS_VERSION = 1  # bump when a metric's definition changes: it invalidates stored results
MODE_COUNT = 3
Table = tuple[np.ndarray, np.ndarray] | None


class SweepError(ValueError):
    """Bad sweep input; the message names the offending path or value."""


@dataclass(frozen=True)
class Axis:
    """One sweep axis: a dotted study path and its values."""

    path: str
    values: tuple


# ---------------------------------------------------------------- parsing axes and settings

_RANGE_RE = re.compile(r"^\s*([^:,\s]+)\s*:\s*([^:,\s]+)\s*:\s*(\d+)\s*$")


def parse_value(text: str) -> object:
    """A YAML scalar or flow value: '2' -> 2, 'true' -> True, '[0, -9.81]' -> [0, -9.81]."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SweepError(f"cannot read value {text!r}: {' '.join(str(exc).split())}") from exc


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    path, sep, rhs = text.partition("=")
    if not sep or not path.strip() or not rhs.strip():
        raise SweepError(f"{option} {text!r}: expected PATH=VALUE")
    return path.strip(), rhs.strip()


def parse_setting(text: str) -> tuple[str, object]:
    """'links.a.lpm_units=4' -> ('links.a.lpm_units', 4)."""
    path, rhs = _split_assignment(text, "--set")
    return path, parse_value(rhs)


def range_values(start: float, stop: float, num: int, spacing: str = "linear") -> tuple[float, ...]:
    """``num`` values from ``start`` to ``stop`` inclusive, evenly spaced (or in log)."""
    if spacing == "log":
        return tuple(float(v) for v in np.geomspace(start, stop, num))
    return tuple(float(v) for v in np.linspace(start, stop, num))


def parse_axis(text: str) -> Axis:
    """'PATH=V1,V2,..' or 'PATH=START:STOP:N' (N values, ends included) -> Axis."""
    path, rhs = _split_assignment(text, "--grid")
    if path == "pattern":
        raise SweepError("--grid pattern: use --patterns")
    match = _RANGE_RE.match(rhs)
    if match:
        start, stop = (parse_value(g) for g in match.groups()[:2])
        try:
            values = range_values(float(start), float(stop), int(match.group(3)))
        except (TypeError, ValueError) as exc:
            raise SweepError(f"--grid {path}: range needs START:STOP:N numbers; got {rhs!r}") from exc
        if not values:
            raise SweepError(f"--grid {path}: a range needs N >= 1")
        return Axis(path, values)
    values = parse_value(f"[{rhs}]")
    return Axis(path, tuple(values))


def axes_from_spec(spec: Sweep | None) -> list[Axis]:
    """The axes of a study's `sweep:` block, in file order."""
    if spec is None:
        return []
    out = []
    for path, values in spec.grid.items():
        if isinstance(values, SweepRange):
            values = range_values(values.start, values.stop, values.num, values.spacing)
        out.append(Axis(path, tuple(values)))
    return out


def merge_axes(base: Sequence[Axis], extra: Sequence[Axis]) -> list[Axis]:
    """Axes of ``base`` with those of ``extra`` replacing same-path ones or appended."""
    out = {a.path: a for a in base}
    out.update({a.path: a for a in extra})
    return list(out.values())


def resolve_patterns(spec: str | Sequence[str] | None) -> tuple[str, ...]:
    """'all' or None -> the 32 patterns; 'P1,P2' or a list -> those, normalised, de-duplicated."""
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        return ALL_PATTERNS
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    try:
        return tuple(dict.fromkeys(parse_pattern(p) for p in items if str(p).strip()))
    except ValueError as exc:
        raise SweepError(f"--patterns: {exc}") from exc


# ---------------------------------------------------------------- applying values to a study

def _walk(data: object, parts: list[str], path: str, create: bool) -> object:
    """The container holding the last part of ``path``; mappings are created on the way if asked."""
    node = data
    for k, part in enumerate(parts[:-1]):
        here = ".".join(parts[: k + 1])
        if isinstance(node, dict):
            if node.get(part) is None:
                if not create:
                    raise SweepError(f"{path}: no field '{here}'")
                node[part] = {}
            node = node[part]
        elif isinstance(node, list):
            node = node[_index(node, part, here, path)]
        else:
            raise SweepError(f"{path}: '{'.'.join(parts[:k])}' is a value, not a group of fields")
    return node


def _index(node: list, part: str, here: str, path: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise SweepError(f"{path}: '{here}' is not an index of a list of {len(node)}")
    return int(part)


def set_path(data: dict, path: str, value: object) -> None:
    """Set ``data[a][b]..`` for path 'a.b..' in place (list items by index, e.g. reference.segments.0.duration)."""
    parts = path.split(".")
    if not path or any(not p for p in parts):
        raise SweepError(f"{path!r}: a path is dot-separated field names, e.g. links.a.youngs_modulus")
    node = _walk(data, parts, path, create=True)
    if isinstance(node, list):
        node[_index(node, parts[-1], path, path)] = value
    elif isinstance(node, dict):
        node[parts[-1]] = value
    else:
        raise SweepError(f"{path}: '{'.'.join(parts[:-1])}' is a value, not a group of fields")


def get_path(data: dict, path: str) -> object:
    """The value at dotted ``path`` of a nested dict/list."""
    parts = path.split(".")
    node = _walk(data, parts, path, create=False)
    if isinstance(node, list):
        return node[_index(node, parts[-1], path, path)]
    if not isinstance(node, dict) or parts[-1] not in node:
        raise SweepError(f"{path}: no field '{path}'")
    return node[parts[-1]]


def _validation_message(error: ValidationError) -> str:
    parts = []
    for e in error.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        parts.append(f"{loc}: {e['msg'].removeprefix('Value error, ')}")
    return "; ".join(parts)


def _lists(node: object) -> object:
    """A dumped model with tuples turned into lists, so items can be set by index."""
    if isinstance(node, dict):
        return {k: _lists(v) for k, v in node.items()}
    if isinstance(node, (list, tuple)):
        return [_lists(v) for v in node]
    return node


def apply_values(study: Study, values: Iterable[tuple[str, object]]) -> Study:
    """The study with each (path, value) set on its dict form, re-validated (errors name the field)."""
    data = _lists(study.model_dump())
    for path, value in values:
        if path == "pattern":
            value = str(value)
        set_path(data, path, value)
    try:
        return Study.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_validation_message(exc)) from None


def field_unit(path: str) -> str:
    """The unit of a study field from its schema description ('[Pa]'), or '' when it has none."""
    model: type[BaseModel] | None = Study
    info = None
    for part in path.split("."):
        if part.isdigit():
            continue
        if model is None or part not in model.model_fields:
            return ""
        info = model.model_fields[part]
        model = _model_of(info.annotation)
    match = re.search(r"\[([^\]]+)\]\s*$", (info.description or "") if info else "")
    return match.group(1) if match and "per " not in match.group(1) else ""


def _model_of(annotation: object) -> type[BaseModel] | None:
    """The pydantic model inside an annotation such as Optional[Link] or tuple[Segment, ...]."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None


def geometry_problem(study: Study, pattern: str) -> str | None:
    """Why the six-bar cannot close at its home pose (the r1 spring at rest), or None."""
    built = build(study, pattern, reference=ramp_reference(0.0))
    try:
        q = mb.assemble(built.model)
    except mb.AssemblyError as exc:
        return str(exc)
    return closure_error(built, q)


# ---------------------------------------------------------------- configurations

@dataclass(frozen=True)
class SweepTask:
    """One configuration to run: the fully resolved study, its pattern and the axis values."""

    key: str
    order: int
    pattern: str
    values: tuple[tuple[str, object], ...]
    study: Study
    hash: str
    table: Table = None


def configuration_hash(study: Study, pattern: str, table: Table) -> str:
    """SHA-256 of everything a configuration's result depends on (not the study's name or sweep block)."""
    data = study.model_dump(mode="json")
    data.update(name="", description="", sweep=None, pattern=pattern)
    payload = {"fbl": __version__, "metrics": METRICS_VERSION, "study": data,
               "table": None if table is None else [np.asarray(a, float).tolist() for a in table]}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def combine(axes: Sequence[Axis], mode: str) -> list[tuple[tuple[str, object], ...]]:
    """Axis value combinations: full factorial ('product') or element-wise ('zip', equal lengths)."""
    if not axes:
        return [()]
    if mode == "zip":
        lengths = {a.path: len(a.values) for a in axes}
        if len(set(lengths.values())) != 1:
            raise SweepError(f"zipped axes need equal lengths; got {lengths}")
        rows = zip(*(a.values for a in axes))
    elif mode == "product":
        rows = itertools.product(*(a.values for a in axes))
    else:
        raise SweepError(f"combine must be 'product' or 'zip'; got {mode!r}")
    return [tuple((a.path, v) for a, v in zip(axes, row)) for row in rows]


def expand(study: Study, patterns: Sequence[str], axes: Sequence[Axis], mode: str,
           table: Table = None) -> list[SweepTask]:
    """Every configuration (pattern-major order), each validated; an invalid value raises SweepError."""
    base = study.model_copy(update={"sweep": None})
    tasks: list[SweepTask] = []
    for combo in combine(axes, mode):
        try:
            resolved = apply_values(base, combo)
        except SweepError as exc:
            shown = ", ".join(f"{p}={v!r}" for p, v in combo)
            raise SweepError(f"{exc} (grid point {shown})") from None
        dumped = resolved.model_dump(mode="json")
        canonical = tuple((p, get_path(dumped, p)) for p, _ in combo)
        for pattern in patterns:
            st = resolved.model_copy(update={"pattern": pattern})
            digest = configuration_hash(st, pattern, table)
            tasks.append(SweepTask(f"{pattern}-{digest[:12]}", 0, pattern, canonical, st, digest, table))
    tasks.sort(key=lambda t: ALL_PATTERNS.index(t.pattern))  # stable: grid order within a pattern
    return [SweepTask(t.key, k, t.pattern, t.values, t.study, t.hash, t.table) for k, t in enumerate(tasks)]


# ---------------------------------------------------------------- one configuration

def metric_columns(links: Sequence[str] = LINK_NAMES) -> list[str]:
    """The summary's metric columns, in order, units in brackets."""
    cols = ["moving_mass [kg]", "rigid_mass [kg]", "flexible_mass [kg]", "peak_torque [N m]",
            "rms_torque [N m]", "torque_over_limit [N m]", "time_over_limit [s]", "energy [J]",
            "peak_deflection [m]", "rms_deflection [m]", "residual_vibration [m]", "settling_time [s]"]
    for link in links:
        cols += [f"peak_deflection_{link} [m]", f"rms_deflection_{link} [m]",
                 f"residual_vibration_{link} [m]", f"settling_time_{link} [s]"]
    for pose in ("home", "target"):
        cols += [f"f{k}_{pose} [Hz]" for k in range(1, MODE_COUNT + 1)]
    return cols


@dataclass
class ConfigurationResult:
    """Outcome of one configuration: status, metrics (keys of metric_columns) and the time series."""

    key: str
    order: int
    pattern: str
    values: tuple[tuple[str, object], ...]
    hash: str
    success: bool
    message: str
    metrics: dict[str, float] = field(default_factory=dict)
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)
    wall_time: float = 0.0
    cpu_time: float = 0.0

    @property
    def status(self) -> str:
        return "ok" if self.success else "failed"

    def to_frame(self) -> pd.DataFrame:
        return self.frame


def failed_result(task: SweepTask, message: str) -> ConfigurationResult:
    """A failed configuration with its reason."""
    return ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash, False, message)


def _column(frame: pd.DataFrame, name: str) -> np.ndarray:
    return frame[next(c for c in frame.columns if c.split(" [")[0] == name)].to_numpy(float)


def link_deflections(frame: pd.DataFrame, link: str) -> np.ndarray:
    """(samples, nodes) transverse node deflections of a link; no columns if it has none."""
    pattern = re.compile(rf"^{re.escape(link)}_deflection_\d+ \[")
    cols = [c for c in frame.columns if pattern.match(c)]
    return frame[cols].to_numpy(float) if cols else np.empty((len(frame), 0))


def dwell_windows(reference: Reference) -> list[tuple[float, float]]:
    """The hold after each move: from the end of its motion to the start of the next move (or the end)."""
    if reference.moves:
        return [(m.motion_end, m.end) for m in reference.moves]
    return [(reference.end_time, reference.end_time)]


def configuration_metrics(frame: pd.DataFrame, study: Study, pattern: str, reference: Reference,
                          moving_mass: float, frequencies: dict[str, np.ndarray]) -> dict[str, float]:
    """Every summary metric of one inverse-dynamics run (keys and units of ``metric_columns``).

    Deflection metrics of a rigid link are 0; of a flexible link without sensors (r1), nan.
    Settling: the time after a move's motion ends until every node stays within
    ``study.residual_band`` times the link's peak deflection of its final value in that dwell.
    """
    t, tau, rate = _column(frame, "time"), _column(frame, "driving_torque"), _column(frame, "motor_rate")
    flex = flexible_links(pattern)
    masses = {n: getattr(study.links, n).link_mass() for n in LINK_NAMES}
    limit = study.motor.torque_limit
    out = {"moving_mass [kg]": float(moving_mass),
           "rigid_mass [kg]": float(sum(m for n, m in masses.items() if not flex[n])),
           "flexible_mass [kg]": float(sum(m for n, m in masses.items() if flex[n])),
           "peak_torque [N m]": peak(tau), "rms_torque [N m]": rms(t, tau),
           "torque_over_limit [N m]": max(0.0, peak(tau) - limit), "time_over_limit [s]": time_above(t, tau, limit),
           "energy [J]": energy_drawn(t, tau, rate)}
    windows = dwell_windows(reference)
    per_link = {}
    for link in LINK_NAMES:
        d = link_deflections(frame, link)
        if not flex[link]:
            vals = (0.0, 0.0, 0.0, 0.0)
        elif d.shape[1] == 0:
            vals = (math.nan,) * 4
        else:
            p = peak(d)
            vals = (p, rms_columns(t, d), windowed_residual(t, d, windows),
                    windowed_settling(t, d, windows, study.residual_band * p) if p > 0 else 0.0)
        per_link[link] = vals
    for k, name in enumerate(("peak_deflection [m]", "rms_deflection [m]", "residual_vibration [m]")):
        out[name] = float(max((v[k] for v in per_link.values() if not math.isnan(v[k])), default=0.0))
    settle = [v[3] for link, v in per_link.items() if flex[link] and not math.isnan(v[0])]
    out["settling_time [s]"] = float(max(settle)) if settle and not np.any(np.isnan(settle)) else (
        math.nan if settle else 0.0)
    for link, vals in per_link.items():
        for name, v in zip(("peak_deflection", "rms_deflection", "residual_vibration", "settling_time"), vals):
            out[f"{name}_{link} [{'s' if name == 'settling_time' else 'm'}]"] = float(v)
    for pose in ("home", "target"):
        f = np.asarray(frequencies.get(pose, []), float)
        for k in range(MODE_COUNT):
            out[f"f{k + 1}_{pose} [Hz]"] = float(f[k]) if k < len(f) else math.nan
    return out


def run_configuration(task: SweepTask) -> ConfigurationResult:
    """Inverse dynamics of one configuration with its metrics; any exception becomes a failed result."""
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        ref = Reference.from_schema(task.study.reference, task.table)
        res = run_inverse_dynamics(task.study, task.pattern, reference=ref, mode_count=MODE_COUNT)
        if not res.success:
            out = failed_result(task, res.message)
        else:
            metrics = configuration_metrics(res.frame, task.study, task.pattern, ref,
                                            res.metrics["moving_mass [kg]"], res.frequencies)
            bad = [k for k in ("peak_torque [N m]", "peak_deflection [m]") if not math.isfinite(metrics[k])]
            out = (failed_result(task, f"non-finite {', '.join(bad)}") if bad else
                   ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash, True,
                                       res.message, metrics, res.frame))
    except Exception as exc:  # a worker must report, never raise: the sweep goes on
        out = failed_result(task, f"{type(exc).__name__}: {' '.join(str(exc).split())}")
    out.wall_time, out.cpu_time = time.perf_counter() - wall, time.process_time() - cpu
    return out


# ---------------------------------------------------------------- executors

Worker = Callable[[SweepTask], ConfigurationResult]
OnResult = Callable[[ConfigurationResult], None]
DIED = "worker process died abruptly (killed, crashed or out of memory), twice"


def _context() -> multiprocessing.context.BaseContext:
    """Forkserver with fbl preloaded (workers start in milliseconds, no inherited threads); else spawn."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([__name__])
        return ctx
    return multiprocessing.get_context("spawn")


def _pool_pass(queue: deque, jobs: int, worker: Worker, on_result: OnResult) -> list[SweepTask]:
    """Run the queue on a fresh process pool, at most ``jobs`` in flight; return the tasks in flight if it broke."""
    broken: list[SweepTask] = []
    with ProcessPoolExecutor(jobs, mp_context=_context()) as pool:
        inflight = {}
        try:
            while queue or inflight:
                while queue and len(inflight) < jobs:
                    task = queue.popleft()
                    inflight[pool.submit(worker, task)] = task
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = inflight.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken.append(task)
                        continue
                    except Exception as exc:  # e.g. a result that cannot be pickled
                        result = failed_result(task, f"worker error: {type(exc).__name__}: {exc}")
                    on_result(result)
                if broken:
                    return broken + list(inflight.values())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return broken


def run_local(tasks: Sequence[SweepTask], jobs: int, on_result: OnResult,
              worker: Worker = run_configuration) -> None:
    """Run tasks on ``jobs`` local worker processes, calling ``on_result`` here as each finishes.

    If a worker dies, the tasks that were in flight are retried one at a time in a fresh
    process; one that kills its worker again is reported failed, the others carry on.
    """
    queue = deque(tasks)
    while queue:
        suspects = _pool_pass(queue, max(1, jobs), worker, on_result)
        for task in suspects:
            if _pool_pass(deque([task]), 1, worker, on_result):
                on_result(failed_result(task, DIED))


def run_dask(tasks: Sequence[SweepTask], client, on_result: OnResult, worker: Worker = run_configuration) -> None:
    """Run tasks on a Dask distributed client; a task whose workers keep dying is reported failed."""
    from distributed import as_completed

    futures = {client.submit(worker, t, key=f"fbl-sweep-{t.key}-{time.time_ns()}", pure=False): t for t in tasks}
    for fut in as_completed(list(futures)):
        task = futures[fut]
        try:
            result = fut.result()
        except Exception as exc:  # KilledWorker, CancelledError, ...
            result = failed_result(task, f"dask: {type(exc).__name__}: {' '.join(str(exc).split())}")
        on_result(result)
        fut.release()


def progress_line(done: int, total: int, failed: int, elapsed: float, skipped: int = 0) -> str:
    """'12/32 done, 1 failed, 3 resumed, ETA 7 s' (ETA from the mean time of those computed here)."""
    computed = done - skipped
    left = total - done
    eta = f"ETA {elapsed / computed * left:.0f} s" if computed > 0 and left else ("done" if not left else "ETA ?")
    extra = f", {skipped} resumed" if skipped else ""
    return f"{done}/{total} configurations, {failed} failed{extra}, {elapsed:.0f} s elapsed, {eta}"


@contextlib.contextmanager
def dask_client(scheduler: str | None, jobs: int) -> Iterator[object]:
    """A distributed.Client on ``scheduler``, or on a LocalCluster of ``jobs`` single-threaded worker processes."""
    try:
        import distributed
    except ImportError:
        raise SweepError("--executor dask needs the 'distributed' package: pip install 'fbl[dask]'") from None
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        with client:
            yield client
        return
    with distributed.LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as client:
        yield client
