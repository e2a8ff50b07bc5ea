"""Property: any broken study is refused in one line or computed honestly, never a traceback.

Random mutations of every study in studies/ (wrong types, signs, non-finite and huge numbers, missing
and extra fields, duplicate keys, broken YAML) go through `fbl validate`, and for the generic
studies through `fbl simulate` too. Whatever the mutation: no traceback; exit 0, 1 or 2; a refusal
or failure is one error line; exit 0 never comes with an empty or non-finite result; exit 2 never
writes into the output folder. The studies are made cheap first (LPM 2 per link, moves and holds
of at most 0.05 s) so a hundred-odd runs take well under a minute.

Issue 12's families: names as paths (any study name stays one folder inside results/, or is refused
with nothing written), concurrent runs (a locked run folder is never written by another command),
grid sizes (counted exactly from the axes' lengths, refused at once beyond the bound, up to 1e12
points) and corrupt run folders (a damaged file is reported, never a traceback).
"""

from __future__ import annotations

import copy
import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fbl_cli.cli.main import main

STUDIES = sorted((Path(__file__).resolve().parents[1] / "studies").glob("*.yaml"))


def _cheap(data: dict) -> dict:
    """The study with LPM 2 per link and moves and holds of at most 0.05 s (same targets)."""
    data = copy.deepcopy(data)
    for link in (data.get("links") or {}).values():
        link["lpm_units"] = 2
    for segment in data["reference"]["segments"]:
        if segment.get("profile") != "step":
            segment["duration"] = min(segment["duration"], 0.05)
        segment["hold"] = min(segment.get("hold", 0.0), 0.05)
    return data


BASES = {p.stem: _cheap(yaml.safe_load(p.read_text(encoding="utf-8"))) for p in STUDIES}
VALUES = ["abc", "", [], {}, None, True, 0, -1, 1e30, -1e30, 1e-300, 10 ** 12, 3.7, [1, 2, 3],
          math.inf, -math.inf, math.nan]


def _paths(node, prefix=()):
    """Every path to a value in a nested mapping/list, the root excluded."""
    if prefix:
        yield prefix
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield from _paths(value, prefix + (key,))


@st.composite
def field_mutants(draw, data: dict) -> str:
    """One or two changes of a field: a value of another type or sign, non-finite, huge, deleted, or an extra key."""
    data = copy.deepcopy(data)
    for _ in range(draw(st.integers(1, 2))):
        paths = list(_paths(data))
        path = paths[draw(st.integers(0, len(paths) - 1))]
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        key, old = path[-1], parent[path[-1]]
        action = draw(st.sampled_from(["value", "value", "negate", "scale", "delete", "extra"]))
        number = isinstance(old, (int, float)) and not isinstance(old, bool)
        if action == "value" or (action in ("negate", "scale") and not number):
            parent[key] = draw(st.sampled_from(VALUES))
        elif action == "negate":
            parent[key] = -old
        elif action == "scale":
            parent[key] = old * draw(st.sampled_from([1e6, 1e-6]))
        elif action == "delete":
            del parent[key]
        elif isinstance(old, dict):
            old["bogus_field"] = 1
        elif isinstance(old, list):
            old.append(copy.deepcopy(old[0]) if old else 1)
        elif isinstance(parent, dict):
            parent["bogus_field"] = 1
        else:
            parent.append(copy.deepcopy(old))
    return yaml.safe_dump(data, sort_keys=False)


@st.composite
def text_mutants(draw, data: dict) -> str:
    """The study's YAML with a line repeated (duplicate key), an unclosed bracket, a tab, or a line cut short."""
    lines = yaml.safe_dump(data, sort_keys=False).splitlines()
    k = draw(st.integers(0, len(lines) - 1))
    action = draw(st.sampled_from(["duplicate", "bracket", "tab", "cut"]))
    if action == "duplicate":
        lines.insert(k, lines[k])
    elif action == "bracket":
        lines[k] += " ["
    elif action == "tab":
        lines[k] = "\t" + lines[k]
    else:
        lines[k] = lines[k][: len(lines[k]) // 2]
    return "\n".join(lines) + "\n"


@st.composite
def mutants(draw) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(BASES)))
    strategy = text_mutants if draw(st.integers(0, 4)) == 0 else field_mutants
    return name, draw(strategy(BASES[name]))


