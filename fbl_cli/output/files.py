"""Writing results: atomic files (CSV, JSON, NPZ, figures), staged output folders published at once, folder checks.

Every file fbl writes goes through ``atomic_path``: a crash leaves the old file or the new one.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np
import pandas as pd

from fbl_cli.schema.load import PathLike


MIN_FREE_BYTES = 16e6
"""Free disk space an output folder needs before a command computes (a thesis run writes about 5 MB)."""


def output_folder_problem(folder: PathLike, need: float = MIN_FREE_BYTES) -> str | None:
    """Why results cannot be written into ``folder`` (created if missing), or None.

    Checked before computing: the folder or one of its parents is a file; the nearest existing
    parent refuses a new file (read-only, no permission: tried with an empty probe file,
    removed at once); its disk has less than ``need`` bytes free.
    """
    target = Path(folder)
    probe = target
    try:
        while not probe.exists():
            probe = probe.parent
    except OSError as exc:
        return f"cannot look at {probe}: {exc.strerror or exc}"
    if not probe.is_dir():
        return "is a file, not a folder" if probe == target else f"{probe} is a file, not a folder"
    try:
        fd, name = tempfile.mkstemp(dir=probe, prefix=".fbl-probe-")
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        return f"cannot write in {probe}: {exc.strerror or exc}"
    free = shutil.disk_usage(probe).free
    if free < need:
        return f"only {free / 1e6:.3g} MB free on the disk of {probe}; fbl needs {need / 1e6:.3g} MB to write its results"
    return None


_STAGED: list[tuple[Path, Path, list[Path]]] = []  # (staging folder, output folder, folders made for it)


def stage_folder(out: PathLike) -> Path:
    """A fresh folder inside ``out`` to write a command's results into; ``publish`` moves them into ``out``.

    Results land all together or not at all: after a write that fails part-way (a full disk)
    ``discard_staged`` removes the staging folder and the folders created for it, and the
    results of an earlier run stay as they were.
    """
    out = Path(out)
    created = [p for p in (out, *out.parents) if not p.exists()]
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=out, prefix=".fbl-writing-"))
    _STAGED.append((stage, out, created))
    return stage


def publish(stage: Path) -> None:
    """Move every file written in ``stage`` into its output folder (renames on one disk) and drop ``stage``."""
    entry = next(e for e in _STAGED if e[0] == stage)
    for item in sorted(stage.iterdir()):
        os.replace(item, entry[1] / item.name)
    stage.rmdir()
    _STAGED.remove(entry)


def discard_staged() -> Path | None:
    """Remove unpublished staging folders and the folders created for them; returns the last output folder."""
    out = None
    while _STAGED:
        stage, out, created = _STAGED.pop()
        shutil.rmtree(stage, ignore_errors=True)
        for folder in created:  # deepest first, and only while this run left it empty
            try:
                folder.rmdir()
            except OSError:
                break
    return out


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it over `path` on success, delete it on failure.

    The temporary name keeps the target's suffix so writers that infer the format from it work;
    the file is flushed to disk before the rename, so a crash leaves the old file or the new one.
    """
    target = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, 0o644)
        yield tmp
        with tmp.open("rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: PathLike, data: bytes) -> None:
    """Write bytes to `path` atomically (temporary file, fsync, rename)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write text to `path` atomically (temporary file, fsync, rename)."""
    atomic_write_bytes(path, text.encode(encoding))


def write_csv(frame: pd.DataFrame, path: Path) -> Path:
    """Tidy CSV, full float precision, written to a temporary file and renamed."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.10g")
    return path


def write_json(data: dict, path: Path) -> Path:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=float) + "\n")
    return path


def write_npz(arrays: dict[str, np.ndarray], path: Path) -> Path:
    """Arrays as a compressed .npz (e.g. a run's ``MotionHistory.to_arrays()``), atomically."""
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **arrays)
    return path


def save_figure(fig, path_stem: Path) -> list[Path]:
    """Save a figure as PNG and SVG next to each other."""
    out = []
    for ext in ("png", "svg"):
        path = path_stem.with_suffix(f".{ext}")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, dpi=130, bbox_inches="tight")
        out.append(path)
    _close(fig)
    return out


def _close(fig) -> None:
    import matplotlib.pyplot as plt  # only once a figure exists

    plt.close(fig)
