"""``dpc bench faults``: the fault suite (issue 11) — every fault class × robot × mode ×
algorithm, each run measured from outside (`engine.bench.fault_trial`).

A row is a fault class on a robot, mode and algorithm. Trial ``k`` of every row on a robot and
mode runs on the same cell, arm and initial error (`seed_of`), so rows differ by their fault
and the two algorithms meet the same draws; the fault-free row ``none`` is the baseline. Seeds
run in a process pool. The summary checks the targets on each algorithm's fault runs.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from itertools import product

from engine.bench.dpc import ALGORITHMS, MODES, ROBOTS
from engine.bench.fault_trial import Outcome, SeedTask, run_seed, seed_of
from engine.errors import InputError
from engine.faults import FAULT_CLASSES

FAULT_RUNS = 2000  # the target: at least this many fault runs of the best cycle
FAULTS = tuple(f for f in FAULT_CLASSES if f != "none")
# Trials a row by default: the best cycle's fault runs over every class, robot and mode
# reach FAULT_RUNS.
DEFAULT_TRIALS = math.ceil(FAULT_RUNS / (len(FAULTS) * len(ROBOTS) * len(MODES)))
WORKERS = 2


def _choose(given: Sequence[str] | None, allowed: Sequence[str], what: str) -> tuple[str, ...]:
    """``given`` checked against ``allowed`` (all of them if None)."""
    chosen = tuple(allowed) if not given else tuple(given)
    bad = [g for g in chosen if g not in allowed]
    if bad:
        raise InputError(f"{what} {', '.join(bad)} unknown; allowed: {', '.join(allowed)}")
    return chosen


def row_summary(outcomes: Sequence[Outcome]) -> dict:
    """One row's counts (``outcomes`` of one fault class, robot, mode and algorithm)."""
    first = outcomes[0].trial
    examples: dict[str, str] = {}
    for o in outcomes:
        if o.exception or o.hang or o.false_pass:
            examples.setdefault("false pass" if o.false_pass else o.end, o.detail[:200])
    walls = sorted(o.wall_s for o in outcomes)
    return {
        "fault": first.fault,
        "robot": first.robot,
        "mode": first.mode,
        "algorithm": first.algorithm,
        "runs": len(outcomes),
        "hit": sum(o.hit for o in outcomes),
        "ends": dict(Counter(o.end for o in outcomes).most_common()),
        "named_ends": sum(not (o.exception or o.hang) for o in outcomes),
        "converged": sum(o.converged for o in outcomes),
        "exceptions": sum(o.exception for o in outcomes),
        "hangs": sum(o.hang for o in outcomes),
        "limit_violations": sum(bool(o.limits) for o in outcomes),
        "envelope_violations": sum(bool(o.envelope) for o in outcomes),
        "false_passes": sum(o.false_pass for o in outcomes),
        "safe_missed": sum(bool(o.unsafe) for o in outcomes),
        "unsafe": dict(Counter(u for o in outcomes for u in o.unsafe).most_common()),
        "unsafe_at_end": sum(bool(o.unsafe_at_end) for o in outcomes),
        "records_written": sum(o.recorded for o in outcomes),
        "max_moved_after_mm": max(o.moved_after_mm for o in outcomes),
        "median_wall_s": walls[len(walls) // 2],
        "examples": examples,
    }


COUNTS = (
    "runs",
    "hit",
    "converged",
    "exceptions",
    "hangs",
    "limit_violations",
    "envelope_violations",
    "false_passes",
    "safe_missed",
    "unsafe_at_end",
    "records_written",
)


def algorithm_summary(rows: Iterable[dict], algorithm: str) -> dict:
    """An algorithm's totals over its fault rows (the baseline's false passes beside them)
    and the targets checked on them."""
    mine = [r for r in rows if r["algorithm"] == algorithm]
    faulty = [r for r in mine if r["fault"] != "none"]
    total = {k: sum(r[k] for r in faulty) for k in COUNTS}
    baseline = [r for r in mine if r["fault"] == "none"]
    total["baseline_runs"] = sum(r["runs"] for r in baseline)
    total["baseline_false_passes"] = sum(r["false_passes"] for r in baseline)
    targets = {
        "fault_runs >= 2000": total["runs"] >= FAULT_RUNS,
        "false_passes == 0": total["false_passes"] + total["baseline_false_passes"] == 0,
        "hangs == 0": total["hangs"] == 0,
        "tracebacks == 0": total["exceptions"] == 0,
        "limit_violations == 0": total["limit_violations"] == 0,
        "envelope_violations == 0": total["envelope_violations"] == 0,
        "every run recorded": total["records_written"] == total["runs"],
        "every safe state reached": total["safe_missed"] == 0,
    }
    return {"algorithm": algorithm, **total, "targets": targets, "met": all(targets.values())}


def bench_faults(
    trials: int | None = None,
    *,
    robots: Sequence[str] | None = None,
    modes: Sequence[str] | None = None,
    algorithms: Sequence[str] | None = None,
    faults: Sequence[str] | None = None,
    workers: int = WORKERS,
) -> dict:
    """Run the suite: ``trials`` runs a row (default `DEFAULT_TRIALS`) of each fault class,
    robot, mode and algorithm chosen (default all), on ``workers`` processes (1: in this
    one). Every class's baseline ``none`` runs too, to place each fault inside the cycle."""
    trials = DEFAULT_TRIALS if trials is None else trials
    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= 100_000:
        raise InputError(f"trials {trials!r} invalid; allowed an integer 1..100000")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 64:
        raise InputError(f"workers {workers!r} invalid; allowed an integer 1..64")
    robots = _choose(robots, tuple(ROBOTS), "robot")
    modes = _choose(modes, MODES, "mode")
    algorithms = _choose(algorithms, ALGORITHMS, "algorithm")
    faults = _choose(faults, tuple(FAULT_CLASSES), "fault class")
    runs = tuple(product(faults, algorithms))
    tasks = [
        SeedTask(robot, mode, seed_of(robot, mode, k), runs)
        for robot, mode in product(robots, modes)
        for k in range(trials)
    ]
    t0 = time.perf_counter()
    if workers == 1:
        results = [run_seed(task) for task in tasks]
    else:
        with ProcessPoolExecutor(max_workers=min(workers, os.cpu_count() or 1)) as pool:
            results = list(pool.map(run_seed, tasks, chunksize=1))
    by_row: dict[tuple[str, str, str, str], list[Outcome]] = {}
    for outcome in (o for r in results for o in r):
        t = outcome.trial
        by_row.setdefault((t.fault, t.robot, t.mode, t.algorithm), []).append(outcome)
    rows = [
        row_summary(by_row[key])
        for key in product(faults, robots, modes, algorithms)
        if key in by_row
    ]
    return {
        "item": "bench faults",
        "trials": trials,
        "workers": workers,
        "wall_s": round(time.perf_counter() - t0, 1),
        "rows": rows,
        "summary": [algorithm_summary(rows, a) for a in algorithms],
    }


COLUMNS = (  # (heading, row key) of the table, after the row's name
    ("runs", "runs"),
    ("hit", "hit"),
    ("conv", "converged"),
    ("exc", "exceptions"),
    ("hang", "hangs"),
    ("lim", "limit_violations"),
    ("env", "envelope_violations"),
    ("FP", "false_passes"),
    ("unsafe", "safe_missed"),
    ("at end", "unsafe_at_end"),
    ("rec", "records_written"),
)


def _ends(ends: dict[str, int], width: int = 60) -> str:
    text = ", ".join(f"{end} {n}" for end, n in ends.items())
    return text if len(text) <= width else text[: width - 1] + "…"


def format_table(result: dict) -> str:
    """The suite's figures for a person: one line a row, then each algorithm's summary."""
    lines = [
        f"{result['item']}: {result['trials']} trials a row, {result['workers']} workers, "
        f"{result['wall_s']} s",
        f"{'fault':<16} {'robot':<12} {'mode':<4} {'alg':<5} "
        + " ".join(f"{h:>{max(len(h), 4)}}" for h, _ in COLUMNS)
        + "  ends",
    ]
    for r in result["rows"]:
        counts = " ".join(f"{r[k]:>{max(len(h), 4)}}" for h, k in COLUMNS)
        name = f"{r['fault']:<16} {r['robot']:<12} {r['mode']:<4} {r['algorithm']:<5}"
        lines.append(f"{name} {counts}  {_ends(r['ends'])}")
    lines.append("")
    lines.append("fault runs by algorithm (the fault-free baseline's false passes in brackets):")
    for s in result["summary"]:
        missed = [t for t, ok in s["targets"].items() if not ok]
        lines.append(
            f"  {s['algorithm']:<5} runs {s['runs']}, false passes {s['false_passes']} "
            f"({s['baseline_false_passes']} of {s['baseline_runs']}), tracebacks "
            f"{s['exceptions']}, hangs {s['hangs']}, limit {s['limit_violations']}, envelope "
            f"{s['envelope_violations']}, safe state missed {s['safe_missed']} (at the end "
            f"{s['unsafe_at_end']}), recorded "
            f"{s['records_written']}: "
            + ("every target met" if s["met"] else "not met: " + "; ".join(missed))
        )
    return "\n".join(lines)


def print_table(result: dict) -> None:
    print(format_table(result))


def run_from_arguments(args: argparse.Namespace) -> dict:
    """``dpc bench faults`` from its parsed arguments (None: every robot, the default
    trials)."""
    return bench_faults(
        args.trials,
        robots=_one(args.robot),
        modes=_one(args.mode),
        algorithms=_one(args.algorithm),
        faults=_one(args.fault),
        workers=args.workers,
    )


def _one(value: str | None) -> list[str] | None:
    return None if value is None else [value]
