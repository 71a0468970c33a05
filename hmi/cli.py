"""``dpc hmi``: the HMI's subcommand, registered through the ``dpc.commands`` entry point.

Kept apart from `hmi.app` so that listing the subcommand imports nothing of viser.
"""

from __future__ import annotations

import argparse
from typing import Any

from engine.cli.main import add_cell_arguments


def add_command(sub: Any) -> None:
    """Register ``dpc hmi`` on the ``dpc`` subparsers."""
    hmi = sub.add_parser("hmi", help="the operator HMI in the browser (a live cell)")
    add_cell_arguments(hmi)
    hmi.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback)")
    hmi.add_argument("--port", type=int, default=8080)
    hmi.add_argument(
        "--record", default="runs", metavar="DIR", help="write each run here (default: runs/)"
    )
    hmi.add_argument("--no-record", dest="record", action="store_const", const=None)

    def run(args: argparse.Namespace) -> None:
        from hmi.app import serve

        serve(args.robot, args.host, args.port, seed=args.seed, record_dir=args.record)

    hmi.set_defaults(run=run, show=None, json=False)
