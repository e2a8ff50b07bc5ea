"""Sweep grids: axes over study fields, settings, their combinations, configuration and definition hashes.

Values are applied to the study's dict form and re-validated, so a bad path or value is
refused with a message naming the field.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import dataclass, replace
from typing import Iterable, Sequence

import numpy as np
import yaml
from pydantic import BaseModel, ValidationError

from fbl_cli import __version__
from fbl_cli.schema import (ALL_PATTERNS, RankingWeights, Study, Sweep, SweepRange, parse_generic_pattern, parse_pattern,
                            validation_message)
from fbl_cli.schema.sweep import axis_path_problem

METRICS_VERSION = 3  # bump when a metric's definition changes: it invalidates stored results
Table = tuple[np.ndarray, np.ndarray] | None


class SweepError(ValueError):
    """Bad sweep input; the message names the offending path or value."""


@dataclass(frozen=True)
class Axis:
    """One sweep axis: a dotted study path and its values, given (``given``) or a range (``span``) made on demand.

    A range's values are made only when asked for, so the grid's size is known (and bounded) first.
    """

    path: str
    given: tuple = ()
    span: tuple[float, float, int, str] | None = None  # (start, stop, num, spacing)

    @property
    def size(self) -> int:
        return self.span[2] if self.span is not None else len(self.given)

    @property
    def values(self) -> tuple:
        return range_values(*self.span) if self.span is not None else self.given


# ---------------------------------------------------------------- parsing axes and settings

_RANGE_RE = re.compile(r"^\s*([^:,\s]+)\s*:\s*([^:,\s]+)\s*:\s*(\d+)\s*$")


def parse_value(text: str) -> object:
    """A YAML scalar or flow value: '2' -> 2, 'true' -> True, '[0, -9.81]' -> [0, -9.81]."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SweepError(f"cannot read value {text!r}: {' '.join(str(exc).split())}") from exc


_FORMS = {"--set": "--set PATH=VALUE, e.g. --set links.a.lpm_units=4",
          "--grid": "--grid PATH=VALUE, VALUE a list V1,V2,.. or a range START:STOP:N, e.g. "
                    "--grid r1_spring.stiffness=1e6:1e8:3"}


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    path, sep, rhs = text.partition("=")
    if not sep or not path.strip() or not rhs.strip():
        raise SweepError(f"{option} {text!r}: expected {_FORMS[option]}")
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
    problem = axis_path_problem(path)
    if problem:
        raise SweepError(f"--grid {path}: {problem}")
    match = _RANGE_RE.match(rhs)
    if match:
        start, stop = (parse_value(g) for g in match.groups()[:2])
        try:
            start, stop, num = float(start), float(stop), int(match.group(3))
        except (TypeError, ValueError) as exc:
            raise SweepError(f"--grid {path}: range needs START:STOP:N numbers; got {rhs!r}") from exc
        if not (np.isfinite(start) and np.isfinite(stop)):
            raise SweepError(f"--grid {path}: a range needs finite START and STOP; got {rhs!r}")
        if num < 1:
            raise SweepError(f"--grid {path}: a range needs N >= 1")
        return Axis(path, span=(start, stop, num, "linear"))
    if ":" in rhs and "," not in rhs:  # a range missing its count, e.g. 1e6:1e8
        raise SweepError(f"--grid {path}={rhs}: a range is START:STOP:N (N values, ends included), "
                         f"e.g. {path}={rhs.rstrip(':')}:3; a list is V1,V2,..")
    values = parse_value(f"[{rhs}]")
    return Axis(path, tuple(values))


def axes_from_spec(spec: Sweep | None) -> list[Axis]:
    """The axes of a study's `sweep:` block, in file order."""
    if spec is None:
        return []
    out = []
    for path, values in spec.grid.items():
        if isinstance(values, SweepRange):
            out.append(Axis(path, span=(values.start, values.stop, values.num, values.spacing)))
        else:
            out.append(Axis(path, tuple(values)))
    return out


def merge_axes(base: Sequence[Axis], extra: Sequence[Axis]) -> list[Axis]:
    """Axes of ``base`` with those of ``extra`` replacing same-path ones or appended."""
    out = {a.path: a for a in base}
    out.update({a.path: a for a in extra})
    return list(out.values())


def pattern_order(pattern: str) -> tuple[bool, ...]:
    """Sort key of a pattern: binary with R = 0 and the first link the most significant letter (the order of
    ALL_PATTERNS for a six-bar; the same rule over a generic study's links in the order given)."""
    return tuple(letter == "F" for letter in pattern.replace("-", ""))


MAX_GENERIC_LINKS_ALL = 16
"""Most links for which `--patterns all` lists every pattern of a generic study (2^16 = 65,536)."""


