"""A sweep's run folder: per-configuration result files (resume), summary.csv, manifest.json, plots.

Run folder layout::

    summary.csv          a row per configuration, a column per metric, units in the header
    manifest.json        study hash, the sweep's definition (patterns, axes, --set values), versions,
                         times, each configuration's status
    configs/<key>/       result.json (status, metrics), timeseries.csv and coordinates.npz of one
                         configuration (``SweepFolder``)
    torque.png, deflection_heatmap.png, pareto.png, ranking.png (``sweep_plots``; and .svg with --svg)
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import shutil
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from fbl_cli.sweep.ranking import Ranking, rank
from fbl_cli.sweep.grid import SweepDefinition, SweepTask
from fbl_cli.sweep.worker import PHASES, ConfigurationResult, run_configuration, summary_columns
from fbl_cli.sweep.run import SweepResult, results_frame
from fbl_cli.output.files import atomic_write_bytes, atomic_write_text
from fbl_cli.output.files import write_json, write_npz
from fbl_cli.output.provenance import provenance
from fbl_cli.output.sweep_layout import HISTORY_FILE, RESULT_FILE, SERIES_FILE, config_dir
from fbl_cli.output.sweep_labels import FIGURES
from fbl_cli.schema import RankingWeights

FLOAT_FORMAT = "{:.7g}"  # summary.csv: fixed, so every executor gives the same bytes

# ---------------------------------------------------------------- per-configuration files

def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_series(frame: pd.DataFrame, path: Path) -> Path:
    """A numeric time series as CSV (header with units, %.10g like report.write_csv), atomically; the values
    formatted compiled (``csv_format.numbers_csv``: the bytes of ``np.savetxt(.., fmt='%.10g')``)."""
    from fbl_cli.output.csv_format import header_csv, numbers_csv  # numba: loaded in a sweep's workers anyway

    atomic_write_bytes(path, header_csv(frame.columns) + numbers_csv(frame.to_numpy(float)))
    return path


def write_series_files(out: Path, result: ConfigurationResult) -> None:
    """A successful configuration's time series and coordinates into its folder; the time it took becomes the
    result's ``writing`` phase. The result keeps neither afterwards (``series_stored``): what travels back
    from a worker is its metrics."""
    start = time.perf_counter()
    folder = config_dir(out, result.key)
    folder.mkdir(parents=True, exist_ok=True)
    if result.success:
        write_series(result.to_frame(), folder / SERIES_FILE)
        if result.history is not None:
            # stored, not deflated: 25 of the worker's 37 ms of writing, for a file 1.55x the size (~10 % of the
            # folder, its CSV the rest); the same arrays
            write_npz(result.history.to_arrays(), folder / HISTORY_FILE, compressed=False)
        result.frame, result.history, result.series_stored = pd.DataFrame(), None, True
    result.phases["writing"] = time.perf_counter() - start


class SeriesWriter:
    """The sweep's worker for a run folder (``sweep.open_runner(..., worker=SeriesWriter(out))``): each worker
    process runs its configuration and writes its time series and coordinates itself, in parallel with the
    others; the store (``SweepFolder``) then writes only result.json, which marks the configuration finished."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)

    def __call__(self, task: SweepTask) -> ConfigurationResult:
        result = run_configuration(task)
        write_series_files(self.out, result)
        return result


def write_result(out: Path, result: ConfigurationResult) -> None:
    """Store one configuration: the time series first (unless its worker did, ``SeriesWriter``), then
    result.json (its presence marks it finished), with each phase's time (``phase_time [s]``)."""
    folder = config_dir(out, result.key)
    if not result.series_stored:
        write_series_files(out, result)
    doc = {"key": result.key, "pattern": result.pattern, "values": [list(v) for v in result.values],
           "hash": result.hash, "status": result.status, "message": result.message,
           "metrics": {k: v if isinstance(v, str) else _json_safe(float(v)) for k, v in result.metrics.items()},
           "wall_time [s]": result.wall_time, "cpu_time [s]": result.cpu_time,
           "phase_time [s]": {k: result.phases[k] for k in PHASES if k in result.phases}}
    atomic_write_text(folder / RESULT_FILE, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def read_result(out: Path, task: SweepTask) -> ConfigurationResult | None:
    """The stored result of ``task`` if present, readable and computed from the same inputs (hash)."""
    path = config_dir(out, task.key) / RESULT_FILE
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if doc.get("hash") != task.hash:
        return None
    if doc.get("status") == "ok" and not (config_dir(out, task.key) / SERIES_FILE).is_file():
        return None
    metrics = {k: (math.nan if v is None else v if isinstance(v, str) else float(v))
               for k, v in doc.get("metrics", {}).items()}
    phases = doc.get("phase_time [s]")  # a folder written before phases were recorded has none
    return ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash,
                               doc.get("status") == "ok", str(doc.get("message", "")), metrics,
                               wall_time=float(doc.get("wall_time [s]", 0.0)),
                               cpu_time=float(doc.get("cpu_time [s]", 0.0)),
                               phases={k: float(v) for k, v in phases.items()} if isinstance(phases, dict) else {})


