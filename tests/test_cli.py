"""The ``dpc`` command line: JSON on stdout, errors on stderr with status 2."""

from __future__ import annotations

import json

import pytest

from engine.cli.main import main


def test_reproduce_noise_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "noise", "--json", "--repeats", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["item"] == "noise" and len(out["rows"]) == 6


def test_reproduce_noise_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "noise", "--repeats", "2"]) == 0
    assert "peak-to-peak" in capsys.readouterr().out


def test_bench_sim_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "sim", "--json", "--seconds", "1", "--repeats", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["realtime_factor"] > 0 and out["frames"] >= 28


def test_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "noise", "--repeats", "0"]) == 2
    assert "repeats" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "noise", "--robot", "kuka"])
    assert exc.value.code == 2
