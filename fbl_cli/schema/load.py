"""Reading a study: YAML study files (duplicate keys, line numbers), motion tables, the study hash."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import yaml
from pydantic import ValidationError

from fbl_cli.schema import Study, validation_message

PathLike = str | os.PathLike[str]


class StudyError(Exception):
    """A study or data file cannot be used; the message is one line naming file, field and reason."""


def format_validation_error(source: PathLike, error: ValidationError) -> str:
    """One-line message 'file: path: msg; path: msg' for a pydantic ValidationError."""
    return f"{source}: {validation_message(error)}"


MAX_STUDY_BYTES = 1_000_000
"""Largest study file read: the thesis study is 6 kB; a 50 MB file took 53 s to validate."""

MAX_YAML_NODES = 200_000
"""Most values (scalars, lists, mappings) a study may hold once its aliases are expanded: every alias
refers to its anchor's whole subtree, so a few lines of nested aliases (a "billion laughs") expand
to more values than memory holds."""


def _expanded_size(root: yaml.Node) -> int:
    """Values in the document under ``root`` with every alias expanded, counted without expanding (memoised)."""
    sizes: dict[int, int] = {}
    order, stack = [], [root]
    while stack:  # iterative: a deep document must not exhaust the Python stack
        node = stack.pop()
        if id(node) in sizes:
            continue
        sizes[id(node)] = -1  # seen; counted below, children first
        order.append(node)
        children = (node.value if isinstance(node, yaml.SequenceNode) else
                    [n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else [])
        stack.extend(c for c in children if id(c) not in sizes)
    for node in reversed(order):
        children = (node.value if isinstance(node, yaml.SequenceNode) else
                    [n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else [])
        sizes[id(node)] = 1 + sum(max(sizes.get(id(c), 1), 1) for c in children)
    return sizes[id(root)]


class _StudyConstruction:
    """The safe loader (no tags that build Python objects), refusing a key given twice in one mapping.

    PyYAML keeps the last of two equal keys silently; a study with ``pattern:`` twice would run
    the second. Keys brought in by a merge (``<<: *anchor``) may still be overridden, as YAML intends.
    """

    def get_single_data(self):
        """The document, refused before it is built if its aliases expand it beyond MAX_YAML_NODES."""
        node = self.get_single_node()
        if node is None:
            return None
        size = _expanded_size(node)
        if size > MAX_YAML_NODES:
            raise yaml.YAMLError(f"the document holds {size:.3g} values once its aliases (*name) are expanded; a "
                                 f"study has at most {MAX_YAML_NODES:,} (long lists go in a CSV file, nested "
                                 "aliases are an alias bomb)")
        return self.construct_document(node)

    def construct_object(self, node, deep=False):
        """A value its tag cannot build from its text (a timestamp that is no date, ``!!float abc``) is a YAML
        error at its line, not a ValueError."""
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError) as exc:
            value = f" (the value {node.value!r})" if isinstance(node, yaml.ScalarNode) else ""
            raise yaml.constructor.ConstructorError(None, None, f"{exc}{value}", node.start_mark) from None

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[object, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base constructor names it
                    break
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r} (first given at line {first + 1})",
                        key_node.start_mark)
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


class _StudyLoader(_StudyConstruction, yaml.SafeLoader):
    """``_StudyConstruction`` on PyYAML's Python parser: the one whose errors ``yaml_error_message`` words."""


_FastStudyLoader = (type("_FastStudyLoader", (_StudyConstruction, yaml.CSafeLoader), {})
                    if getattr(yaml, "__with_libyaml__", False) else None)
"""``_StudyConstruction`` on libyaml's parser (~10x faster to parse; the same nodes, built by the same Python
constructor): a document it refuses is parsed again by ``_StudyLoader``, whose error is the one reported."""


_UNCLOSED = ("flow sequence", "flow mapping", "quoted scalar")  # errors found far from the opening bracket


def yaml_error_message(exc: yaml.MarkedYAMLError) -> str:
    """'line N: reason' for a YAML syntax error, N the line where the mistake is.

    PyYAML's problem mark is where parsing gave up; for an unclosed bracket or quote that is the
    next line it could not read, so the line named is the one where the bracket or quote opens.
    """
    problem, context = exc.problem_mark, exc.context_mark
    what = (exc.context or "").removeprefix("while parsing ").removeprefix("while scanning ").removeprefix("a ")
    if context is not None and problem is not None and context.line != problem.line:
        found = f"{exc.problem} at line {problem.line + 1}"
        if any(kind in what for kind in _UNCLOSED):
            return f"line {context.line + 1}: the {what} that starts here is not closed ({found})"
        hint = "check the indentation; " if "block" in what else ""
        return f"line {problem.line + 1}: {exc.problem} ({hint}in the {what} that starts at line {context.line + 1})"
    mark = problem or context
    where = f"line {mark.line + 1}: " if mark is not None else ""
    reason = " ".join(str(p) for p in (exc.context, exc.problem) if p)
    return f"{where}{reason or 'invalid YAML'}"