def all_stored_ok(out: Path, tasks: Sequence[SweepTask]) -> bool:
    """Whether every task's result is stored under ``out``, ok and from the same inputs (``read_result``)."""
    return all((r := read_result(out, t)) is not None and r.success for t in tasks)


def read_torque(out: Path, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(time [s], driving torque [N m]) of a stored configuration."""
    try:
        frame = pd.read_csv(config_dir(out, key) / SERIES_FILE, usecols=["time [s]", "driving_torque [N m]"])
    except (OSError, ValueError):
        return None
    return frame["time [s]"].to_numpy(), frame["driving_torque [N m]"].to_numpy()


def read_torques(out: Path, table: pd.DataFrame,
                 read: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """config -> (time, driving torque) of every successful configuration stored under ``out``; those in ``read``
    (``SweepFolder.torques``: read from the same files as they were stored) are not read again."""
    ok = table[table["status"] == "ok"]
    read = read or {}
    return {k: s for k in ok["config"] if (s := read.get(k) or read_torque(out, k)) is not None}


class SweepFolder:
    """A run folder as a sweep store (a ``fbl_cli.sweep.run.SweepStore``): configs/<key>/ per configuration.

    With ``keep_torques`` each successful configuration's torque series is read back from its file as it is
    stored (``torques``, for the torque figure: read while the workers compute, not after the last one)."""

    def __init__(self, out: Path, keep_torques: bool = False) -> None:
        self.out = Path(out)
        self.keep_torques = keep_torques
        self.torques: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def load(self, task: SweepTask) -> ConfigurationResult | None:
        return read_result(self.out, task)

    def save(self, result: ConfigurationResult) -> None:
        write_result(self.out, result)
        if self.keep_torques and result.success and (series := read_torque(self.out, result.key)) is not None:
            self.torques[result.key] = series


# ---------------------------------------------------------------- a folder reused by another definition

DEFINITION_FILE = "definition.json"
"""configs/definition.json: the definition whose configurations configs/ holds, written when a sweep starts (an
interrupted sweep has no manifest yet)."""


def mark_definition(out: Path, definition: SweepDefinition) -> None:
    """Record, before any configuration is stored, which definition the run folder's configs/ belong to."""
    (out / "configs").mkdir(parents=True, exist_ok=True)
    write_json({"definition": definition.describe()}, out / "configs" / DEFINITION_FILE)


def definition_clash(out: Path, definition: SweepDefinition) -> str | None:
    """Why ``out`` holds the results of another sweep definition (its manifest, or for an interrupted sweep its
    configs/definition.json, says so or cannot be read), or None."""
    path = out / "manifest.json"
    if not path.exists():
        path = out / "configs" / DEFINITION_FILE
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        old = doc["definition"]
        digest = old["hash"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return f"its {path.relative_to(out)} is unreadable ({' '.join(str(exc).split()) or type(exc).__name__})"
    if digest == definition.hash:
        return None
    try:
        axes = ", ".join(f"{p} ({len(v)} values)" for p, v in (old.get("axes") or {}).items()) or "no grid axes"
        what = f"{len(old.get('patterns') or [])} patterns, {axes}, settings {old.get('settings') or {}}; "
    except (AttributeError, TypeError):  # a manifest edited by hand: its hash is enough
        what = ""
    return (f"it holds the sweep of another definition ({what}definition {str(digest)[:10]}, this one "
            f"{definition.hash[:10]})")


def clear_sweep(out: Path) -> None:
    """Remove what a sweep wrote into ``out`` (configs/, summary.csv, manifest.json, its figures); nothing else."""

    shutil.rmtree(out / "configs", ignore_errors=True)
    for name in ("summary.csv", "manifest.json", *(f"{f}.{ext}" for f in FIGURES for ext in ("png", "svg"))):
        (out / name).unlink(missing_ok=True)


# ---------------------------------------------------------------- summary table

def _fmt(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "" if math.isnan(value) else FLOAT_FORMAT.format(float(value))
    if value is None:
        return ""
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def _rounded(value: float | str) -> float | str:
    """The value as summary.csv shows it (7 significant digits; text as it is)."""
    if isinstance(value, str):
        return value
    return float(FLOAT_FORMAT.format(value)) if math.isfinite(value) else value


def summary_table(results: Sequence[ConfigurationResult], weights: RankingWeights,
                  settings: Sequence[tuple[str, object]] = (),
                  columns: Sequence[str] | None = None) -> tuple[pd.DataFrame, Ranking]:
    """One row per configuration (sweep order): keys, axis values, --set values, status, metrics, score, rank, Pareto.

    ``columns``: the metric columns (``sweep.worker.summary_columns`` of the study; default the six-bar's)."""
    exact = results_frame(results, settings, columns=columns)  # ranked on the computed values; shown rounded
    ok = exact[exact["status"] == "ok"] if len(exact) else exact
    ranking = rank(ok, weights)
    table = results_frame(results, settings, _rounded, columns)
    ranked = ranking.to_frame()
    for col in ("score [-]", "rank [-]", "pareto [-]"):
        table[col] = ranked[col] if len(ranked) else np.nan
    table["rank [-]"] = table["rank [-]"].astype("Int64")
    table["pareto [-]"] = table["pareto [-]"].astype("boolean")
    cols = [c for c in table.columns if c != "message"] + ["message"]
    return table[cols], ranking


def summary_csv(table: pd.DataFrame) -> str:
    """The table as CSV text with fixed float formatting and '\\n' line ends."""
    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(table.columns))
    for row in table.itertuples(index=False):
        writer.writerow([_fmt(None if v is pd.NA else v) for v in row])
    return buf.getvalue()


def write_summary(table: pd.DataFrame, path: Path) -> Path:
    atomic_write_text(path, summary_csv(table))
    return path


def write_manifest(path: Path, result: SweepResult, study_hash: str, executor: str, jobs: int,
                   recommended: str | None, command: str = "", figure_inputs: str = "") -> Path:
    """manifest.json: provenance, the sweep's definition (patterns, axes, --set values), times, each configuration.

    ``wall_time [s]`` is this run's (a resumed sweep's is short); ``compute_time [s]`` sums every
    configuration's own wall time, whichever run computed it: what the results cost; ``phase_time [s]``
    sums each phase (``sweep.worker.PHASES``) over the configurations, as their result.json files record it.
    ``figure_inputs``: ``figure_inputs_hash`` of the figures in the folder (``FIGURE_INPUTS``).
    """
    definition = result.definition
    compute = sum(r.wall_time for r in result.results)
    doc = {"study": definition.study.name, "study_hash": study_hash, "definition": definition.describe(),
           **provenance(command, result.started, result.started + result.wall_time, compute),
           "executor": executor, "jobs": jobs, "recommended": recommended,
           "phase_time [s]": {k: round(v, 3) for k, v in phase_totals(result.results).items()},
           FIGURE_INPUTS: figure_inputs,
           "configurations": [{"key": r.key, "pattern": r.pattern, "values": [list(v) for v in r.values],
                               "hash": r.hash, "status": r.status, "message": r.message,
                               "computed_this_run": r.key in result.computed,
                               "wall_time [s]": round(r.wall_time, 3), "cpu_time [s]": round(r.cpu_time, 3),
                               "phase_time [s]": {k: round(v, 4) for k, v in r.phases.items()}}
                              for r in result.results]}
    return write_json(doc, path)


def phase_totals(results: Sequence[ConfigurationResult]) -> dict[str, float]:
    """Each phase's wall time [s] (``sweep.worker.PHASES``, in order) summed over the configurations that
    recorded it; the phases none ran left out."""
    return {k: sum(r.phases.get(k, 0.0) for r in results) for k in PHASES if any(k in r.phases for r in results)}


FIGURE_INPUTS = "figure_inputs [sha256]"
"""manifest.json's hash of what the folder's figures were drawn from (``figure_inputs_hash``)."""

FIGURE_SOURCES = ("sweep_plots", "sweep_heatmap", "sweep_pareto", "sweep_labels", "decimate", "files", "glyphs")
"""The modules (of ``fbl_cli.output``) whose code draws the sweep figures: part of their inputs."""


def figure_inputs_hash(table: pd.DataFrame, result: SweepResult, motor, svg: bool) -> str:
    """SHA-256 of everything the sweep figures show: the summary (metrics, scores, ranks), each configuration's
    key and input hash (its stored torque series), the motor's limits, the formats, and the code that draws them."""
    import hashlib
    import importlib.metadata
    import importlib.util

    from fbl_cli import __version__

    h = hashlib.sha256(summary_csv(table).encode())
    for r in result.results:
        h.update(f"{r.key} {r.hash} {r.status}\n".encode())
    h.update(json.dumps(motor.model_dump(mode="json") if motor is not None else None, sort_keys=True).encode())
    h.update(f"svg={svg} fbl={__version__} matplotlib={importlib.metadata.version('matplotlib')}".encode())
    for name in FIGURE_SOURCES:
        spec = importlib.util.find_spec(f"fbl_cli.output.{name}")
        if spec is not None and spec.origin:
            h.update(Path(spec.origin).read_bytes())
    return h.hexdigest()


def kept_figures(out: Path, table: pd.DataFrame, inputs: str, svg: bool) -> list[Path] | None:
    """The figures already in ``out`` when its manifest says they were drawn from ``inputs`` (a resumed sweep
    whose results did not change) and every one is there, in drawing order; else None (draw them)."""
    try:
        previous = json.loads((out / "manifest.json").read_text()).get(FIGURE_INPUTS)
    except (OSError, ValueError):
        return None
    if previous != inputs or not (table["status"] == "ok").any():
        return None
    paths = [out / f"{name}.{ext}" for name in FIGURES for ext in (("png", "svg") if svg else ("png",))]
    if not all(p.is_file() for p in paths):
        return None
    return paths


_WARMING: list = []  # the thread of ``load_figure_modules_early``, joined before the figures are drawn


def load_figure_modules_early() -> None:
    """Import the figure modules (matplotlib) and load the plot font and the mathtext parser
    (``sweep_plots.warm_up``) in a background thread while the workers compute, so that ``write_sweep`` draws at
    once; it joins the thread first (the figures are drawn in processes forked from this one, which must not
    fork mid-import). Call it once the workers run (the
    import holds the interpreter: begun earlier, it delays handing the configurations out); again, it does
    nothing."""
    import sys
    import threading

    if _WARMING or "fbl_cli.output.sweep_plots" in sys.modules:
        return

    def load() -> None:
        from fbl_cli.output.sweep_plots import warm_up

        warm_up()  # the font and the mathtext parser loaded once here, for every figure process forked later

    thread = threading.Thread(target=load, name="fbl-figure-modules", daemon=True)
    thread.start()
    _WARMING.append(thread)


def write_sweep(out: Path, result: SweepResult, study_hash: str, executor: str, jobs: int, command: str = "",
                svg: bool = False, torques: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
                ) -> tuple[pd.DataFrame, Ranking, list[Path]]:
    """summary.csv, the plots and manifest.json of a finished sweep; the table, ranking and files written.
    ``torques``: the series already read (``SweepFolder.torques``); the others are read from their files.

    The figures are drawn again only when what they show changed (``figure_inputs_hash`` against the
    manifest's; a resumed sweep keeps its figures); the manifest is written after them, so that it names
    figures that are there."""
    definition = result.definition
    study = definition.study
    table, ranking = summary_table(result.results, definition.weights, definition.settings, summary_columns(study))
    written = [write_summary(table, out / "summary.csv")]
    best = table.loc[ranking.best, "config"] if ranking.success else None
    motor = study.motor if study.links is not None else None  # a generic study has no motor (no limit drawn)
    inputs = figure_inputs_hash(table, result, motor, svg)
    figures = kept_figures(out, table, inputs, svg)
    while _WARMING:
        _WARMING.pop().join()
    if figures is None:
        from fbl_cli.output.sweep_plots import write_plots  # matplotlib only where figures are drawn: not in a worker

        figures = write_plots(out, table, ranking, motor, read_torques(out, table, torques), svg, jobs)
    written.append(write_manifest(out / "manifest.json", result, study_hash, executor, jobs, best, command, inputs))
    return table, ranking, written + figures


def written_list(out: Path, written: Sequence[Path]) -> str:
    """'summary.csv, manifest.json, configs/, torque, pareto (.png/.svg)': the files written, by name; no plot unnamed."""
    names, figures = [], []
    for path in written:
        if path.suffix in (".png", ".svg"):
            if path.stem not in figures:
                figures.append(path.stem)
        else:
            names.append(path.name)
    if (out / "configs").is_dir():
        names.insert(min(2, len(names)), "configs/")
    text = ", ".join(names + figures)
    kinds = "/".join(sorted({p.suffix for p in written if p.suffix in (".png", ".svg")}, reverse=False))
    return text + (f" ({kinds})" if figures else " (no plots: no configuration succeeded)")
