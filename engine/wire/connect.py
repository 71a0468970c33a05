"""Pointing the engine at a cell over the network: addresses, and the links they open.

An address is a URL: ``rmi://HOST[:PORT]`` for the controller's RMI (port 16001 by default),
``snpx://HOST[:PORT]`` for its SNPX (60008) or ``stream-motion://HOST[:PORT]`` for Stream
Motion (UDP 60015), one of which the DPM mode needs besides RMI,
``tcp://HOST:PORT`` for the tracker's stream and for a simulated cell's truth port. What the
PC must know of the cell itself (its arm, tracker placement, user frame, target models, the
cycles' presets) is the cell file's, as for a run in process.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar
from urllib.parse import urlsplit

from engine.cell.description import CellSpec
from engine.errors import InputError, RobotError
from engine.robot.model import ArmModel
from engine.sim.experiment import CellRun
from engine.wire import rmi_protocol, snpx_protocol, stmo_protocol
from engine.wire.fanuc_link import FanucLink
from engine.wire.rmi_link import RmiLink
from engine.wire.stmo_link import StreamMotionLink
from engine.wire.tracker_stream import TcpTrackerStream
from engine.wire.truth import TruthStream

TIMEOUT = 2.0  # [s] for each connection a run opens, and each reply on it
R = TypeVar("R")


@dataclass(frozen=True)
class Endpoint:
    scheme: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.scheme}://{self.host}:{self.port}"


def endpoint(value: str, what: str, schemes: dict[str, int | None]) -> Endpoint:
    """``value`` as ``SCHEME://HOST[:PORT]`` with one of ``schemes`` (each with its default
    port, None: the port is required).

    Raises:
        InputError: Naming what is wrong and what is allowed.
    """
    allowed = " or ".join(
        f"{s}://HOST{'[:PORT]' if d is not None else ':PORT'}" for s, d in schemes.items()
    )
    try:
        url = urlsplit(value)
        port = url.port
    except ValueError as exc:
        raise InputError(f"{what} {value!r}: {exc}; allowed {allowed}") from None
    if url.scheme not in schemes or not url.hostname:
        raise InputError(f"{what} {value!r} invalid; allowed {allowed}")
    if url.path not in ("", "/") or url.query or url.fragment or url.username:
        raise InputError(f"{what} {value!r}: only a host and a port; allowed {allowed}")
    port = port if port is not None else schemes[url.scheme]
    if port is None or not 0 < port < 65536:
        raise InputError(f"{what} {value!r}: a port 1..65535 is needed; allowed {allowed}")
    return Endpoint(url.scheme, url.hostname, port)


def open_run(
    spec: CellSpec,
    *,
    controller: str,
    tracker: str,
    dpm: str | None = None,
    truth: str | None = None,
    mode: str = "pr",
) -> CellRun:
    """A `CellRun` on a cell over the network: RMI to the controller, the tracker's stream
    and, for a simulated cell, its truth. Every address is checked before any connects.

    Raises:
        InputError: An address is malformed, or the mode needs a link not given.
        RobotError: A connection could not be made (which, and why).
    """
    rmi = endpoint(controller, "--controller", {"rmi": rmi_protocol.CONNECT_PORT})
    frames = endpoint(tracker, "--tracker", {"tcp": None})
    real = None if truth is None else endpoint(truth, "--truth", {"tcp": None})
    schemes: dict[str, int | None] = {
        "snpx": snpx_protocol.PORT,
        "stream-motion": stmo_protocol.PORT,
    }
    snpx = None if dpm is None else endpoint(dpm, "--dpm", schemes)
    if mode == "dpm" and snpx is None:
        raise InputError(
            "the DPM mode over the network needs the controller's SNPX for its offsets and "
            "the TP program's handshake: give --dpm snpx://HOST[:PORT] (or run --mode pr)"
        )
    closers: list[Callable[[], None]] = []
    try:
        link = controller_link(spec, ArmModel(spec.urdf), rmi, snpx)
        _named("--controller", rmi, link.rmi.connect)
        closers.append(link.close)
        if isinstance(link, FanucLink):
            assert snpx is not None
            _named("--dpm", snpx, link.snpx.connect)
        elif isinstance(link, StreamMotionLink):
            assert snpx is not None
            _named("--dpm", snpx, link.connect_stream)
        stream = _named("--tracker", frames, lambda: _tracker(spec, frames))
        closers.append(stream.close)
        source = None
        if real is not None:
            at = real
            source = _named("--truth", at, lambda: TruthStream(at.host, at.port))
            closers.append(source.close)
    except BaseException:
        for close in reversed(closers):
            with contextlib.suppress(Exception):
                close()
        raise
    run = CellRun(spec, link, stream, source)
    run.closers = closers
    return run


def controller_link(
    spec: CellSpec, arm: ArmModel, rmi: Endpoint, dpm: Endpoint | None, timeout: float = TIMEOUT
) -> RmiLink:
    """The robot link to a controller (not connected yet): RMI alone, or with SNPX or Stream
    Motion for the DPM mode (``dpm``'s scheme says which)."""
    io = spec.controller.io
    if dpm is None:
        return RmiLink(rmi.host, rmi.port, arm=arm, timeout=timeout)
    if dpm.scheme == "stream-motion":
        return StreamMotionLink(
            rmi.host, rmi.port, dpm.host, dpm.port, arm=arm, io=io, dpm=spec.controller.dpm,
            timeout=timeout,
        )  # fmt: skip
    return FanucLink(rmi.host, rmi.port, dpm.host, dpm.port, arm=arm, io=io, timeout=timeout)


def _tracker(spec: CellSpec, at: Endpoint) -> TcpTrackerStream:
    rate, latency = spec.tracker.rate, spec.tracker.latency
    return TcpTrackerStream(at.host, at.port, rate=rate, latency=latency, connect_timeout=TIMEOUT)


def _named(option: str, at: Endpoint, connect: Callable[[], R]) -> R:
    """``connect()``, its failure named by the option and address (RobotError)."""
    try:
        return connect()
    except (OSError, TimeoutError) as exc:
        raise RobotError(f"{option} {at}: {type(exc).__name__}: {exc}") from None
