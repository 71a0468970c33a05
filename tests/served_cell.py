"""``dpc sim serve`` as a process of its own on free loopback ports, for the tests that point
the engine's commands at it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from engine.bench.wire import FREE_PORTS

DPC = [sys.executable, "-m", "engine.cli.main"]


@contextmanager
def served(*args: str) -> Iterator[dict[str, int]]:
    """The cell served with ``args``; its ports as it prints them. SIGTERM at the end must
    stop it cleanly (exit 0)."""
    proc = subprocess.Popen(
        [*DPC, "sim", "serve", *FREE_PORTS, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line, proc.stderr.read() if proc.stderr else "dpc sim serve printed nothing"
        yield json.loads(line)
    finally:
        proc.send_signal(signal.SIGTERM)
        status = proc.wait(timeout=30)
        assert status == 0, proc.stderr.read() if proc.stderr else status
