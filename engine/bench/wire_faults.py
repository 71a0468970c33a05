"""``dpc bench faults --transport wire``: the wire's own faults, injected between the PC and a
simulated cell served on loopback, measured with the cell's ground truth.

Each trial sets the cell up as the in-process suite does (taught, moved away by an initial
error of the paper's size, at full speed), then serves it in real time (`CellServer`) behind
a `FaultProxy` on each of the controller's connections and on the tracker's, and runs the
best cycle over RMI (PR mode), or RMI and SNPX or Stream Motion (DPM mode). A fault is
injected at a seeded instant in the cycle's first 0.6 s:

==================  ==========================================================================
``none``            nothing (the baseline)
``reset``           every connection to the controller reset (a socket dropped mid-cycle)
``restart``         the controller's RMI and SNPX closed and opened again 1 s later
``late``            the controller's bytes held 50-300 ms each, for 2 s
``stall``           nothing passes to or from the controller for 0.5-3 s (packets lost)
``tracker_late``    the tracker's frames held 100-500 ms each, for 2 s
``tracker_reset``   the tracker's connection reset (its bridge died)
``alarm``           the controller raises an E-STOP
==================  ==========================================================================

Measured from outside: how the cycle ended (its reason and safe state, or an exception, or a
hang past its timeout), a false pass (converged, the true error outside the tolerance at that
instant), the arm at rest and DPM tracking ended once the cell has run on for `SETTLE`
seconds (the controller's own protections: a lost RMI session aborts its motion, the TP
program's watchdog ends tracking when the PC falls silent), and the run recorded.
"""

from __future__ import annotations

import tempfile
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import product

import numpy as np
from numpy.typing import NDArray

from engine.bench.dpc import ROBOTS, TOLERANCE, initial_error
from engine.cell.description import IoMap
from engine.dpc.records import TO_MM_DEG, write_run
from engine.errors import InputError
from engine.faults.wire_proxy import FaultProxy, UdpFaultProxy
from engine.sim.experiment import CellRun, Experiment, resolved_settings
from engine.sim.truth_source import CellTruth, TruthSample
from engine.wire.connect import Endpoint, controller_link
from engine.wire.serve import CellServer, Ports
from engine.wire.tracker_stream import TcpTrackerStream

WIRE_FAULTS = (
    "none",
    "reset",
    "restart",
    "late",
    "stall",
    "tracker_late",
    "tracker_reset",
    "alarm",
)
# The links a cycle runs over: DPM's offsets by SNPX or streamed by Stream Motion, or the PR
# mode over RMI alone (RMI carries everything but the offsets in all three).
LINKS = ("snpx", "stream-motion", "rmi")
ALGORITHM = "best"
SETTLE = 5.0  # [s] the cell runs on after the end before its state is read
HANG = 30.0  # [s] past the cycle's own timeout, on the wall clock: a hang
CONCURRENT = 2


class _LockedTruth(CellTruth):
    """The served cell's truth, read under the peer's lock (its thread advances it)."""

    def __init__(self, server: CellServer) -> None:
        super().__init__(server.cell)
        self.lock = server.peer.lock

    def sample(self) -> TruthSample:
        with self.lock:
            return super().sample()

    def trical_read(self) -> NDArray[np.float64]:
        with self.lock:
            return super().trical_read()


@dataclass
class _Served:
    """A cell served behind proxies: where the PC connects."""

    server: CellServer
    rmi: FaultProxy
    session: FaultProxy
    snpx: FaultProxy
    stream: UdpFaultProxy
    tracker: FaultProxy

    @classmethod
    def start(cls, exp: Experiment) -> _Served:
        session = FaultProxy(("127.0.0.1", 1))  # its target set once the server has a port
        server = CellServer(exp.cell, ports=Ports(0, 0, 0, 0, 0, 0), advertise=session.port)
        session.target = ("127.0.0.1", server.rmi.session_port)
        return cls(
            server,
            FaultProxy(("127.0.0.1", server.rmi.port)),
            session,
            FaultProxy(("127.0.0.1", server.snpx.port)),
            UdpFaultProxy(("127.0.0.1", server.stmo.port)),
            FaultProxy(("127.0.0.1", server.tracker.port)),
        )

    @property
    def controller(self) -> tuple[FaultProxy, ...]:
        return (self.rmi, self.session, self.snpx)

    def close(self) -> None:
        for proxy in (*self.controller, self.tracker):
            proxy.close()
        self.stream.close()
        self.server.close()


