"""Writing results: atomic files (CSV, JSON, NPZ, figures), staged output folders published at once, folder checks.

Every file fbl writes goes through ``atomic_path``: a crash leaves the old file or the new one.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

if TYPE_CHECKING:  # annotations only: numpy and pandas load when a file is written
    import numpy as np
    import pandas as pd

PathLike = str | os.PathLike[str]  # as fbl_cli.schema.load's (not imported: the CLI's start-up needs this module)


class OutputError(Exception):
    """Results cannot be written where asked (bad input, exit 2); the message is one line naming the folder."""


class OutsideOutput(OutputError):
    """A write that would land outside the output folder of the running command (refused, nothing written)."""


class FolderBusy(OutputError):
    """Another fbl run holds the run folder's lock."""


_ROOTS: list[Path] = []  # resolved output folders of the running command: every write lands inside one


def inside(root: PathLike, path: PathLike) -> Path:
    """``path`` resolved (symbolic links and '..' followed), refused with OutsideOutput unless inside ``root``."""
    base, target = Path(root).resolve(), Path(path).resolve()
    if not target.is_relative_to(base):
        raise OutsideOutput(f"{path}: resolves to {target}, outside the output folder {base}; refused, "
                            "nothing was written there")
    return target


def _check_inside_roots(path: PathLike) -> None:
    """Refuse a write outside every active output folder (none active: any path, e.g. `fbl report --out`)."""
    if not _ROOTS:
        return
    target = Path(path).resolve()
    if not any(target.is_relative_to(root) for root in _ROOTS):
        inside(_ROOTS[-1], path)  # raises, naming the innermost output folder


@contextlib.contextmanager
def writing_into(root: PathLike) -> Iterator[Path]:
    """While inside, every atomic write must land inside ``root`` (or another active output folder)."""
    resolved = Path(root).resolve()
    _ROOTS.append(resolved)
    try:
        yield Path(root)
    finally:
        _ROOTS.remove(resolved)


LOCK_FILE = ".fbl-lock"
"""The lock file of a run folder, held (flock, exclusive) for the life of the run; removed when it ends."""


def _lock_holder(fd: int) -> str:
    try:
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
    except OSError:
        text = ""
    pid, _, command = text.partition("\n")
    if not pid:
        return "an fbl run that has not recorded its pid yet"
    return f"pid {pid}" + (f": {command}" if command else "")


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:  # deepest first, and only while left empty
        try:
            folder.rmdir()
        except OSError:
            break


@contextlib.contextmanager
def run_lock(folder: PathLike, command: str = "") -> Iterator[Path]:
    """Hold ``folder``'s lock for the life of a run (created if missing), refusing (FolderBusy) if another run holds it.

    The lock is an exclusive ``flock`` on ``folder/.fbl-lock``, which records the holder's pid and
    command; the kernel drops it however the holder ends (kill -9 included). While held, every
    atomic write must land inside ``folder``. On the way out the lock file is removed, and the
    folders made for it if the run left them empty.
    """
    folder = Path(folder)
    created = [p for p in (folder, *folder.parents) if not p.exists()]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_FILE
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _lock_holder(fd)
            os.close(fd)
            raise FolderBusy(f"{folder}: another fbl run is writing into this folder ({holder}); wait for it to "
                             "end, or write elsewhere (-o)") from None
        try:  # the holder may have removed the file between our open and our lock: lock the new one
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n{command}\n".encode("utf-8"), 0)
        with writing_into(folder):
            yield folder
    finally:
        _discard_inside(folder)  # a failed run's unpublished results go before the lock does
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)  # releases the lock
        _remove_empty(created)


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
    _ROOTS.append(stage.resolve())  # until published: the command writes into the stage only
    return stage


def publish(stage: Path) -> None:
    """Move every file written in ``stage`` into its output folder (renames on one disk) and drop ``stage``."""
    entry = next(e for e in _STAGED if e[0] == stage)
    for item in sorted(stage.iterdir()):
        os.replace(item, inside(entry[1], entry[1] / item.name))
    stage.rmdir()
    _STAGED.remove(entry)
    _ROOTS.remove(stage.resolve())


_DISCARDED: list[Path] = []  # output folders whose staged results a lock's release removed (for discard_staged)


def _discard_inside(folder: Path) -> None:
    for entry in [e for e in _STAGED if e[1] == folder]:
        _DISCARDED.append(entry[1])
        _STAGED.remove(entry)
        with contextlib.suppress(ValueError):
            _ROOTS.remove(entry[0].resolve())
        shutil.rmtree(entry[0], ignore_errors=True)