def _read_yaml(path: Path) -> object:
    """Parse a YAML file with the safe loader, refusing duplicate keys, turning any failure into StudyError."""
    if path.is_dir():
        raise StudyError(f"{path}: is a folder, not a study file")
    try:
        with path.open("rb") as handle:
            data = handle.read(MAX_STUDY_BYTES + 1)
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: cannot read file: {exc}") from exc
    if len(data) > MAX_STUDY_BYTES:
        raise StudyError(f"{path}: the file is larger than {MAX_STUDY_BYTES / 1e6:g} MB; a study file is a few kB "
                         "(motion tables go in a CSV file, reference.table)")
    if _FastStudyLoader is not None and "\t" not in text:  # a tab libyaml takes as a separator the other refuses
        try:
            return yaml.load(text, Loader=_FastStudyLoader)  # a CSafeLoader subclass
        except (yaml.YAMLError, RecursionError):
            pass  # said as the Python parser says it, below
    try:
        return yaml.load(text, Loader=_StudyLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.MarkedYAMLError as exc:
        raise StudyError(f"{path}: {yaml_error_message(exc)}") from exc
    except yaml.YAMLError as exc:
        raise StudyError(f"{path}: invalid YAML: {' '.join(str(exc).split())}") from exc
    except RecursionError:
        raise StudyError(f"{path}: invalid YAML: nested too deeply") from None


def _resolve_table(study: Study, folder: Path, source: Path) -> Study:
    """Return the study with reference.table made absolute (relative to `folder`) and checked to exist."""
    table = study.reference.table
    if table is None:
        return study
    resolved = Path(table).expanduser()
    if not resolved.is_absolute():
        resolved = folder / resolved
    resolved = resolved.resolve()
    if not resolved.is_file():
        raise StudyError(f"{source}: reference.table: file not found: {resolved}")
    reference = study.reference.model_copy(update={"table": str(resolved)})
    return study.model_copy(update={"reference": reference})


def load_study(path: PathLike) -> Study:
    """Read and validate a study file (YAML), as every ``fbl`` command does first.

    Parameters
    ----------
    path : str or os.PathLike
        The study file. A ``reference.table`` in it is resolved relative to the file's folder.

    Returns
    -------
    Study
        The validated study, every field left out at its default (SI units throughout).

    Raises
    ------
    StudyError
        The file cannot be used: one line naming the file, the field (with its line) and the reason.

    Examples
    --------
    >>> study = load_study("studies/thesis.yaml")
    >>> study.name, study.pattern, study.links.b.length
    ('thesis', 'FFR-RR', 0.135)
    >>> load_study("studies/no_such_study.yaml")
    Traceback (most recent call last):
    ...
    fbl_cli.schema.load.StudyError: studies/no_such_study.yaml: cannot read file: [Errno 2] No such file or directory: ...
    """
    source = Path(path)
    data = _read_yaml(source)
    if not isinstance(data, dict):
        kind = "empty" if data is None else type(data).__name__
        raise StudyError(f"{source}: top level must be a mapping of study fields; got {kind}")
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        raise StudyError(format_validation_error(source, exc)) from exc
    return _resolve_table(study, source.parent, source)


def _table_rows(path: Path) -> list[dict[str, str]]:
    """Read the CSV rows of a motion table, checking the time and angle columns exist."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            columns = [c.strip() for c in (reader.fieldnames or [])]
            reader.fieldnames = columns
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise StudyError(f"{path}: cannot read motion table: {exc}") from exc
    missing = [c for c in ("time", "angle") if c not in columns]
    if missing:
        raise StudyError(f"{path}: motion table needs a header with columns time,angle; missing {missing}")
    return rows


def _parse_number(path: Path, row: int, column: str, text: str | None) -> float:
    """Parse one finite float cell of the motion table (row counted from 2, after the header)."""
    try:
        value = float((text or "").strip())
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise StudyError(f"{path}: line {row}: {column} must be a finite number; got {text!r}")
    return value


def load_motion_table(path: PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Load (time [s], angle [rad]) arrays from a CSV with header time,angle; times strictly increasing."""
    source = Path(path)
    rows = _table_rows(source)
    if len(rows) < 2:
        raise StudyError(f"{source}: motion table needs at least 2 rows; got {len(rows)}")
    t = np.array([_parse_number(source, i + 2, "time", r["time"]) for i, r in enumerate(rows)])
    angle = np.array([_parse_number(source, i + 2, "angle", r["angle"]) for i, r in enumerate(rows)])
    steps = np.diff(t)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0)) + 3
        raise StudyError(f"{source}: line {bad}: time must be strictly increasing")
    return t, angle


def canonical_json(study: Study) -> str:
    """Canonical JSON of a study: JSON-mode dump, sorted keys, no whitespace."""
    return json.dumps(study.model_dump(mode="json"), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def study_hash(study: Study) -> str:
    """SHA-256 hex digest of the study's canonical JSON, for result provenance and caching."""
    return hashlib.sha256(canonical_json(study).encode("utf-8")).hexdigest()