def _inject(fault: str, served: _Served, rng: np.random.Generator) -> None:
    """The fault, at once (called at its instant on a thread of its own)."""
    if fault == "reset":
        for proxy in served.controller:
            proxy.reset()
    elif fault == "restart":
        served.server.restart_controller(1.0)
        served.session.target = ("127.0.0.1", served.server.rmi.session_port)
    elif fault in ("late", "tracker_late"):
        late: list[FaultProxy | UdpFaultProxy] = (
            [*served.controller, served.stream] if fault == "late" else [served.tracker]
        )
        delay = float(rng.uniform(0.05, 0.3) if fault == "late" else rng.uniform(0.1, 0.5))
        for each in late:
            each.delay = delay
        time.sleep(2.0)
        for each in late:
            each.delay = 0.0
    elif fault == "stall":
        seconds = float(rng.uniform(0.5, 3.0))
        for proxy in served.controller:
            proxy.stall(seconds)
        served.stream.drop(seconds)  # UDP: lost, not late
    elif fault == "tracker_reset":
        served.tracker.reset()
    elif fault == "alarm":
        with served.server.peer.lock:
            served.server.cell.controller.estop()


def _links(exp: Experiment, served: _Served, via: str) -> CellRun:
    spec = exp.spec
    at = "127.0.0.1"
    arm = exp.cell.nominal
    rmi = Endpoint("rmi", at, served.rmi.port)
    dpm = {"snpx": served.snpx.port, "stream-motion": served.stream.port}.get(via)
    link = controller_link(spec, arm, rmi, None if dpm is None else Endpoint(via, at, dpm))
    link.connect()
    stream = TcpTrackerStream(
        at, served.tracker.port, rate=spec.tracker.rate, latency=spec.tracker.latency
    )
    run = CellRun(spec, link, stream, _LockedTruth(served.server))
    run.taught, run.T_W_T_true = exp.taught, exp.T_W_T_true
    run.closers += [link.close, stream.close]
    return run


def wire_fault_trial(fault: str, robot: str, via: str, seed: int) -> dict:
    """One run of the wire's suite over ``via`` (one of `LINKS`; see the module)."""
    mode = "pr" if via == "rmi" else "dpm"
    rng = np.random.default_rng([seed, 29, WIRE_FAULTS.index(fault)])
    exp = Experiment(robot, seed=seed, robot_seed=1000 + seed)
    e0 = initial_error(ROBOTS[robot], np.random.default_rng([seed, 17]))
    settings, facts = resolved_settings(exp.spec, mode, ALGORITHM, None)
    exp.teach()
    exp.move_away(e0)
    served = _Served.start(exp)
    out: dict = {"fault": fault, "robot": robot, "link": via, "seed": seed}
    try:
        run = _links(exp, served, via)
        box: dict = {}

        def cycle() -> None:
            try:
                result = run.correct(settings, facts)
                with served.server.peer.lock:
                    box["true"] = run.true_error() * TO_MM_DEG
                box["result"] = result
                box["report"] = run.report(
                    result, settings, algorithm=ALGORITHM, initial_error_mmdeg=e0
                )
            except BaseException:
                box["traceback"] = traceback.format_exc()

        worker = threading.Thread(target=cycle, daemon=True)
        t0 = time.monotonic()
        worker.start()
        if fault != "none":
            time.sleep(float(rng.uniform(0.05, 0.6)))  # within the cycle (about 1-3 s)
            threading.Thread(target=_inject, args=(fault, served, rng), daemon=True).start()
        worker.join(timeout=settings.timeout + HANG)
        out |= _outcome(box, worker.is_alive(), time.monotonic() - t0)
        time.sleep(SETTLE)
        out |= _cell_state(served.server, exp.spec.controller.io)
        run.close()
    finally:
        served.close()
    return out