def resolve_patterns(spec: str | Sequence[str] | None, study: Study | None = None) -> tuple[str, ...]:
    """'all' or None -> the 32 patterns; 'P1,P2' or a list -> those, normalised, de-duplicated.

    For a generic ``study`` (``mechanism:`` with links) the patterns are over its links, in the order
    given: 'all' is every R/F combination, and an item is one letter per link ('RF') or the names of
    its flexible links joined by '+' ('rod+crank'; 'none' for all rigid).
    """
    if study is not None and study.links is None:
        return _generic_patterns(spec, study)
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        return ALL_PATTERNS
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    try:
        out = tuple(dict.fromkeys(parse_pattern(p) for p in items if str(p).strip()))
    except ValueError as exc:
        raise SweepError(f"--patterns: {exc}") from exc
    if not out:
        raise SweepError("--patterns: no pattern given (use 'all' or e.g. FFR-RR,RRR-RR)")
    return out


def _generic_patterns(spec: str | Sequence[str] | None, study: Study) -> tuple[str, ...]:
    """``resolve_patterns`` over a generic study's links (see there)."""
    names = study.mechanism.flexible_capable()
    if not names:
        raise SweepError("--patterns: the mechanism has no links (`links:`) to make rigid or flexible")
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        if len(names) > MAX_GENERIC_LINKS_ALL:
            raise SweepError(f"--patterns all: {len(names)} links make 2^{len(names)} patterns; list the patterns "
                             f"(all is for at most {MAX_GENERIC_LINKS_ALL} links)")
        return tuple("".join(bits) for bits in itertools.product("RF", repeat=len(names)))
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    try:
        out = tuple(dict.fromkeys(parse_generic_pattern(str(p).replace("+", ","), study.mechanism)
                                  for p in items if str(p).strip()))
    except ValueError as exc:
        raise SweepError(f"--patterns: {str(exc).removeprefix('pattern: ')}") from exc
    if not out:
        raise SweepError(f"--patterns: no pattern given (use 'all' or one R/F letter per link: {', '.join(names)})")
    return out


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
        raise SweepError(validation_message(exc)) from None


def apply_settings(study: Study, settings: Sequence[tuple[str, object]]) -> Study:
    """The study with the ``--set`` values applied; an error names the --set PATH=VALUE it comes from."""
    try:
        return apply_values(study, settings)
    except SweepError as exc:
        text = str(exc)
        for path, value in settings:
            if text.startswith(f"{path}:") or text.startswith(f"{path!r}:"):
                reason = text.split(":", 1)[1].strip()
                raise SweepError(f"--set {path}={_shown(value)}: {reason}") from None
        shown = " ".join(f"--set {p}={_shown(v)}" for p, v in settings)
        raise SweepError(f"{shown}: {text}") from None


def _shown(value: object) -> str:
    """A value as it would be typed after --set PATH=."""
    return json.dumps(value) if not isinstance(value, str) else value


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


def axis_header(path: str) -> str:
    """A column name for a study field: 'links.a.youngs_modulus [Pa]' (no brackets when it has no unit)."""
    unit = field_unit(path)
    return f"{path} [{unit}]" if unit else path


def setting_header(path: str) -> str:
    """The column of a ``--set`` value: 'set links.a.lpm_units [-]'."""
    return f"set {axis_header(path)}"