def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def _one_line(result) -> None:
    """No traceback; exit 0, 1 or 2; a refusal or failure is one error line."""
    err = result.stderr
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in err + result.stdout, err
    assert result.exit_code in (0, 1, 2), (result.exit_code, err)
    if result.exit_code:
        errors = [ln for ln in err.splitlines() if ln.lower().startswith("error")]
        assert len(errors) == 1, err


def _check(result, command: str, out: Path | None) -> None:
    _one_line(result)
    if result.exit_code == 2 and out is not None:
        assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())
    if result.exit_code == 0:
        shown = [ln for ln in result.stdout.splitlines() if "not judged" not in ln]  # a hold too short: nan, named
        assert not any(re.search(r"\b(nan|inf)\b", ln) for ln in shown), result.stdout
        if command == "validate":
            assert ": valid" in result.stdout
        elif (out / "shape.csv").exists():  # a static study (`statics:`): the deformed shape
            shape = pd.read_csv(out / "shape.csv").drop(columns="link")
            assert len(shape) >= 2 and np.isfinite(shape.to_numpy(float)).all()
            assert json.loads((out / "metrics.json").read_text())
        else:
            frame = pd.read_csv(out / "timeseries.csv")
            assert len(frame) >= 2 and np.isfinite(frame.to_numpy(float)).all()
            assert json.loads((out / "metrics.json").read_text())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutants())
def test_mutated_studies_are_refused_in_one_line_or_computed(mutant):
    name, text = mutant
    runner = _runner()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.yaml"
        path.write_text(text, encoding="utf-8")
        _check(runner.invoke(main, ["validate", str(path)]), "validate", None)
        if "links" not in BASES[name]:  # generic studies are cheap to simulate
            out = Path(tmp) / "out"
            _check(runner.invoke(main, ["simulate", str(path), "-q", "-o", str(out)]), "simulate", out)


# ---------------------------------------------------------------- names as paths (issue 12)

NAME_CHARS = ["a", "b", "-", "_", " ", ".", "/", "\\", "\n", "\t", "\x00", "\x7f", "é", "研", "\u200b"]


@st.composite
def names(draw) -> str:
    """A name from letters, dots, separators, control characters and unicode; now and then a long one."""
    text = "".join(draw(st.lists(st.sampled_from(NAME_CHARS), min_size=0, max_size=12)))
    return text * draw(st.sampled_from([1, 1, 1, 30]))


