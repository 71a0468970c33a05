"""Run records: written whole or not at all, never lost to another writer or a killed one,
durable once written, and a root that cannot take them refused before a cycle moves."""

from __future__ import annotations

import fcntl
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from engine.cli.main import main
from engine.dpc import records
from engine.dpc.records import AXES, check_record_root, clean_leftovers, read_run, write_run
from engine.errors import InputError

RUN = {"robot": "lrmate200ic", "mode": "dpm", "algorithm": "paper", "seed": 3, "converged": True}
STAMP = "20240102-030405"
NAME = f"{STAMP}-lrmate200ic-dpm-paper-s3"
PROJECT = Path(__file__).resolve().parents[1]
WAIT_S = 30.0  # a safety net against a hang, never a timing


def _series(n: int = 5) -> dict[str, np.ndarray]:
    t = np.arange(n) / 29.0
    e = np.outer(np.linspace(1, 0, n), [1e-3, 2e-3, -1e-3, 0.01, 0.0, -0.02])
    return {"t": t, "error": e, "truth": e * 0.9}


@pytest.fixture
def same_second(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every write in the same second: the names of two runs of one setting are the same."""
    monkeypatch.setattr(records, "time", SimpleNamespace(strftime=lambda fmt: STAMP))


def _names(root: Path) -> list[str]:
    return sorted(p.name for p in root.iterdir())


def test_written_and_read_back(tmp_path: Path) -> None:
    folder = write_run(tmp_path, RUN, _series())
    assert folder.name.endswith("-lrmate200ic-dpm-paper-s3")
    run, cols = read_run(folder)
    assert run == RUN
    np.testing.assert_allclose(cols["error_y_mm"], np.linspace(1, 0, 5) * 2.0)
    np.testing.assert_allclose(
        cols["truth_r_deg"], np.linspace(1, 0, 5) * 0.9 * np.degrees(-0.02), atol=1e-6
    )
    assert list(tmp_path.iterdir()) == [folder]  # nothing else left behind
    umask = os.umask(0o022)
    os.umask(umask)
    assert folder.stat().st_mode & 0o777 == 0o777 & ~umask  # readable as any folder made here


def test_a_crash_while_writing_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    def crash(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(records.os, "rename", crash)
    with pytest.raises(OSError, match="disk full"):
        write_run(tmp_path, RUN, _series())
    assert list(tmp_path.iterdir()) == []


def test_two_runs_in_one_second_do_not_collide(tmp_path: Path, same_second: None) -> None:
    a = write_run(tmp_path, RUN, _series())
    b = write_run(tmp_path, RUN, _series())
    assert (a.name, b.name) == (NAME, f"{NAME}-2")
    assert read_run(a)[0] == read_run(b)[0] == RUN


def test_a_name_taken_by_something_else_is_skipped(tmp_path: Path, same_second: None) -> None:
    (tmp_path / NAME).mkdir()  # an empty folder: renaming onto it would replace it
    (tmp_path / f"{NAME}-2").write_text("a file\n")
    folder = write_run(tmp_path, RUN, _series())
    assert folder.name == f"{NAME}-3"
    assert not any((tmp_path / NAME).iterdir())
    assert (tmp_path / f"{NAME}-2").read_text() == "a file\n"


def test_bad_series_refused_before_writing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="6 columns"):
        write_run(tmp_path, RUN, {"t": np.zeros(3), "error": np.zeros((3, 2))})
    assert not any(tmp_path.iterdir())


KILLED_WRITE = """
import os, signal, sys
import numpy as np
from engine.dpc import records
records.os.rename = lambda src, dst: os.kill(os.getpid(), signal.SIGKILL)
t = np.arange(3) / 29.0
run = {"robot": "m20ia", "mode": "pr", "algorithm": "paper", "seed": 1}
records.write_run(sys.argv[1], run, {"t": t, "error": np.zeros((3, 6))})
"""


def test_a_killed_write_is_removed_at_the_next_write(tmp_path: Path) -> None:
    # A writer killed just before its rename: its files are written, its folder is hidden.
    done = subprocess.run(
        [sys.executable, "-c", KILLED_WRITE, str(tmp_path)], cwd=PROJECT, capture_output=True
    )
    assert done.returncode == -signal.SIGKILL, done.stderr
    (killed,) = tmp_path.iterdir()
    assert killed.name.startswith(".writing-") and (killed / "run.json").is_file()
    # One left as an older writer would, by hand: a folder and a partial file, no lock held.
    (tmp_path / ".writing-by-hand").mkdir()
    (tmp_path / ".writing-by-hand" / "series.csv").write_text("t_s,err")
    folder = write_run(tmp_path, RUN, _series())
    assert list(tmp_path.iterdir()) == [folder]


def test_a_live_writers_folder_is_left_alone(tmp_path: Path, monkeypatch) -> None:
    # Writer A stops inside its first fsync; B writes meanwhile (and cleans up leftovers).
    fsync = os.fsync
    a_writing, a_go = threading.Event(), threading.Event()

    def paused_fsync(fd: int) -> None:
        if threading.current_thread().name == "A" and not a_writing.is_set():
            a_writing.set()
            assert a_go.wait(WAIT_S)
        fsync(fd)

    monkeypatch.setattr(records.os, "fsync", paused_fsync)
    a_run = RUN | {"writer": "A"}
    out: list[Path] = []
    a = threading.Thread(target=lambda: out.append(write_run(tmp_path, a_run, _series())), name="A")
    a.start()
    assert a_writing.wait(WAIT_S)
    (a_temp,) = tmp_path.iterdir()
    b = write_run(tmp_path, RUN, _series())
    assert a_temp.is_dir(), "B removed the folder of a writer that is alive"
    a_go.set()
    a.join(WAIT_S)
    assert sorted(tmp_path.iterdir()) == sorted([out[0], b])
    assert read_run(out[0])[0] == a_run and read_run(b)[0] == RUN


def test_a_leftover_that_cannot_be_removed_is_reported(tmp_path: Path, monkeypatch, caplog):
    stuck = tmp_path / ".writing-stuck"
    stuck.mkdir()
    rmtree = records.shutil.rmtree

    def refuse(path: str | Path, *args: object, **kwargs: object) -> None:
        if Path(path) == stuck:
            raise PermissionError(13, "Permission denied", str(path))
        rmtree(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(records.shutil, "rmtree", refuse)
    folder = write_run(tmp_path, RUN, _series())  # the run is still written
    assert read_run(folder)[0] == RUN
    assert str(stuck) in caplog.text and "Permission denied" in caplog.text
    ((path, error),) = clean_leftovers(tmp_path)
    assert path == stuck and isinstance(error, PermissionError)


def _rename_together(barrier: Any) -> Callable[[str | Path, str | Path], None]:
    """os.rename that waits, on each writer's first rename, until every writer is there."""
    rename, first = os.rename, threading.local()

    def together(src: str | Path, dst: str | Path) -> None:
        if not getattr(first, "done", False):
            first.done = True
            barrier.wait(WAIT_S)
        rename(src, dst)

    return together


def test_two_threads_writing_one_name_at_once_keep_both(tmp_path, same_second, monkeypatch):
    monkeypatch.setattr(records.os, "rename", _rename_together(threading.Barrier(2)))
    runs = [RUN | {"writer": i} for i in range(2)]
    out: dict[int, Path] = {}
    threads = [
        threading.Thread(
            target=lambda i=i: out.update({i: write_run(tmp_path, runs[i], _series())})
        )
        for i in range(2)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(WAIT_S)
    assert sorted(p.name for p in out.values()) == [NAME, f"{NAME}-2"]
    assert [read_run(out[i])[0] for i in range(2)] == runs
    assert _names(tmp_path) == [NAME, f"{NAME}-2"]


def _write_in_child(root: str, barrier: object, writer: int) -> None:
    records.time = SimpleNamespace(strftime=lambda fmt: STAMP)  # type: ignore[assignment]
    records.os.rename = _rename_together(barrier)
    write_run(root, RUN | {"writer": writer}, _series())


def test_two_processes_writing_one_name_at_once_keep_both(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_write_in_child, args=(str(tmp_path), barrier, i)) for i in (0, 1)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(WAIT_S)
    assert [p.exitcode for p in procs] == [0, 0]
    assert _names(tmp_path) == [NAME, f"{NAME}-2"]
    writers = sorted(read_run(tmp_path / n)[0]["writer"] for n in _names(tmp_path))
    assert writers == [0, 1]


def test_every_file_then_the_folder_fsynced_before_the_rename_then_the_root(
    tmp_path: Path, monkeypatch
) -> None:
    events: list[object] = []
    fsync, rename = os.fsync, os.rename

    def recorded_fsync(fd: int) -> None:
        st = os.fstat(fd)
        events.append((st.st_dev, st.st_ino))
        fsync(fd)

    def recorded_rename(src: str | Path, dst: str | Path) -> None:
        events.append("rename")
        rename(src, dst)

    monkeypatch.setattr(records.os, "fsync", recorded_fsync)
    monkeypatch.setattr(records.os, "rename", recorded_rename)
    folder = write_run(tmp_path, RUN, _series())

    def inode(p: Path) -> tuple[int, int]:
        st = p.stat()
        return st.st_dev, st.st_ino

    files = [inode(folder / "run.json"), inode(folder / "series.csv")]
    assert events == [*files, inode(folder), "rename", inode(tmp_path)]


def test_check_record_root_creates_a_missing_root_and_leaves_nothing(tmp_path: Path) -> None:
    root = tmp_path / "a" / "runs"
    assert check_record_root(root) == root
    assert root.is_dir() and list(root.iterdir()) == []


@pytest.mark.parametrize(
    ("where", "why"), [("file", "is a file, not a folder"), ("file/runs", "cannot be created")]
)
def test_check_record_root_refuses_a_file(tmp_path: Path, where: str, why: str) -> None:
    (tmp_path / "file").write_text("x\n")
    with pytest.raises(InputError, match=why) as exc:
        check_record_root(tmp_path / where)
    assert str(tmp_path / where) in str(exc.value)


def test_check_record_root_refuses_a_folder_it_cannot_write(tmp_path: Path, monkeypatch) -> None:
    mkdir = os.mkdir

    def read_only(path: str | Path, *args: object, **kwargs: object) -> None:
        if Path(path).parent == tmp_path:
            raise PermissionError(13, "Permission denied", str(path))
        mkdir(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(records.os, "mkdir", read_only)
    with pytest.raises(InputError, match="is not writable \\(Permission denied\\)") as exc:
        check_record_root(tmp_path)
    assert str(tmp_path) in str(exc.value)


@pytest.mark.skipif(os.geteuid() == 0, reason="permissions do not bind the superuser")
def test_check_record_root_refuses_a_read_only_folder(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    root.mkdir(mode=0o500)
    try:
        with pytest.raises(InputError, match="is not writable"):
            check_record_root(root)
    finally:
        root.chmod(0o700)


def test_dpc_run_refuses_a_file_as_record_before_the_cycle(tmp_path, monkeypatch, capsys) -> None:
    import engine.sim.experiment

    cycles: list[object] = []
    monkeypatch.setattr(engine.sim.experiment, "run_experiment", lambda *a, **k: cycles.append(a))
    file = tmp_path / "runs.txt"
    file.write_text("not a folder\n")
    assert main(["run", "--json", "--record", str(file)]) == 2
    out, err = capsys.readouterr()
    assert cycles == [] and out == ""
    assert f"record folder '{file}' is a file" in err and "Traceback" not in err
    assert file.read_text() == "not a folder\n"


@pytest.mark.parametrize("as_json", [True, False])
def test_dpc_run_prints_its_result_when_the_record_fails(tmp_path, monkeypatch, capsys, as_json):
    root = tmp_path / "runs"
    check = records.check_record_root

    def then_replaced_by_a_file(path: str | Path) -> Path:
        checked = check(path)
        checked.rmdir()  # after the check, before the write: the write must fail
        checked.write_text("in the way\n")
        return checked

    monkeypatch.setattr(records, "check_record_root", then_replaced_by_a_file)
    args = ["run", "--mode", "pr", "--seed", "3", "--record", str(root)]
    assert main([*args, "--json"] if as_json else args) == 1
    out, err = capsys.readouterr()
    if as_json:
        result = json.loads(out)
        assert result["converged"] is True and len(result["final_error_true"]) == 6
        assert "run_folder" not in result and "File exists" in result["record_error"]
    else:
        assert "converged: True" in out and "record_error" in out
    assert f"dpc: warning: run not recorded under {root}" in err and "Traceback" not in err
    assert root.read_text() == "in the way\n"


def test_a_lock_held_by_this_process_also_counts_as_live(tmp_path: Path) -> None:
    # flock binds open descriptions, not processes: a thread's writer is seen alive too.
    live = tmp_path / ".writing-live"
    live.mkdir()
    fd = os.open(live, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        assert clean_leftovers(tmp_path) == [] and live.is_dir()
    finally:
        os.close(fd)
    assert clean_leftovers(tmp_path) == [] and not live.exists()


def test_a_run_that_ended_before_its_first_estimate_is_written(tmp_path: Path) -> None:
    # A cycle ended by a stale stream before any estimate: no rows, still a record.
    series = {"t": np.zeros(0), "error": np.zeros((0, 6)), "truth": np.array([])}
    folder = write_run(
        tmp_path, {"robot": "r", "mode": "dpm", "algorithm": "best", "seed": 1}, series
    )
    text = (folder / "series.csv").read_text()
    assert text.splitlines() == [
        "t_s," + ",".join(f"error_{a}" for a in AXES) + "," + ",".join(f"truth_{a}" for a in AXES)
    ]