def _model_of(annotation: object) -> type[BaseModel] | None:
    """The pydantic model inside an annotation such as Optional[Link] or tuple[Segment, ...]."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None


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
    controller: str | None = None  # a controller of study.control to run closed loop too (`--control`)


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
        lengths = {a.path: a.size for a in axes}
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
            st = (resolved.model_copy(update={"pattern": pattern}) if resolved.links is not None else  # generic:
                  resolved.model_copy(update={"mechanism": resolved.mechanism.with_pattern(pattern)}))  # its links
            digest = configuration_hash(st, pattern, table)
            tasks.append(SweepTask(f"{pattern}-{digest[:12]}", 0, pattern, canonical, st, digest, table))
    tasks.sort(key=lambda t: pattern_order(t.pattern))  # stable: grid order within a pattern
    return [SweepTask(t.key, k, t.pattern, t.values, t.study, t.hash, t.table) for k, t in enumerate(tasks)]


# ---------------------------------------------------------------- a sweep's definition

@dataclass(frozen=True)
class SweepDefinition:
    """What a sweep runs: the study (settings applied), its patterns, axes, settings and configurations.

    ``settings`` and the configurations' values are canonical (as validated, e.g. '5e10' -> 5e10);
    ``hash`` is the definition's (see ``definition_hash``), which names its default run folder.
    """

    study: Study
    patterns: tuple[str, ...]
    axes: tuple[Axis, ...]
    combine: str
    settings: tuple[tuple[str, object], ...]
    tasks: tuple[SweepTask, ...]
    hash: str

    @property
    def weights(self) -> RankingWeights:
        """The ranking weights (the study's sweep.ranking, else the defaults)."""
        return (self.study.sweep or Sweep()).ranking

    @property
    def folder_name(self) -> str:
        """'sweep-<first 10 hex digits of the definition hash>': one run folder per definition."""
        return f"sweep-{self.hash[:10]}"

    def describe(self) -> dict:
        """The definition as plain data (for the manifest)."""
        return {"hash": self.hash, "patterns": list(self.patterns), "combine": self.combine,
                "axes": {a.path: [v for v in _canonical_axis(self.tasks, k)] for k, a in enumerate(self.axes)},
                "settings": {p: v for p, v in self.settings}}


def _canonical_axis(tasks: Sequence[SweepTask], k: int) -> list:
    """The canonical values of axis ``k`` over the configurations, in grid order, each once."""
    seen: dict[str, object] = {}
    for t in tasks:
        value = t.values[k][1]
        seen.setdefault(json.dumps(value, sort_keys=True), value)
    return list(seen.values())


def definition_hash(patterns: Iterable[str], points: Iterable[tuple[tuple[str, object], ...]],
                    settings: Iterable[tuple[str, object]]) -> str:
    """SHA-256 of a sweep's definition: its patterns (as a set), grid points (in order) and settings.

    The study's other fields are left out on purpose: editing the study re-runs the same sweep
    in the same folder (each configuration's own hash tells what must be recomputed).
    """
    payload = {"patterns": sorted(set(patterns), key=pattern_order),
               "points": [[list(pv) for pv in point] for point in points],
               "settings": sorted([p, v] for p, v in dict(settings).items())}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def define_sweep(study: Study, patterns: str | Sequence[str] | None = None,
                 settings: Sequence[tuple[str, object]] = (), axes: Sequence[Axis] = (),
                 combine: str | None = None, table: Table = None,
                 controller: str | None = None, max_configurations: int | None = None,
                 jobs: int = 1) -> SweepDefinition:
    """The sweep of ``study``: its `sweep:` block, with ``patterns``, ``axes`` and ``combine`` overriding it.

    ``settings`` (path, value) are set on the study for every configuration; a path that is also
    an axis is refused, since the axis would override the setting everywhere. ``controller`` names
    a controller of the study's `control.controllers` that every configuration also runs closed
    loop (it is part of the configurations' and the definition's hashes). A sweep of more than
    ``max_configurations`` (default ``fbl_cli.sweep.size.MAX_CONFIGURATIONS``) is refused before any is
    made (SweepError with the estimated cost).
    """
    from fbl_cli.sweep.size import MAX_CONFIGURATIONS, size_problem

    resolved = apply_settings(study, settings)  # first, so --set may change sweep.* too
    spec = resolved.sweep or Sweep()
    all_axes = merge_axes(axes_from_spec(spec), axes)
    clash = sorted({p for p, _ in settings} & {a.path for a in all_axes})
    if clash:
        raise SweepError(f"--set {clash[0]}: is also a sweep axis (--grid or sweep.grid); set it in one place")
    dumped = resolved.model_dump(mode="json")
    canonical = tuple((p, get_path(dumped, p)) for p in dict(settings))
    pats = resolve_patterns(patterns if patterns is not None else spec.patterns, resolved)
    mode = combine or spec.combine
    problem = size_problem(resolved, pats, all_axes, mode, max_configurations or MAX_CONFIGURATIONS, jobs)
    if problem:
        raise SweepError(problem)
    tasks = tuple(expand(resolved, pats, all_axes, mode, table))
    if controller is not None:
        names = [c.name for c in resolved.control.controllers]
        if controller not in names:
            raise SweepError(f"--control {controller}: the study has no such controller; it has {', '.join(names)}")
        if resolved.links is None:
            _check_generic_control(tasks, controller)
        tasks = tuple(replace(t, controller=controller, key=f"{t.pattern}-{_with(t.hash, controller)[:12]}",
                              hash=_with(t.hash, controller)) for t in tasks)
    closed_loop = [k for k, v in (resolved.sweep or Sweep()).ranking.model_dump().items()
                   if k.startswith("control_") and v > 0]
    if closed_loop and controller is None:
        raise SweepError(f"sweep.ranking.{closed_loop[0]}: weighs a closed-loop metric, which only "
                         "`--control NAME` computes; give --control or set the weight to 0")
    points = [t.values for t in tasks if t.pattern == tasks[0].pattern] if tasks else []
    marks = canonical + ((("--control", controller),) if controller else ())
    return SweepDefinition(resolved, pats, tuple(all_axes), mode, canonical, tasks,
                           definition_hash(pats, points, marks))


def _with(digest: str, controller: str) -> str:
    """A configuration's hash when it also runs ``controller`` closed loop."""
    return hashlib.sha256(f"{digest}:control:{controller}".encode("utf-8")).hexdigest()


def _check_generic_control(tasks: Sequence[SweepTask], controller: str) -> None:
    """Refuse `--control` on a generic study when no configuration can run ``controller`` (SweepError with the
    first pattern's reason, ``control.generic.generic_problem``); a pattern it cannot run (e.g. PD-LQR on an all
    rigid one) gets that reason in its ``control_status`` column instead."""
    from fbl_cli.control.generic import generic_problem

    problems = {}
    for t in tasks:
        if t.pattern not in problems:
            spec = [c for c in t.study.control.controllers if c.name == controller]
            problems[t.pattern] = generic_problem(t.study, spec)
    if problems and all(problems.values()):
        raise SweepError(f"--control {controller}: {next(iter(problems.values()))}")