def _tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(names())
def test_any_name_stays_one_folder_inside_results(name):
    """Whatever the study's name: refused at load (exit 2, nothing written anywhere) exactly when it is not
    one safe path component, else the results land in results/<name>/ and nowhere else."""
    from fbl_cli.schema.base import path_component_problem

    data = copy.deepcopy(BASES["pendulum"])
    data["name"] = name
    runner = _runner()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "base" / "work"
        work.mkdir(parents=True)
        (work / "study.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
        with _chdir(work):
            result = runner.invoke(main, ["simulate", "study.yaml", "-q"])
        _one_line(result)
        expected = path_component_problem(name)
        if expected is not None:
            assert result.exit_code == 2 and "name:" in result.stderr, (name, result.stderr)
            assert _tree(Path(tmp) / "base") == ["work", "work/study.yaml"]
        else:
            assert result.exit_code == 0, (name, result.stderr)
            assert {p.split("/")[0] for p in _tree(Path(tmp) / "base")} == {"work"}
            folder = work / "results" / name / "generic" / "simulate"
            assert (folder / "timeseries.csv").is_file()
            assert all(p.resolve().is_relative_to(folder.resolve()) for p in (work / "results").rglob("*")
                       if p.is_file())


class _chdir:
    def __init__(self, folder: Path) -> None:
        self.folder, self.old = folder, None

    def __enter__(self):
        import os

        self.old = os.getcwd()
        os.chdir(self.folder)

    def __exit__(self, *exc):
        import os

        os.chdir(self.old)


# ---------------------------------------------------------------- concurrent runs (issue 12)

@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["simulate", "modes", "control", "sweep"]), st.booleans())
def test_a_locked_run_folder_is_never_written_by_another_run(command, earlier):
    """While one run holds a folder's lock, any other writing command refuses it (exit 2, naming the pid),
    whatever the folder holds, and leaves every byte as it was."""
    import os

    from fbl_cli.output.files import run_lock

    name = "pendulum" if command == "simulate" else "thesis"
    extra = {"simulate": ["-q"], "modes": [], "control": ["-q"], "sweep": ["--patterns", "RRR-RR"]}[command]
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "study.yaml"
        study.write_text(yaml.safe_dump(BASES[name]), encoding="utf-8")
        out = Path(tmp) / "run"
        out.mkdir()
        if earlier:
            (out / "summary.csv").write_text("config,status\nRRR-RR-0,ok\n")
            (out / "configs").mkdir()
        before = {p: p.read_bytes() if p.is_file() else None for p in out.rglob("*")}
        with run_lock(out, "the first run"):
            result = _runner().invoke(main, [command, str(study), "-o", str(out), *extra])
            _one_line(result)
            assert result.exit_code == 2 and f"(pid {os.getpid()}: the first run)" in result.stderr, result.stderr
        assert {p: p.read_bytes() if p.is_file() else None for p in out.rglob("*")} == before


# ---------------------------------------------------------------- grid sizes (issue 12)

GRID_PATHS = ["r1_spring.stiffness", "lpm_damping", "links.a.youngs_modulus"]


@st.composite
def grids(draw) -> tuple[list[str], int, str, int, int | None]:
    """--grid options (lists and ranges up to 1e12 points), the patterns' count, combine, --max-configurations,
    and the exact count of configurations (None: zipped axes of unequal lengths)."""
    options, sizes = [], []
    for path in draw(st.lists(st.sampled_from(GRID_PATHS), min_size=1, max_size=3, unique=True)):
        if draw(st.booleans()):
            n = draw(st.integers(1, 4))
            options.append(f"{path}=" + ",".join(str(1e6 * (k + 1)) for k in range(n)))
        else:
            n = draw(st.sampled_from([1, 3, 50, 10 ** 6, 10 ** 12]))
            options.append(f"{path}=1e-5:1e-4:{n}" if path == "lpm_damping" else f"{path}=1e6:1e8:{n}")
        sizes.append(n)
    patterns = draw(st.integers(1, 32))
    mode = draw(st.sampled_from(["product", "zip"]))
    maximum = draw(st.sampled_from([1, 10, 10_000]))
    points = math.prod(sizes) if mode == "product" else (sizes[0] if len(set(sizes)) == 1 else None)
    return options, patterns, mode, maximum, None if points is None else points * patterns


@settings(max_examples=40, deadline=None)
@given(grids())
def test_grid_sizes_are_counted_without_expanding_and_bounded(grid):
    """The count comes from the axes' lengths and is exact; a sweep beyond --max-configurations is refused at
    once (exit 2, the count in the line, nothing written), however large (1e12 points would never end)."""
    from fbl_cli.schema import ALL_PATTERNS
    from fbl_cli.sweep.grid import SweepError, combine, parse_axis
    from fbl_cli.sweep.size import grid_points

    options, count, mode, maximum, total = grid
    axes = [parse_axis(o) for o in options]
    if total is None:
        try:
            grid_points(axes, mode)
        except SweepError as exc:
            assert "zipped axes need equal lengths" in str(exc)
        else:
            raise AssertionError("unequal zipped axes were counted")
        return
    assert grid_points(axes, mode) * count == total
    if total <= 5000:
        assert len(combine(axes, mode)) * count == total
    if total > maximum:
        patterns = ",".join(ALL_PATTERNS[:count])
        with tempfile.TemporaryDirectory() as tmp:
            study = Path(tmp) / "study.yaml"
            study.write_text(yaml.safe_dump(BASES["thesis"]), encoding="utf-8")
            out = Path(tmp) / "out"
            args = ["sweep", str(study), "--patterns", patterns, "--combine", mode, "--max-configurations",
                    str(maximum), "-o", str(out)]
            for option in options:
                args += ["--grid", option]
            result = _runner().invoke(main, args)
            _one_line(result)
            assert result.exit_code == 2 and f"the sweep has {total:,} configurations" in result.stderr, result.stderr
            assert not out.exists()


