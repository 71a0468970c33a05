"""Fault injection at the two hardware boundaries: wrappers for any robot link and tracker
stream, the faults they inject, the watchdog, and the suite's fault classes."""

from __future__ import annotations

from engine.faults.catalogue import FAULT_CLASSES, Draw, Hooks, Window
from engine.faults.link import FaultyLink, LinkObserver
from engine.faults.plan import (
    Backwards,
    Corrupt,
    Drop,
    Dropout,
    Event,
    Fault,
    FaultSchedule,
    Frozen,
    Hang,
    LinkTimeout,
    Occlusion,
    Outlier,
    Rewrite,
    Stall,
    Stuck,
    Watchdog,
)
from engine.faults.stream import FaultyStream

__all__ = [
    "FAULT_CLASSES",
    "Backwards",
    "Corrupt",
    "Draw",
    "Drop",
    "Dropout",
    "Event",
    "Fault",
    "FaultSchedule",
    "FaultyLink",
    "FaultyStream",
    "Frozen",
    "Hang",
    "Hooks",
    "LinkObserver",
    "LinkTimeout",
    "Occlusion",
    "Outlier",
    "Rewrite",
    "Stall",
    "Stuck",
    "Watchdog",
    "Window",
]