def _outcome(box: dict, hung: bool, wall: float) -> dict:
    if hung:
        return {"hang": True, "wall_s": round(wall, 2)}
    if "traceback" in box:
        return {"traceback": box["traceback"].splitlines()[-1], "wall_s": round(wall, 2)}
    result, report = box["result"], box["report"]
    inside = bool(np.all(np.abs(box["true"]) <= TOLERANCE))
    with tempfile.TemporaryDirectory() as root:
        record = report.pop("record")
        try:
            write_run(root, report, record.arrays())
            recorded = True
        except Exception:
            recorded = False
    return {
        "reason": result.reason,
        "converged": result.converged,
        "false_pass": bool(result.converged and not inside),
        "safe_state": result.safe_state,
        "recorded": recorded,
        "wall_s": round(wall, 2),
    }


def _cell_state(server: CellServer, io: IoMap) -> dict:
    with server.peer.lock:
        ctl = server.cell.controller
        return {
            "at_rest": not ctl.moving,
            "dpm_off": not ctl.dpm.enabled,
            "handshake_clear": not any(ctl.di.get(n, False) for n in (io.di_start, io.di_finish)),
        }


def bench_wire_faults(
    trials: int,
    *,
    robots: tuple[str, ...] = tuple(ROBOTS),
    links: tuple[str, ...] = LINKS,
    faults: tuple[str, ...] = WIRE_FAULTS,
) -> dict:
    """The suite: ``trials`` runs of each fault class on each robot and link (see the
    module); ``met`` when no run passed falsely, raised, hung, left the arm moving or DPM
    tracking on, or went unrecorded."""
    unknown = [f for f in faults if f not in WIRE_FAULTS]
    if unknown:
        raise InputError(f"wire fault {unknown[0]!r} unknown; allowed: {', '.join(WIRE_FAULTS)}")
    cases = [(f, r, v, k) for f, r, v in product(faults, robots, links) for k in range(trials)]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(CONCURRENT) as pool:
        runs = list(pool.map(lambda c: wire_fault_trial(*c), cases))
    rows: list[dict] = []
    for f, v in product(faults, links):
        mine = [r for r in runs if r["fault"] == f and r["link"] == v]
        rows.append(
            {
                "fault": f,
                "link": v,
                "runs": len(mine),
                "converged": sum(bool(r.get("converged")) for r in mine),
                "false_passes": sum(bool(r.get("false_pass")) for r in mine),
                "tracebacks": sum("traceback" in r for r in mine),
                "hangs": sum(bool(r.get("hang")) for r in mine),
                "left_moving": sum(not r["at_rest"] for r in mine),
                "dpm_left_on": sum(not r["dpm_off"] for r in mine),
                "recorded": sum(bool(r.get("recorded")) for r in mine),
                "reasons": sorted(
                    {str(r.get("reason") or r.get("traceback") or "hang") for r in mine}
                ),
            }
        )
    totals: dict[str, int] = {
        k: sum(int(row[k]) for row in rows)
        for k in (
            "runs",
            "false_passes",
            "tracebacks",
            "hangs",
            "left_moving",
            "dpm_left_on",
            "recorded",
        )
    }
    return {
        "item": "bench faults --transport wire",
        "trials": trials,
        "rows": rows,
        "totals": totals,
        "met": totals["false_passes"] == 0
        and totals["tracebacks"] == 0
        and totals["hangs"] == 0
        and totals["left_moving"] == 0
        and totals["dpm_left_on"] == 0
        and totals["recorded"] == totals["runs"],
        "wall_s": round(time.perf_counter() - t0, 1),
    }
