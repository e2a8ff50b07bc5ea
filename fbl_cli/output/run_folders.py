"""What `fbl report` reads, as plain data: the run folders found under the given paths.

A folder is recognised by the files in it, never by its name: summary.csv + manifest.json (a
sweep), metrics.json (a simulation), modes.csv (modes), control_summary.csv (a control run).
The study's facts are computed in ``fbl_cli.dynamics.study_facts``.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import pandas as pd

from fbl_cli.sweep.ranking import Ranking, infeasible_reasons, rank, rigid_mass_note
from fbl_cli.sweep.worker import metric_columns
from fbl_cli.schema import RankingWeights, Study

FIGURE_ORDER = {"sweep": ("torque", "deflection_heatmap", "pareto", "ranking"),
                "simulate": ("torque", "force", "deflection", "motion"),
                "modes": ("mode_shapes",),
                "control": ("tracking", "torque", "deflection")}
MARKERS = "summary.csv + manifest.json, metrics.json, modes.csv or control_summary.csv"
MODES_COLUMNS = ("kind", "natural_frequency [Hz]")
CONTROL_COLUMNS = ("controller", "type", "status", "message")


@dataclass
class FoundRun:
    """One run folder: its kind, the files read from it, its figures (PNG, else SVG) and animations."""

    kind: str  # "sweep", "simulate", "modes", "control"
    path: Path
    table: pd.DataFrame = field(default_factory=pd.DataFrame)  # summary.csv, modes.csv, control_summary.csv
    doc: dict = field(default_factory=dict)  # manifest.json, metrics.json, modes.json, control.json
    figures: list[Path] = field(default_factory=list)
    animations: list[Path] = field(default_factory=list)

    @property
    def written(self) -> str:
        """Time the folder's newest file was written (local time, ISO 8601)."""
        newest = max((p.stat().st_mtime for p in self.path.iterdir() if p.is_file()), default=0.0)
        return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(newest))

    @property
    def command(self) -> str | None:
        """The command line that made the folder, if the run recorded one (key ``command``)."""
        value = self.doc.get("command")
        return " ".join(value) if isinstance(value, list) else value


@dataclass
class RunSet:
    """Every run folder found, by kind, and the files that could not be read (with why)."""

    folders: list[FoundRun] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def of(self, kind: str) -> list[FoundRun]:
        return [f for f in self.folders if f.kind == kind]

    def groups(self) -> list[list[FoundRun]]:
        """Simulate and modes folders of one configuration: those sharing a parent folder, simulate first."""
        by_parent: dict[Path, list[FoundRun]] = {}
        for f in self.folders:
            if f.kind in ("simulate", "modes"):
                by_parent.setdefault(f.path.parent, []).append(f)
        return [sorted(g, key=lambda f: f.kind != "simulate") for g in by_parent.values()]


def _figures(folder: Path, kind: str) -> list[Path]:
    """The folder's figures, each once (PNG preferred to SVG), in the kind's reading order, then by name."""
    stems = {p.stem: p for p in sorted(folder.glob("*.svg"))}
    stems.update({p.stem: p for p in sorted(folder.glob("*.png"))})
    order = FIGURE_ORDER.get(kind, ())
    return [stems[s] for s in sorted(stems, key=lambda s: (order.index(s) if s in order else len(order), s))]


class Unreadable(ValueError):
    """A run folder's file is there but cannot be used; the message names the file and why."""


SUMMARY_COLUMNS = ("config", "pattern", "status", "score [-]", "rank [-]", "pareto [-]", "message")
"""Columns every summary.csv has (besides the axes and the metrics of ``metric_columns``)."""


def _read_json(path: Path) -> dict:
    doc = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(doc, dict):
        raise ValueError("not a JSON object")
    return doc


def _whole(path: Path) -> None:
    """Refuse a file that does not end its last line (fbl writes every CSV with one): cut short."""
    with path.open("rb") as handle:
        handle.seek(0, os.SEEK_END)
        if handle.tell() == 0:
            raise ValueError("the file is empty")
        handle.seek(-1, os.SEEK_END)
        if handle.read(1) != b"\n":
            raise ValueError("its last line is cut short (a truncated file)")


def _read_csv(path: Path, needed: Sequence[str], **kwargs) -> pd.DataFrame:
    _whole(path)
    table = pd.read_csv(path, **kwargs)
    missing = [c for c in needed if c not in table.columns]
    if missing:
        raise ValueError(f"no column {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''} "
                         "(a truncated or foreign file)")
    return table


GENERIC_COLUMNS = ("moving_mass [kg]", "rigid_mass [kg]", "flexible_mass [kg]", "peak_deflection [m]",
                   "residual_vibration [m]", "motor_sizing [-]")
"""Metric columns every generic study's summary.csv has (``sweep.worker.generic_metric_columns``; its links'
and its driving load's columns depend on the study)."""


