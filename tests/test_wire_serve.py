"""``dpc sim serve`` as its own process, and ``dpc run`` pointed at it over loopback: the cell
served on the ports it prints, a correction cycle converging through RMI and the tracker's
stream (the true error from the truth port), and SIGTERM ending it cleanly."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from served_cell import DPC, served

from engine.bench.wire import FREE_PORTS


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*DPC, "run", "--no-record", "--json", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("link", ["rmi", "snpx", "stream-motion"])
def test_a_cycle_over_the_wire_converges_onto_the_true_pose(link: str) -> None:
    with served("--robot", "lrmate200ic", "--seed", "4") as ports:
        assert set(ports) == {"rmi", "rmi_session", "snpx", "stream_motion", "tracker", "truth"}
        assert all(0 < p < 65536 for p in ports.values())
        port = ports["stream_motion" if link == "stream-motion" else "snpx"]
        dpm = [] if link == "rmi" else ["--dpm", f"{link}://127.0.0.1:{port}"]
        run = _run(
            "--mode",
            "pr" if link == "rmi" else "dpm",
            *dpm,
            "--controller",
            f"rmi://127.0.0.1:{ports['rmi']}",
            "--tracker",
            f"tcp://127.0.0.1:{ports['tracker']}",
            "--truth",
            f"tcp://127.0.0.1:{ports['truth']}",
        )
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["converged"], report["reason"]
    assert report["safe_state"] == "at rest"
    true = np.abs(report["final_error_true"])
    assert np.all(true <= 0.050), true  # the verdict holds on the truth
    assert report["trical_mm"] is not None


def test_bad_addresses_and_modes_are_refused_before_anything_connects() -> None:
    cases = [
        (["--controller", "rmi://127.0.0.1:16001"], "needs both --controller and --tracker"),
        (["--controller", "http://x", "--tracker", "tcp://h:1"], "allowed rmi://HOST"),
        (["--controller", "rmi://h:99999", "--tracker", "tcp://h:1"], "--controller"),
        (["--controller", "rmi://h", "--tracker", "tcp://h"], "a port 1..65535 is needed"),
        (["--controller", "rmi://h", "--tracker", "tcp://h:1", "--mode", "dpm"], "--dpm snpx"),
        (["--controller", "rmi://h", "--tracker", "tcp://h:1", "--dpm", "tcp://h"], "snpx://"),
        (["--controller", "rmi://h", "--tracker", "tcp://h:1", "--insert"], "in process only"),
    ]
    for args, message in cases:
        run = _run(*args, timeout=30)
        assert run.returncode == 2 and message in run.stderr, (args, run.stderr)


def test_a_cell_that_is_not_there_is_named_and_a_taken_port_too() -> None:
    run = _run(
        "--mode", "pr", "--controller", "rmi://127.0.0.1:9", "--tracker", "tcp://127.0.0.1:9"
    )
    assert run.returncode == 2 and "--controller rmi://127.0.0.1:9" in run.stderr
    with served() as ports:
        taken = subprocess.run(
            [*DPC, "sim", "serve", *FREE_PORTS[:-2], "--truth-port", str(ports["truth"])],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert taken.returncode == 2 and "cannot listen" in taken.stderr


@pytest.mark.parametrize("value", ["-1", "65536", "x"])
def test_serve_refuses_a_port_that_is_not_one(value: str) -> None:
    run = subprocess.run(
        [*DPC, "sim", "serve", "--tracker-port", value], capture_output=True, text=True, timeout=30
    )
    assert run.returncode == 2 and "--tracker-port" in run.stderr
