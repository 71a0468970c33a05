"""Waiting in tests for a state another thread or process reaches, with a deadline."""

from __future__ import annotations

import time
from collections.abc import Callable


def until(condition: Callable[[], bool], timeout: float, poll: float = 0.01) -> None:
    """Return once ``condition()`` holds; fail the test if it does not within ``timeout`` s."""
    t_end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < t_end, "condition not reached"
        time.sleep(poll)
