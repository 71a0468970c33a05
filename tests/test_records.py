"""Run records: written whole or not at all, and read back as written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.dpc import records
from engine.dpc.records import read_run, write_run

RUN = {"robot": "lrmate200ic", "mode": "dpm", "algorithm": "paper", "seed": 3, "converged": True}


def _series(n: int = 5) -> dict[str, np.ndarray]:
    t = np.arange(n) / 29.0
    e = np.outer(np.linspace(1, 0, n), [1e-3, 2e-3, -1e-3, 0.01, 0.0, -0.02])
    return {"t": t, "error": e, "truth": e * 0.9}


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


def test_a_crash_while_writing_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    def crash(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(records.os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        write_run(tmp_path, RUN, _series())
    assert list(tmp_path.iterdir()) == []


def test_two_runs_in_one_second_do_not_collide(tmp_path: Path) -> None:
    a = write_run(tmp_path, RUN, _series())
    b = write_run(tmp_path, RUN, _series())
    assert a != b and a.exists() and b.exists()


def test_bad_series_refused_before_writing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="6 columns"):
        write_run(tmp_path, RUN, {"t": np.zeros(3), "error": np.zeros((3, 2))})
    assert not any(tmp_path.iterdir())
