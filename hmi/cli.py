"""``dpc hmi``: the HMI's subcommand, registered through the ``dpc.commands`` entry point.

Kept apart from `hmi.app` so that listing the subcommand imports nothing of viser. The HMI has
no login: whoever reaches its port can take control of the cell, so it binds to loopback
unless told otherwise with ``--allow-remote``, and then says so on stderr.
"""

from __future__ import annotations

import argparse
import ipaddress
import sys
from typing import Any

from engine.cli.main import add_cell_arguments, add_link_arguments

PORTS = (0, 65535)  # 0: a free port the system chooses (the command says which)


def port_number(value: str) -> int:
    """A TCP port: a whole number 0 to 65535."""
    try:
        port = int(value, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port {value!r} is not a whole number") from None
    if not PORTS[0] <= port <= PORTS[1]:
        raise argparse.ArgumentTypeError(
            f"port {port} out of range; allowed {PORTS[0]} to {PORTS[1]} (0: any free port)"
        )
    return port


def is_loopback(host: str) -> bool:
    """Whether ``host`` is this machine only (``localhost``, 127.0.0.0/8, ``::1``)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


def remote_warning(host: str) -> str:
    """What ``dpc hmi`` says on stderr when it serves beyond this machine."""
    return (
        f"dpc hmi: warning: serving on {host}, not loopback: anyone who can reach its port "
        "over the network can take control of the cell and move the robot (the HMI has no login)"
    )


def add_command(sub: Any) -> None:
    """Register ``dpc hmi`` on the ``dpc`` subparsers."""
    hmi = sub.add_parser("hmi", help="the operator HMI in the browser (a live cell)")
    add_cell_arguments(hmi)
    hmi.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback)")
    hmi.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a --host other than loopback (anyone who reaches the port can take control)",
    )
    hmi.add_argument("--port", type=port_number, default=8080, help="0 to 65535 (default 8080)")
    hmi.add_argument(
        "--record", default="runs", metavar="DIR", help="write each run here (default: runs/)"
    )
    hmi.add_argument("--no-record", dest="record", action="store_const", const=None)
    add_link_arguments(hmi)  # a cell over the network; without them, the simulated cell

    def run(args: argparse.Namespace) -> None:
        if not is_loopback(args.host):
            if not args.allow_remote:
                hmi.error(
                    f"--host {args.host} is not loopback: anyone who reaches the port could "
                    "take control of the cell; add --allow-remote to serve there anyway"
                )
            print(remote_warning(args.host), file=sys.stderr, flush=True)
        from hmi.app import Network, serve

        network = None
        if args.controller or args.tracker or args.dpm or args.truth:
            if args.controller is None or args.tracker is None:
                hmi.error("a cell over the network needs both --controller and --tracker")
            network = Network(args.controller, args.tracker, args.dpm, args.truth)
        serve(
            args.robot, args.host, args.port, seed=args.seed, record_dir=args.record,
            network=network,
        )  # fmt: skip

    hmi.set_defaults(run=run, show=None, json=False)
