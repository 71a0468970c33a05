"""``dpc``: the command line of the dynamic pose correction engine.

Every subcommand that reports figures takes ``--json`` and then prints one JSON object on
stdout; without it, a table for a person. Errors go to stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from pathlib import Path

from engine.cell.description import CELLS
from engine.dpc.settings import DEFAULT_ALGORITHM
from engine.errors import DpcError, InputError


def _print_rows(result: dict) -> None:
    rows = result["rows"] + result.get("tcp", [])
    print(f"{result['item']} — {result.get('robot', '')}")
    width = max(len(r["quantity"]) for r in rows)
    print(f"{'quantity':<{width}}  {'unit':<4}  {'paper':>8}  {'sim':>8}  {'sim/paper':>9}")
    for r in rows:
        paper = f"{r['paper']:>8.4f}" if r["paper"] is not None else f"{'—':>8}"
        sim = f"{r['sim']:>8.4f}" if r["sim"] is not None else f"{'—':>8}"
        ratio = f"{r['sim'] / r['paper']:>9.2f}" if r["paper"] and r["sim"] is not None else ""
        keys = (
            "converged",
            "true_error_in_tolerance",
            "within_25pct",
            "within_35pct",
            "within_paper_bound",
        )
        extra = "".join(f"  {k} {r[k]}" for k in keys if k in r)
        print(f"{r['quantity']:<{width}}  {r['unit']:<4}  {paper}  {sim}  {ratio}{extra}")


def _reproduce(args: argparse.Namespace) -> dict:
    if args.item == "calibration":
        from engine.reproduce.calibration import reproduce_calibration

        return reproduce_calibration(args.robot, seed=args.seed, filter=args.filter)
    if args.item == "comparison":
        from engine.reproduce.comparison import reproduce_comparison

        return reproduce_comparison(args.robot, seed=args.seed)
    if args.item == "repeatability":
        from engine.reproduce.repeatability import reproduce_repeatability

        robots = ("lrmate200ic", "m20ia") if args.robot == "lrmate200ic" else (args.robot,)
        return reproduce_repeatability(robots, seed=args.seed)
    if args.item == "noise":
        from engine.reproduce.noise import reproduce_noise

        return reproduce_noise(args.robot, repeats=args.repeats or 100, seed=args.seed)
    from engine.reproduce.tables import ITEMS, reproduce_table

    robot = ITEMS[args.item][0]
    if args.robot not in ("lrmate200ic", robot):
        raise InputError(
            f"{args.item} is the paper's table for {robot}; --robot {args.robot} does not apply"
        )
    return reproduce_table(args.item, runs=args.repeats or 20, seed=args.seed)


def _run_over_wire(args: argparse.Namespace) -> dict:
    """``dpc run`` on a cell over the network: every option checked before anything
    connects, every connection closed after."""
    from engine.cell.description import load_cell
    from engine.sim.experiment import check_initial_error, resolved_settings
    from engine.wire.connect import open_run

    if args.controller is None or args.tracker is None:
        raise InputError("a run over the network needs both --controller and --tracker")
    if args.insert:
        raise InputError("--insert is the simulated cell's task: it runs in process only")
    spec = load_cell(args.robot)
    e0 = check_initial_error(spec, args.initial_error)
    settings, facts = resolved_settings(spec, args.mode, args.algorithm, None)
    run = open_run(
        spec,
        controller=args.controller,
        dpm=args.dpm,
        tracker=args.tracker,
        truth=args.truth,
        mode=args.mode,
    )
    try:
        return run.run(e0, settings, facts, algorithm=args.algorithm)
    finally:
        run.close()


def _run(args: argparse.Namespace) -> dict:
    from engine.dpc.records import check_record_root, write_run
    from engine.sim.experiment import run_experiment

    if args.record:
        check_record_root(args.record)  # a root that cannot take the run: status 2, no cycle
    if args.controller or args.tracker or args.truth or args.dpm:
        result = _run_over_wire(args)
    else:
        result = run_experiment(
            args.robot,
            mode=args.mode,
            algorithm=args.algorithm,
            initial_error_mmdeg=args.initial_error,
            seed=args.seed,
            insert=args.insert,
        )
    record = result.pop("record")
    if args.record:
        # The cycle's result is the primary output: a record that still fails after the cycle
        # (the disk filled, the folder removed) does not hide it. The result is printed as
        # usual with `record_error`, the failure goes to stderr, and the exit status is 1
        # (2 stays for what is refused before anything moves).
        try:
            result["run_folder"] = str(write_run(args.record, result, record.arrays()))
        except (OSError, DpcError) as exc:
            result["record_error"] = str(exc)
            print(f"dpc: warning: run not recorded under {args.record}: {exc}", file=sys.stderr)
    return result


def initial_error(value: str) -> tuple[float, ...]:
    """Six comma-separated numbers: x, y, z [mm], w, p, r [deg]."""
    try:
        parts = tuple(float(v) for v in value.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not six comma-separated numbers") from None
    if len(parts) != 6 or not all(math.isfinite(p) for p in parts):
        raise argparse.ArgumentTypeError(
            f"{value!r} must be six finite numbers: x,y,z in mm and w,p,r in deg"
        )
    if max(abs(p) for p in parts[:3]) > 100 or max(abs(p) for p in parts[3:]) > 20:
        raise argparse.ArgumentTypeError(
            f"{value!r} out of range; allowed |x|,|y|,|z| <= 100 mm and |w|,|p|,|r| <= 20 deg"
        )
    return parts


def _print_run(result: dict) -> None:
    for key, value in result.items():
        print(f"{key:>22}: {value}")


# Trials per row of `dpc bench dpc --transport wire`: each runs in real time (about 13 s, the
# teach's 300 frames at 29 Hz most of it), two at once.
WIRE_TRIALS = 20
WIRE_FAULT_TRIALS = 3  # per fault class, robot and mode: 96 runs of about 7 s, two at once


def _bench(args: argparse.Namespace) -> dict:
    if args.item == "dpc" and args.transport == "wire":
        from engine.bench.wire import bench_wire

        robots = (args.robot,) if args.robot else ("lrmate200ic", "m20ia")
        return bench_wire(args.trials or WIRE_TRIALS, robots=robots)
    if args.item == "dpc":
        from engine.bench.dpc import bench_dpc

        return bench_dpc(args.trials or 200)
    if args.item == "calibration":
        from engine.bench.calibration import bench_calibration

        return bench_calibration(args.robot, seeds=args.repeats, seed=args.seed)
    if args.item == "sim":
        from engine.bench.sim import bench_sim

        return bench_sim(args.robot, seconds=args.seconds, repeats=args.repeats, seed=args.seed)
    if args.item == "faults" and args.transport == "wire":
        from engine.bench.wire_faults import WIRE_FAULTS, bench_wire_faults

        return bench_wire_faults(
            args.trials or WIRE_FAULT_TRIALS,
            robots=(args.robot,) if args.robot else ("lrmate200ic", "m20ia"),
            faults=(args.fault,) if args.fault else WIRE_FAULTS,
        )
    if args.item == "faults":
        from engine.bench.faults import run_from_arguments

        return run_from_arguments(args)
    raise AssertionError(args.item)


def _show_bench(result: dict) -> None:
    if result.get("item") == "bench faults":
        from engine.bench.faults import print_table

        print_table(result)
    else:
        print(json.dumps(result, indent=2))


def cell_argument(value: str) -> str:
    """A cell name (``lrmate200ic``, ``m20ia``) or the path of a cell file."""
    if value in CELLS or (value.endswith(".toml") and Path(value).is_file()):
        return value
    raise argparse.ArgumentTypeError(
        f"{value!r} is neither a known cell ({', '.join(CELLS)}) nor an existing .toml file"
    )


def positive(kind: type, upper: float) -> Callable[[str], float]:
    def parse(value: str) -> float:
        try:
            x = kind(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
        if not math.isfinite(x) or not 0 < x <= upper:
            raise argparse.ArgumentTypeError(f"{value} out of range; allowed > 0 and <= {upper}")
        return x

    return parse


def port_number(value: str) -> int:
    """A TCP port 0..65535 (0: one the OS chooses)."""
    try:
        port = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{value} out of range; allowed 0..65535")
    return port


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """Where the cell is, when it is not the simulation in this process (all optional)."""
    parser.add_argument(
        "--controller",
        metavar="rmi://HOST[:PORT]",
        help="the controller's RMI (default port 16001)",
    )
    parser.add_argument(
        "--dpm",
        metavar="snpx://HOST[:PORT] | stream-motion://HOST[:PORT]",
        help="for the DPM mode: the controller's SNPX (port 60008) or Stream Motion (60015)",
    )
    parser.add_argument("--tracker", metavar="tcp://HOST:PORT", help="the tracker's frames")
    parser.add_argument(
        "--truth", metavar="tcp://HOST:PORT", help="a simulated cell's truth port (true errors)"
    )


def _serve(args: argparse.Namespace) -> None:
    from engine.wire.serve import Ports, serve

    if args.rmi_port == args.rmi_session_port and args.rmi_port != 0:
        raise InputError("--rmi-port and --rmi-session-port must differ")
    ports = Ports(
        args.rmi_port,
        args.rmi_session_port,
        args.snpx_port,
        args.stream_motion_port,
        args.tracker_port,
        args.truth_port,
    )
    try:
        status = serve(args.robot, args.seed, args.host, ports, robot_seed=args.robot_seed)
    except OSError as exc:
        raise InputError(f"cannot listen on {args.host}: {exc}") from None
    if status:
        raise SystemExit(status)


def add_cell_arguments(parser: argparse.ArgumentParser) -> None:
    """``--robot`` and ``--seed``, shared by every subcommand that runs a cell."""
    parser.add_argument(
        "--robot",
        type=cell_argument,
        default="lrmate200ic",
        help="cell name or cell file (default lrmate200ic)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dpc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser("reproduce", help="reproduce a figure of the paper on the simulated cell")
    rep.add_argument(
        "item",
        choices=["noise", "table1", "table3", "repeatability", "calibration", "comparison"],
        help="which figure",
    )
    add_cell_arguments(rep)
    rep.add_argument(
        "--repeats",
        type=positive(int, 10_000),
        default=None,
        help="independent runs (default 100 for noise, 20 for the tables)",
    )
    rep.add_argument(
        "--filter",
        choices=["rms", "mean", "median"],
        default="rms",
        help="calibration: how the 80 frames of a pose are filtered (the paper: rms)",
    )
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.set_defaults(run=_reproduce, show=_print_rows)

    run = sub.add_parser("run", help="one correction cycle on the simulated cell")
    add_cell_arguments(run)
    run.add_argument(
        "--mode",
        choices=["dpm", "pr"],
        default="dpm",
        help="with DPM (streamed offsets) or without (position register)",
    )
    run.add_argument(
        "--algorithm",
        default=DEFAULT_ALGORITHM,
        help=f"a preset of the cell file (paper, best; default {DEFAULT_ALGORITHM})",
    )
    run.add_argument(
        "--initial-error",
        type=initial_error,
        default=(10.5, 17.5, -5.5, -0.9, -0.6, -2.0),
        help="x,y,z [mm],w,p,r [deg] (default: the paper's Table 1)",
    )
    run.add_argument(
        "--insert",
        action="store_true",
        help="the paper's task: teach over the hole, insert and extract after",
    )
    run.add_argument(
        "--record",
        default="runs",
        metavar="DIR",
        help="write the run's parameters and time series under DIR (default runs)",
    )
    run.add_argument(
        "--no-record",
        dest="record",
        action="store_const",
        const=None,
        help="do not write a run folder",
    )
    add_link_arguments(run)
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.set_defaults(run=_run, show=_print_run)

    sim = sub.add_parser("sim", help="the simulated cell on its own")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True)
    serve = sim_sub.add_parser(
        "serve", help="run the simulated cell in real time as a network peer (RMI, tracker, truth)"
    )
    add_cell_arguments(serve)
    serve.add_argument(
        "--robot-seed",
        type=int,
        default=None,
        help="seed of the robot's errors (default: the cell file's)",
    )
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on")
    for name, default, what in (
        ("rmi-port", 16001, "RMI connect port"),
        ("rmi-session-port", 16002, "RMI session port"),
        ("snpx-port", 60008, "SNPX (the HMI device)"),
        ("stream-motion-port", 60015, "Stream Motion (UDP)"),
        ("tracker-port", 29000, "tracker frames"),
        ("truth-port", 29001, "the simulation's truth"),
    ):
        serve.add_argument(
            f"--{name}",
            type=port_number,
            default=default,
            help=f"{what} (0: any; default {default})",
        )
    serve.set_defaults(run=_serve, show=None, json=False)

    bench = sub.add_parser("bench", help="benchmarks (speed targets)")
    # Other layers add benchmarks through the entry-point group "dpc.benchmarks" (the HMI's
    # `dpc bench hmi`): a function of the parsed arguments that returns the figures.
    plugins = {e.name: e for e in entry_points(group="dpc.benchmarks")}
    bench.add_argument(
        "item", choices=["sim", "dpc", "calibration", "faults", *plugins], help="which benchmark"
    )
    add_cell_arguments(bench)
    bench.add_argument(
        "--seconds",
        type=positive(float, 3600.0),
        default=10.0,
        help="simulated scenario length [s]",
    )
    bench.add_argument("--repeats", type=positive(int, 1000), default=7)
    bench.add_argument(
        "--transport",
        choices=["process", "wire"],
        default="process",
        help="dpc, faults: the cell in this process, or served over loopback",
    )
    bench.add_argument(
        "--trials",
        type=positive(int, 100_000),
        default=200,
        help="Monte Carlo trials per row (dpc: default 200 in process, 20 over the wire)",
    )
    # dpc bench faults: the fault suite's filters (each default: all), its workers, and its
    # own defaults for --robot and --trials (both robots, trials for 2000 fault runs).
    bench.add_argument("--mode", choices=["dpm", "pr"], default=None, help="faults: one mode")
    bench.add_argument(
        "--algorithm", choices=["paper", "best"], default=None, help="faults: one algorithm"
    )
    bench.add_argument("--fault", default=None, help="faults: one fault class (e.g. stall)")
    bench.add_argument(
        "--workers", type=positive(int, 64), default=2, help="faults: processes (default 2)"
    )
    if "bench" in argv and ("faults" in argv or "dpc" in argv):
        bench.set_defaults(robot=None, trials=None)
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.set_defaults(
        run=lambda a: plugins[a.item].load()(a) if a.item in plugins else _bench(a),
        show=_show_bench,
    )

    # Other layers add their subcommands (the HMI adds `dpc hmi`) through the entry-point group
    # "dpc.commands": each entry is a function that takes the subparsers object. A plugin is
    # imported only when its subcommand is the one asked for, so `dpc reproduce …` never
    # loads the HMI or viser; otherwise it is listed by name.
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for entry in entry_points(group="dpc.commands"):
        if entry.name == chosen:
            entry.load()(sub)
        else:
            sub.add_parser(entry.name, help=f"(from {entry.value.split(':')[0]})")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv).parse_args(argv)
    try:
        result = args.run(args)
    except DpcError as exc:
        print(f"dpc: error: {exc}", file=sys.stderr)
        return 2
    if result is None:
        return 0
    if args.json:
        print(json.dumps(result))
    else:
        args.show(result)
    return 1 if "record_error" in result else 0  # `dpc run`: printed, but not recorded


if __name__ == "__main__":
    sys.exit(main())