def discard_staged() -> Path | None:
    """Remove unpublished staging folders and the folders created for them; returns the last output folder."""
    out = _DISCARDED[-1] if _DISCARDED else None
    _DISCARDED.clear()
    while _STAGED:
        stage, out, created = _STAGED.pop()
        with contextlib.suppress(ValueError):
            _ROOTS.remove(stage.resolve())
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
    _check_inside_roots(target)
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


CSV_FLOAT = "%.10g"


def write_csv(frame: pd.DataFrame, path: Path) -> Path:
    """Tidy CSV, full float precision, written to a temporary file and renamed."""
    text = numeric_csv_text(frame)
    with atomic_path(path) as tmp:
        if text is None:
            frame.to_csv(tmp, index=False, float_format=CSV_FLOAT)
        else:
            Path(tmp).write_text(text, encoding="utf-8")
    return path


def numeric_csv_text(frame: pd.DataFrame) -> str | None:
    """The CSV text ``frame.to_csv(index=False, float_format=CSV_FLOAT)`` writes, formatted row by row (~3x
    faster), for a frame of finite float64 and int64 columns only (a time series); None for any other. All float64
    in a process that has numba loaded (a command that integrates): by ``csv_format.numbers_csv`` (~5x faster
    again, its first call ~40 ms: thesis FFR-RR 2,859 x 47 values 110 -> 40 ms, the same bytes)."""
    import csv
    import io

    import numpy as np

    if frame.empty or frame.columns.nlevels != 1 or not frame.columns.is_unique:
        return None
    formats = []
    for dtype in frame.dtypes:
        if dtype == np.float64:
            formats.append(CSV_FLOAT)
        elif dtype == np.int64:
            formats.append("%d")
        else:
            return None
    floats = frame.select_dtypes(np.float64).to_numpy()
    if floats.size and not np.isfinite(floats).all():  # pandas' empty field for nan: left to pandas
        return None
    head = io.StringIO()
    csv.writer(head, lineterminator=os.linesep).writerow([str(c) for c in frame.columns])
    if "numba" in sys.modules and os.linesep == "\n" and all(f == CSV_FLOAT for f in formats):
        from fbl_cli.output.csv_format import numbers_csv

        return head.getvalue() + numbers_csv(floats).decode("ascii")
    row = ",".join(formats)
    columns = [frame[c].tolist() for c in frame.columns]
    return head.getvalue() + "".join(row % r + os.linesep for r in zip(*columns))


def write_json(data: dict, path: Path) -> Path:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=float) + "\n")
    return path


def write_npz(arrays: dict[str, np.ndarray], path: Path, compressed: bool = True) -> Path:
    """Arrays as a .npz (e.g. a run's ``MotionHistory.to_arrays()``), atomically; deflated with ``compressed``,
    else stored (the same arrays: a run's float32 coordinates deflate to ~0.64 of their size at ~25 ms a file,
    where storing them takes ~1.5 ms)."""
    with atomic_path(path) as tmp:
        import numpy as np

        (np.savez_compressed if compressed else np.savez)(tmp, **arrays)
    return path


FIGURE_DPI = 130  # the dots per inch every figure is written at


def save_figure(fig, path_stem: Path, svg: bool = False) -> list[Path]:
    """Save a figure as PNG, and with ``svg`` as SVG beside it (about as long again to write: on request)."""
    from fbl_cli.output.glyphs import make_drawable  # matplotlib: only once a figure exists

    make_drawable(fig)
    # a figure its layout engine (constrained) fits to the canvas is laid out once and written as laid out (savefig
    # would draw it once more to lay it out, and a tight bounding box measure it again); one without is cropped
    bbox = None if lay_out(fig) else "tight"
    out = []
    for ext in ("png", "svg") if svg else ("png",):
        path = path_stem.with_suffix(f".{ext}")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, dpi=FIGURE_DPI, bbox_inches=bbox)
        out.append(path)
    _close(fig)
    return out


def keep_layout(fig) -> None:
    """Mark ``fig`` as laid out by hand (fixed margins that fit its canvas): ``save_figure`` then writes it as it is,
    drawn once, without measuring a tight bounding box (a layout engine that does nothing)."""
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    fig.set_layout_engine(PlaceHolderLayoutEngine(adjust_compatible=True, colorbar_gridspec=True))


def lay_out(fig) -> bool:
    """Lay ``fig`` out now by its layout engine, without drawing it, and keep that layout (nothing added later
    moves the axes); False if it has no layout engine."""
    engine = fig.get_layout_engine()
    if engine is None:
        return False
    engine.execute(fig)
    fig.set_layout_engine(None)
    return True


def _close(fig) -> None:
    import matplotlib.pyplot as plt  # only once a figure exists

    plt.close(fig)
