"""``dpc hmi``'s arguments (`hmi.cli`): loopback unless told otherwise, a port in range, a
host this machine has; each refusal an argparse-style error, exit status 2, no traceback."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

import hmi.app
from engine.cli.main import main
from hmi.cli import is_loopback, port_number


def _dpc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "engine.cli.main", "hmi", *args],
        capture_output=True,
        text=True,
        timeout=60,  # a refusal comes at once: a hang fails here
    )


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (("--port", "99999"), "port 99999 out of range; allowed 0 to 65535"),
        (("--port", "-1"), "port -1 out of range"),
        (("--port", "80.5"), "port '80.5' is not a whole number"),
        (("--host", "0.0.0.0"), "--host 0.0.0.0 is not loopback"),
        (("--host", "192.0.2.7"), "add --allow-remote"),
    ],
)
def test_a_refused_argument_exits_2_without_traceback(args: tuple[str, ...], said: str) -> None:
    """The port's range and a host other than loopback without --allow-remote are refused
    before anything starts."""
    done = _dpc(*args)
    assert done.returncode == 2
    assert said in done.stderr and "Traceback" not in done.stderr
    assert "usage: dpc hmi" in done.stderr


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (("--controller", "rmi://127.0.0.1:1"), "needs both --controller and --tracker"),
        (("--truth", "tcp://127.0.0.1:1"), "needs both --controller and --tracker"),
        (("--controller", "http://x", "--tracker", "tcp://h:1"), "allowed rmi://HOST[:PORT]"),
        (
            ("--controller", "rmi://127.0.0.1:1", "--tracker", "tcp://127.0.0.1:2"),
            "--controller rmi://127.0.0.1:1: ConnectionRefusedError",
        ),
    ],
)
def test_a_cell_over_the_network_is_checked_and_named(args: tuple[str, ...], said: str) -> None:
    """An incomplete or malformed address, or a cell not there, exits 2 naming which."""
    done = _dpc("--port", "0", *args)
    assert done.returncode == 2, done.stderr
    assert said in done.stderr and "Traceback" not in done.stderr


def test_a_host_this_machine_does_not_have_exits_2() -> None:
    """viser would retry 1000 ports on it and then wait for ever: refused at once."""
    done = _dpc("--host", "192.0.2.7", "--allow-remote", "--port", "0")  # TEST-NET-1
    assert done.returncode == 2
    assert "cannot serve on host '192.0.2.7'" in done.stderr and "Traceback" not in done.stderr


def test_allow_remote_serves_and_warns(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """With --allow-remote the HMI serves on the host asked, and stderr says that anyone who
    reaches the port can take control."""
    served: list[tuple] = []
    monkeypatch.setattr(hmi.app, "serve", lambda *a, **k: served.append((a, k)))
    assert main(["hmi", "--host", "0.0.0.0", "--allow-remote", "--port", "0"]) == 0
    assert served and served[0][0][1:] == ("0.0.0.0", 0)
    err = capsys.readouterr().err
    assert "not loopback" in err and "can take control of the cell" in err
    served.clear()
    assert main(["hmi", "--port", "8081"]) == 0  # loopback: no warning
    assert served[0][0][1:] == ("127.0.0.1", 8081) and capsys.readouterr().err == ""


def test_loopback_and_ports() -> None:
    """Loopback is localhost, 127.0.0.0/8 and ::1; a port is 0 to 65535."""
    assert all(is_loopback(h) for h in ("localhost", "LOCALHOST", "127.0.0.1", "127.8.9.1", "::1"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.2", "example.org", ""))
    assert port_number("0") == 0 and port_number("65535") == 65535
    for bad in ("65536", "1e3", " ", "0x50"):
        with pytest.raises(argparse.ArgumentTypeError, match="port"):
            port_number(bad)
