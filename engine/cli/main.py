"""``dpc``: the command line of the dynamic pose correction engine.

Every subcommand that reports figures takes ``--json`` and then prints one JSON object on
stdout; without it, a table for a person. Errors go to stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from engine.cell.description import CELLS
from engine.errors import DpcError


def _print_rows(result: dict) -> None:
    rows = result["rows"]
    print(f"{result['item']} — {result.get('robot', '')}")
    width = max(len(r["quantity"]) for r in rows)
    print(f"{'quantity':<{width}}  {'unit':<4}  {'paper':>8}  {'sim':>8}  {'sim/paper':>9}")
    for r in rows:
        ratio = r["sim"] / r["paper"] if r["paper"] else float("nan")
        print(
            f"{r['quantity']:<{width}}  {r['unit']:<4}  {r['paper']:>8.4f}  {r['sim']:>8.4f}  "
            f"{ratio:>9.2f}"
        )


def _reproduce(args: argparse.Namespace) -> dict:
    if args.item == "noise":
        from engine.reproduce.noise import reproduce_noise

        return reproduce_noise(args.robot, repeats=args.repeats, seed=args.seed)
    raise AssertionError(args.item)


def _bench(args: argparse.Namespace) -> dict:
    if args.item == "sim":
        from engine.bench.sim import bench_sim

        return bench_sim(args.robot, seconds=args.seconds, repeats=args.repeats, seed=args.seed)
    raise AssertionError(args.item)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dpc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser("reproduce", help="reproduce a figure of the paper on the simulated cell")
    rep.add_argument("item", choices=["noise"], help="which figure")
    rep.add_argument("--robot", choices=CELLS, default="lrmate200ic")
    rep.add_argument("--repeats", type=int, default=100, help="independent runs (default 100)")
    rep.add_argument("--seed", type=int, default=0)
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.set_defaults(run=_reproduce, show=_print_rows)

    bench = sub.add_parser("bench", help="benchmarks (speed targets)")
    bench.add_argument("item", choices=["sim"], help="which benchmark")
    bench.add_argument("--robot", choices=CELLS, default="lrmate200ic")
    bench.add_argument("--seconds", type=float, default=10.0, help="simulated scenario length")
    bench.add_argument("--repeats", type=int, default=7)
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.set_defaults(run=_bench, show=lambda r: print(json.dumps(r, indent=2)))

    # Other layers add their subcommands (the HMI adds `dpc hmi`) through the entry-point group
    # "dpc.commands": each entry is a function that takes the subparsers object. The engine
    # never imports them by name.
    for entry in entry_points(group="dpc.commands"):
        entry.load()(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "repeats", 1) < 1:
        print("dpc: error: --repeats must be >= 1", file=sys.stderr)
        return 2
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
