"""A sweep run folder's per-configuration layout, without the modules that write it (no numpy, no pandas):
`fbl sweep` asks whether everything is already stored before it loads anything heavy."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

RESULT_FILE = "result.json"
SERIES_FILE = "timeseries.csv"
HISTORY_FILE = "coordinates.npz"  # fbl_cli.dynamics.history.MotionHistory: for `fbl animate`


def config_dir(out: Path, key: str) -> Path:
    return out / "configs" / key


def all_stored(out: Path, keys: Iterable[str]) -> bool:
    """Whether every configuration of ``keys`` has a result.json under ``out`` (finished, ok or failed)."""
    return all((config_dir(out, key) / RESULT_FILE).is_file() for key in keys)


def nothing_stored(out: Path | None, results: Path = Path("results")) -> bool:
    """Whether no configuration can be stored where a sweep into ``out`` would look, known before the study is
    read: ``out`` has no configs/, or (``out`` None: a default folder ``results/<study>/sweep-<hash>``) no
    sweep folder under ``results`` has one. False when one may be there (then the study decides)."""
    if out is not None:
        return not (out / "configs").exists()
    return not any(results.glob("*/sweep-*/configs"))
