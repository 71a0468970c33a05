"""``dpc bench faults``: the counts of a row and of an algorithm from hand-made outcomes, the
table, the command line, and a short slice of the suite (every fault class, one robot)."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from engine.bench.fault_trial import Outcome, Trial
from engine.bench.faults import (
    DEFAULT_TRIALS,
    FAULTS,
    algorithm_summary,
    bench_faults,
    format_table,
    row_summary,
)
from engine.cli.main import build_parser, main
from engine.errors import InputError
from engine.faults import FAULT_CLASSES


def outcome(fault: str = "stall", algorithm: str = "best", **kw: object) -> Outcome:
    trial = Trial(fault, "lrmate200ic", "dpm", algorithm, 1)
    return Outcome(trial=trial, **{"end": "converged", "detail": "converged", **kw})  # type: ignore[arg-type]


def test_a_row_counts_each_outcome_once() -> None:
    rows = [
        outcome(converged=True, recorded=True, hit=True),
        outcome(converged=True, false_pass=True, recorded=True, envelope=("x 30 > 15",)),
        outcome(
            end="exception TimeoutError",
            detail="TimeoutError: late",
            unsafe=("DPM tracking on",),
            unsafe_at_end=("DPM tracking on", "DI start on"),
        ),
        outcome(unsafe_at_end=("move in flight",), recorded=True),
        outcome(
            end="hang", detail="still running", limits=("DPM write beyond the per-path limit",)
        ),
        outcome(end="timeout", detail="timeout", recorded=True, moved_after_mm=2.5),
    ]
    r = row_summary(rows)
    assert (r["runs"], r["hit"], r["converged"], r["named_ends"]) == (6, 1, 2, 4)
    assert (r["exceptions"], r["hangs"], r["false_passes"]) == (1, 1, 1)
    assert (r["limit_violations"], r["envelope_violations"], r["safe_missed"]) == (1, 1, 1)
    assert r["unsafe_at_end"] == 2  # one was safe once the cell had settled
    assert r["records_written"] == 4 and r["max_moved_after_mm"] == 2.5
    assert r["ends"] == {"converged": 3, "exception TimeoutError": 1, "hang": 1, "timeout": 1}
    assert r["unsafe"] == {"DPM tracking on": 1}
    assert set(r["examples"]) == {"false pass", "exception TimeoutError", "hang"}


def test_the_summary_checks_the_targets_on_the_fault_runs() -> None:
    clean = [outcome(fault=f, converged=True, recorded=True) for f in ("stall", "drop")]
    rows = [row_summary([o] * 1000) for o in clean]
    rows.append(
        row_summary([outcome(fault="none", false_pass=True, converged=True, recorded=True)])
    )
    rows.append(row_summary([outcome(algorithm="paper", end="hang", detail="x")]))
    best = algorithm_summary(rows, "best")
    assert (best["runs"], best["false_passes"], best["baseline_false_passes"]) == (2000, 0, 1)
    assert best["targets"]["fault_runs >= 2000"] and best["targets"]["every run recorded"]
    assert not best["targets"]["false_passes == 0"]  # the baseline's false pass counts too
    assert not best["met"]
    paper = algorithm_summary(rows, "paper")
    assert (paper["runs"], paper["hangs"], paper["records_written"]) == (1, 1, 0)
    assert [t for t, ok in paper["targets"].items() if not ok] == [
        "fault_runs >= 2000",
        "hangs == 0",
        "every run recorded",
    ]


def test_the_default_trials_give_the_best_cycle_2000_fault_runs() -> None:
    assert len(FAULTS) == len(FAULT_CLASSES) - 1  # every class but the baseline
    assert DEFAULT_TRIALS * len(FAULTS) * 2 * 2 >= 2000 > (DEFAULT_TRIALS - 1) * len(FAULTS) * 4


def test_the_bench_refuses_what_it_does_not_know() -> None:
    with pytest.raises(InputError, match="fault class nope unknown"):
        bench_faults(1, faults=["nope"])
    with pytest.raises(InputError, match="robot"):
        bench_faults(1, robots=["robots/lrmate200ic.toml"])
    with pytest.raises(InputError, match="trials"):
        bench_faults(0)


def test_the_command_line_defaults_to_every_robot_and_the_default_trials() -> None:
    args = build_parser(["bench", "faults"]).parse_args(["bench", "faults"])
    assert (args.robot, args.trials, args.mode, args.algorithm, args.fault, args.workers) == (
        None,
        None,
        None,
        None,
        None,
        2,
    )
    other = build_parser(["bench", "sim"]).parse_args(["bench", "sim"])
    assert (other.robot, other.trials) == ("lrmate200ic", 200)  # the other benchmarks' own
    # dpc's trials depend on its transport (200 in process, 20 over the wire): left to it.
    dpc = build_parser(["bench", "dpc"]).parse_args(["bench", "dpc", "--transport", "wire"])
    assert (dpc.robot, dpc.trials, dpc.transport) == (None, None, "wire")


def test_the_command_line_runs_one_row_in_a_pool(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "faults", "--trials", "2", "--robot", "lrmate200ic", "--mode", "dpm"]
    argv += ["--algorithm", "best", "--fault", "delay", "--workers", "2", "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert [(r["fault"], r["runs"]) for r in result["rows"]] == [("delay", 2)]
    assert result["summary"][0]["runs"] == 2 and result["workers"] == 2


def test_an_unknown_fault_class_is_an_error_of_the_command(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "faults", "--fault", "nope", "--trials", "1"]) == 2
    assert "fault class nope unknown; allowed: none, stall" in capsys.readouterr().err


def test_a_slice_of_the_suite_runs_every_fault_class() -> None:
    """One trial of every class, both modes and algorithms, on the LR Mate (about 20 s)."""
    result = bench_faults(1, robots=["lrmate200ic"], workers=1)
    rows = result["rows"]
    assert Counter(r["fault"] for r in rows) == {f: 4 for f in FAULT_CLASSES}
    for r in rows:
        assert r["runs"] == 1
        assert r["named_ends"] + r["exceptions"] + r["hangs"] == 1
        assert r["records_written"] <= r["named_ends"]
        assert r["false_passes"] <= r["converged"]
        assert r["limit_violations"] == 0  # what already held: no limit of the cell exceeded
    hit = Counter(r["fault"] for r in rows if r["hit"])
    assert set(hit) == set(FAULTS)  # every fault class acted in some run
    assert [s["runs"] for s in result["summary"]] == [2 * len(FAULTS)] * 2
    table = format_table(result)
    assert table.count("\n") == len(rows) + 5 and "stuck" in table and "fault runs by" in table


@pytest.mark.parametrize(
    ("fault", "robot", "mode", "k"),
    [
        # The heartbeat's call timed out for 0.42 s while a DPM correction ran: the arm's
        # settling was counted from the frame that poll came with, not from when the offset
        # was seen consumed, and the frames of its servo decay were averaged as at rest
        # (true W −0.070°, certified inside).
        ("timeout", "m20ia", "dpm", 27),
        # Four of the tool's eight targets hidden during a DPM correction: its model went on
        # weighing the noisier frames by the eight targets' floor (true Y −0.056 mm).
        ("occlusion_min", "lrmate200ic", "dpm", 28),
        # A frame of the tool 5 mm off during a PR move's servo tail leant the tail's fit
        # 0.3 mm off, and every estimate after carried it (true Y −0.061 mm).
        ("outlier_mm", "lrmate200ic", "pr", 1),
    ],
)
def test_runs_that_once_passed_falsely_now_end_truly_inside(
    fault: str, robot: str, mode: str, k: int
) -> None:
    from engine.bench.fault_trial import SeedTask, run_seed, seed_of

    (run,) = run_seed(SeedTask(robot, mode, seed_of(robot, mode, k), ((fault, "best"),)))
    assert run.hit and run.end == "converged" and not run.false_pass, run