def read_summary(path: Path) -> pd.DataFrame:
    """summary.csv as `sweep_store.summary_table` built it: text keys, integer rank, boolean Pareto; a
    generic study's (a ``motor_sizing [-]`` column) with its own columns."""
    _whole(path)
    generic = "motor_sizing [-]" in pd.read_csv(path, nrows=0).columns
    table = _read_csv(path, SUMMARY_COLUMNS + (GENERIC_COLUMNS if generic else tuple(metric_columns())),
                      dtype={"config": str, "pattern": str, "status": str, "message": str,
                             "infeasible_reason [-]": str, "motor_sizing [-]": str},
                      keep_default_na=False, na_values=[""])
    for col in ("message", "infeasible_reason [-]"):
        if col in table.columns:
            table[col] = table[col].fillna("")
    if "rank [-]" in table.columns:
        table["rank [-]"] = table["rank [-]"].astype("Int64")
    if "pareto [-]" in table.columns:
        table["pareto [-]"] = table["pareto [-]"].map({1: True, 0: False, 1.0: True, 0.0: False}).astype("boolean")
    return table


def _read(path: Path, reader):
    """``reader(path)``, its failure an Unreadable naming the file and why."""
    try:
        return reader(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else " ".join(str(exc).split())
        raise Unreadable(f"{path}: unreadable: {why or type(exc).__name__}") from None


def _read_manifest(path: Path) -> dict:
    doc = _read_json(path)
    if not isinstance(doc.get("configurations", []), list):
        raise ValueError("'configurations' is not a list")
    return doc


def _read_folder(folder: Path, files: set[str]) -> list[FoundRun]:
    found = []
    if {"summary.csv", "manifest.json"} <= files:
        found.append(FoundRun("sweep", folder, _read(folder / "summary.csv", read_summary),
                               _read(folder / "manifest.json", _read_manifest)))
    if "metrics.json" in files:
        found.append(FoundRun("simulate", folder, doc=_read(folder / "metrics.json", _read_json)))
    if "modes.csv" in files:
        doc = _read(folder / "modes.json", _read_json) if "modes.json" in files else {}
        found.append(FoundRun("modes", folder, _read(folder / "modes.csv", lambda p: _read_csv(p, MODES_COLUMNS)), doc))
    if "control_summary.csv" in files:
        doc = _read(folder / "control.json", _read_json) if "control.json" in files else {}
        found.append(FoundRun("control", folder, _read(folder / "control_summary.csv",
                                                       lambda p: _read_csv(p, CONTROL_COLUMNS)), doc))
    for f in found:
        f.figures = _figures(folder, f.kind)
        f.animations = sorted(folder.glob("*animation*.html")) if f.kind == "simulate" else []
    return found


def find_runs(paths: Sequence[Path]) -> RunSet:
    """Every run folder inside ``paths`` (each path itself included), each once, in path order."""
    runs, seen = RunSet(), set()
    for root in paths:
        for folder, dirs, files in os.walk(root):
            dirs.sort()
            here = Path(folder)
            if here.resolve() in seen:
                continue
            seen.add(here.resolve())
            try:
                runs.folders += _read_folder(here, set(files))
            except Unreadable as exc:
                runs.problems.append(str(exc))
    return runs


def hash_mismatches(runs: RunSet, study_hash: str) -> list[str]:
    """A line per sweep folder whose manifest records another study than the one given (its hash differs)."""
    return [f"{run.path}: the sweep was run from another study (or with --set values): its manifest's study hash "
            f"{str(run.doc.get('study_hash'))[:12]} is not --study's {study_hash[:12]}"
            for run in runs.of("sweep") if run.doc.get("study_hash") not in (None, study_hash)]


# ---------------------------------------------------------------- the sweep's recommendation

def sweep_ranking(table: pd.DataFrame, weights: RankingWeights) -> tuple[Ranking, bool]:
    """The ranking of the stored table under ``weights``, and whether it gives the file's ranks."""
    ok = table[table["status"] == "ok"] if len(table) else table
    ranking = rank(ok, weights)
    stored = table.loc[ranking.index, "rank [-]"].astype("float").to_numpy() if ranking.success else []
    same = ranking.success and len(stored) == len(ranking.rank) and all(
        a == b for a, b in zip(stored, ranking.rank))
    return ranking, bool(same)


def infeasible(table: pd.DataFrame) -> pd.DataFrame:
    """The configurations that break a hard motor limit, with the reason (config, pattern, reason)."""
    ok = table[table["status"] == "ok"] if len(table) else table
    reasons = infeasible_reasons(ok)
    return pd.DataFrame({"config": ok.loc[reasons.index, "config"], "pattern": ok.loc[reasons.index, "pattern"],
                         "reason": reasons.to_numpy()})


def mass_note(study: Study | None) -> str:
    return rigid_mass_note(study.links.have_rigid_builds()) if study is not None and study.links else ""
