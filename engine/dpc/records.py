"""Run records: every cycle's parameters and time series in a folder of its own, written so
that a crash never leaves a half-written run, two writers never lose one, and a killed write
leaves nothing that stays.

A run's folder is assembled under a hidden temporary name (``.writing-<random>``) in the root,
every file fsynced, then the folder fsynced, renamed into place in one step and the root
fsynced: a reader finds the whole run or none of it, and a run whose write returned survives a
power cut.

The writer holds an exclusive ``flock`` on its temporary folder from creating it until after
the rename. The kernel drops that lock when the writer's process ends, however it ends, so a
``.writing-*`` folder whose lock can be taken is a leftover of a killed write: the next write
removes it (or, if it cannot, logs a warning naming it), and never touches the folder of a
writer that is still alive, thread or process.

The final name is claimed by ``os.rename`` onto a name that does not exist yet; a name taken by
another writer in the meantime (``EEXIST``/``ENOTEMPTY``) sends the run to the next suffix
(``-2``, ``-3``, …). Only an *empty* folder created by someone else at that very name, between
the check and the rename, could be replaced (POSIX renames a folder over an empty one); no run
is ever lost that way, since a run's folder always holds its files.

Layout of ``<root>/<YYYYmmdd-HHMMSS>-<robot>-<mode>-<algorithm>-s<seed>[-k]/``:

- ``run.json``: the parameters and the result (one JSON object);
- ``series.csv``: one row per estimate: ``t_s`` then the named columns (mm and degrees).
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import json
import logging
import os
import secrets
import shutil
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from engine.errors import InputError

AXES = ("x_mm", "y_mm", "z_mm", "w_deg", "p_deg", "r_deg")
TO_MM_DEG = np.array([1e3] * 3 + [180 / np.pi] * 3)
TEMP_PREFIX = ".writing-"  # a folder being written, or a killed write's leftover
MAX_NAMES = 1000  # suffixes tried for one run's name before giving up
TAKEN = (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR)  # rename's "that name is taken"

log = logging.getLogger(__name__)


def _columns(series: dict[str, NDArray[np.float64]]) -> tuple[list[str], NDArray[np.float64]]:
    t = np.asarray(series["t"], dtype=np.float64)
    names, cols = ["t_s"], [t[:, None]]
    for key, values in series.items():
        if key == "t":
            continue
        v = np.asarray(values, dtype=np.float64)
        if v.size or len(t):  # a cycle that ended before its first estimate has no rows
            v = v.reshape(len(t), -1)
        else:
            v = v.reshape(0, 6)
        if v.shape[1] != 6:
            raise InputError(f"series {key!r} must have 6 columns, got {v.shape[1]}")
        names += [f"{key}_{a}" for a in AXES]
        cols.append(v * TO_MM_DEG)
    return names, np.hstack(cols)


def run_files(run: dict, series: dict[str, NDArray[np.float64]]) -> dict[str, str]:
    """A run's files by name: ``run.json`` (``run``) and ``series.csv`` (``series`` in mm and
    degrees, one column per axis) — what `write_run` writes and an HMI offers to download."""
    names, table = _columns(series)
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    writer.writerows(np.round(table, 6).tolist())
    return {"run.json": json.dumps(run, indent=2) + "\n", "series.csv": out.getvalue()}


def check_record_root(root: str | Path) -> Path:
    """The root of the run records, created if needed and proven writable; call it before a
    cycle starts so that a root that cannot take the run is refused before anything moves.

    Raises:
        InputError: ``root`` is a file, cannot be created, or is not writable; the message
            names the path and why.
    """
    root = Path(root)
    allowed = "allowed: a writable folder, or a path where one can be created"
    if root.exists() and not root.is_dir():
        raise InputError(f"record folder '{root}' is a file, not a folder; {allowed}")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(
            f"record folder '{root}' cannot be created ({e.strerror}); {allowed}"
        ) from e
    try:  # what a write does first; a probe killed here is a leftover the next write removes
        os.rmdir(_new_temp(root))
    except OSError as e:
        raise InputError(f"record folder '{root}' is not writable ({e.strerror}); {allowed}") from e
    return root


def clean_leftovers(root: str | Path) -> list[tuple[Path, OSError]]:
    """Remove the temporary folders of killed writes under ``root`` (``.writing-*`` that no
    live writer holds); a live writer's folder is left alone. Returns the leftovers that could
    not be removed, with why, each also logged as a warning."""
    kept: list[tuple[Path, OSError]] = []
    for path in sorted(Path(root).glob(TEMP_PREFIX + "*")):
        try:
            _remove_if_dead(path)
        except OSError as e:
            kept.append((path, e))
            log.warning("run records: %s, left by a killed write, cannot be removed: %s", path, e)
    return kept


def _remove_if_dead(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except (FileNotFoundError, NotADirectoryError):
        return  # renamed into place or removed meanwhile, or not a writer's folder
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return  # a live writer holds it
        if _still_at(path, fd):  # not renamed into place before the lock was taken
            shutil.rmtree(path)
    finally:
        os.close(fd)


def _still_at(path: Path, fd: int) -> bool:
    """Whether ``path`` is still the folder open as ``fd``."""
    try:
        return os.path.samestat(os.stat(path), os.fstat(fd))
    except FileNotFoundError:
        return False


def _new_temp(root: Path) -> Path:
    """A new, empty temporary folder under ``root`` (mode as the umask allows)."""
    while True:
        tmp = root / f"{TEMP_PREFIX}{secrets.token_hex(8)}"
        try:
            os.mkdir(tmp)
            return tmp
        except FileExistsError:
            continue


def _locked_temp(root: Path) -> tuple[Path, int]:
    """A new temporary folder and an open descriptor of it holding its exclusive lock."""
    while True:
        tmp = _new_temp(root)
        fd = os.open(tmp, os.O_RDONLY | os.O_DIRECTORY)
        fcntl.flock(fd, fcntl.LOCK_EX)  # a cleaner holds it only while it removes the folder
        if _still_at(tmp, fd):
            return tmp, fd
        os.close(fd)  # taken for a leftover before it was locked: start again


def _write_synced(path: Path, text: str) -> None:
    with open(path, "x", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _claim(tmp: Path, root: Path, name: str) -> Path:
    """Rename ``tmp`` to ``root/name``, or the first ``name-k`` no one has taken."""
    for k in range(1, MAX_NAMES + 1):
        final = root / (name if k == 1 else f"{name}-{k}")
        if os.path.lexists(final):
            continue
        try:
            os.rename(tmp, final)
            return final
        except OSError as e:
            if e.errno not in TAKEN:
                raise
    raise FileExistsError(
        errno.EEXIST, f"run folders {name} to {name}-{MAX_NAMES} all exist", str(root / name)
    )


def write_run(root: str | Path, run: dict, series: dict[str, NDArray[np.float64]]) -> Path:
    """Write one run's folder atomically and durably; returns its path.

    Leftovers of killed writes under ``root`` are removed first (`clean_leftovers`).

    Args:
        root: Directory of the runs (created if needed; `check_record_root` refuses a bad one
            before a cycle).
        run: Parameters and result, JSON-serialisable (``robot``, ``mode``, ``algorithm``,
            ``seed`` name the folder).
        series: ``t`` [s] and arrays (N, 6) in SI: metres and radians.

    Raises:
        InputError: ``series`` malformed (nothing written).
        OSError: The folder could not be written (nothing left behind).
    """
    root = Path(root)
    files = run_files(run, series)
    root.mkdir(parents=True, exist_ok=True)
    clean_leftovers(root)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"{stamp}-{run.get('robot')}-{run.get('mode')}-{run.get('algorithm')}-s{run.get('seed')}"
    tmp, fd = _locked_temp(root)
    try:
        for file, text in files.items():
            _write_synced(tmp / file, text)
        os.fsync(fd)  # the folder's entries, before it is renamed into place
        final = _claim(tmp, root, name)
        _fsync_dir(root)  # the rename itself
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        os.close(fd)  # the lock goes with it
    return final


def read_run(folder: str | Path) -> tuple[dict, dict[str, NDArray[np.float64]]]:
    """Read a run folder back: its parameters and its columns (as written: mm, degrees)."""
    folder = Path(folder)
    run = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    with (folder / "series.csv").open(encoding="utf-8") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
    return run, {name: data[:, i] for i, name in enumerate(rows[0])}
