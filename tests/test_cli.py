"""The ``dpc`` command line: JSON on stdout, errors on stderr with status 2."""

from __future__ import annotations

import json

import pytest

from engine.cli.main import main
from engine.dpc.rest_estimate import CONFIDENCE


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


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["reproduce", "noise", "--repeats", "0"], "--repeats: 0 out of range"),
        (["reproduce", "noise", "--robot", "kuka"], "neither a known cell"),
        (["bench", "sim", "--seconds", "nan"], "--seconds: nan out of range"),
        (["bench", "sim", "--seconds", "inf"], "--seconds: inf out of range"),
    ],
)
def test_bad_arguments(args: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_bad_cell_file_is_an_error_not_a_traceback(tmp_path, capsys) -> None:
    bad = tmp_path / "cell.toml"
    bad.write_text("name = 'x'\n")
    assert main(["reproduce", "noise", "--robot", str(bad), "--repeats", "1"]) == 2
    assert "cell.toml: field 'robot' is missing" in capsys.readouterr().err


def test_run_json(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--mode", "pr", "--seed", "3", "--json", "--record", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "converged",
        "reason",
        "time_to_tolerance_s",
        "corrections",
        "final_error_measured",
        "final_error_true",
        "robot",
        "mode",
        "algorithm",
        "seed",
    ):
        assert key in out
    assert out["mode"] == "pr" and out["seed"] == 3 and len(out["final_error_true"]) == 6
    folder = out["run_folder"]
    assert folder.startswith(str(tmp_path))
    from engine.dpc.records import read_run

    run, cols = read_run(folder)
    assert run["seed"] == 3 and {"t_s", "error_x_mm", "truth_x_mm", "pose_z_mm"} <= set(cols)
    # The record keeps what produced it: the cycle's settings (the cell file's preset) and
    # how long the pose was taught.
    # The default algorithm is the project's: no gains recorded as if it used them.
    assert out["algorithm"] == "best"
    assert run["settings"]["mode"] == "pr" and run["settings"]["filter"] == "stepwise"
    assert run["settings"]["tolerance_mm"] == pytest.approx(0.05)
    assert run["settings"]["pr_speed_mm_s"] == pytest.approx(100.0)  # [dpc.best] of the cell
    assert "kp" not in run["settings"] and run["settings"]["gains"].startswith("none")
    assert run["teach_frames"] == 300
    # What the verdict rests on, and where the robot was left.
    basis = f"|error| + {CONFIDENCE:g}σ"
    assert out["verdict_basis"].startswith(basis) and len(out["verdict_bound"]) == 6
    assert out["safe_state"] == "at rest" and out["cause"] is None


@pytest.mark.parametrize("bad", ["1,2,3", "1,2,3,4,5,nan", "500,0,0,0,0,0", "a,b,c,d,e,f"])
def test_run_refuses_a_bad_initial_error(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--initial-error", bad])
    assert "--initial-error" in capsys.readouterr().err


def test_reproduce_table1_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "table1", "--repeats", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["item"] == "table1" and [r["paper"] for r in out["rows"]] == [2.3, 3.9]