# ---------------------------------------------------------------- corrupt run folders (issue 12)

@pytest.fixture(scope="module")
def run_folders(tmp_path_factory) -> Path:
    """The session's small run folders (tests/report_runs.py): simulate, modes, sweep and control."""
    from report_runs import make_runs

    return make_runs(tmp_path_factory.getbasetemp() / "report_runs")[1]


DAMAGES = ["truncate", "garbage", "empty", "delete", "append"]


def _damage(path: Path, how: str, where: float) -> None:
    data = path.read_bytes()
    cut = int(where * len(data))
    if how == "truncate":
        path.write_bytes(data[:cut])
    elif how == "garbage":
        path.write_bytes(data[:cut] + bytes(range(256)) + data[cut + 256:])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "delete":
        path.unlink()
    else:
        path.write_bytes(data + b"\x00\xff{not, fbl's")


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                     HealthCheck.function_scoped_fixture])
@given(pick=st.integers(0, 10 ** 6), how=st.sampled_from(DAMAGES), where=st.floats(0.0, 1.0))
def test_a_corrupt_run_folder_is_reported_never_a_traceback(run_folders, pick, how, where):
    """A run folder with a truncated, garbled, emptied, deleted or extended file: `fbl report` (and `fbl animate`
    for a motion file) ends in a report (naming what it could not read) or one error line, exit 0 or 2."""
    import shutil

    files = sorted(p.relative_to(run_folders) for p in run_folders.rglob("*") if p.suffix in (".csv", ".json", ".npz"))
    name = str(files[pick % len(files)])
    top = Path(*name.split("/")[: 1 if name.startswith("sweep/") else 2])  # the run folder holding it
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        shutil.copytree(run_folders / top, runs / top)
        _damage(runs / name, how, where)
        result = _runner().invoke(main, ["report", str(runs)])
        _one_line(result)
        assert result.exit_code in (0, 2), result.stderr
        assert (runs / "report.html").is_file() == (result.exit_code == 0)
        if result.exit_code == 2:
            assert "unreadable" in result.stderr or "no run folder" in result.stderr, result.stderr
        if name.endswith(".npz") and how != "append":  # animate reads it (an intact one draws: ~1 s, left out)
            folder = (runs / name).parent
            if folder.parent.name == "configs":  # a sweep configuration's: animate the sweep
                folder = folder.parent.parent
            result = _runner().invoke(main, ["animate", str(folder), "--frames", "2"])
            _one_line(result)
            assert result.exit_code in (0, 2), result.stderr


# ---------------------------------------------------------------- unsymmetric six-bars (issue 12, items 18-19)

@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mass=st.floats(0.04, 0.09), stretch=st.floats(-3e-6, 3e-6), gravity=st.sampled_from([-9.81, 0.0]))
def test_an_unsymmetric_six_bar_always_trims(mass, stretch, gravity):
    """Crank a heavier or lighter than rocker c, a few micrometres longer or shorter (the r1 slide takes it up),
    with or without gravity: the home pose is no longer a torque-free toggle, and `fbl validate` must still
    find the held equilibrium and its modes (exit 0), never 'no static equilibrium'."""
    data = yaml.safe_load((Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml").read_text())
    data["links"]["a"]["mass"] = mass
    data["links"]["a"]["length"] += stretch
    data["gravity"] = [0.0, gravity]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "unsymmetric.yaml"
        path.write_text(yaml.safe_dump(data), encoding="utf-8")
        result = _runner().invoke(main, ["validate", str(path)])
    assert result.exit_code == 0, (mass, stretch, gravity, result.output)
    assert "stability at q = 0 rad (motor held)" in result.output
