"""A live session on a cell: commands in, snapshots out (what the HMI drives), on the simulated
cell in this process or on a cell over the network."""

from engine.session.backend import Backend, NetworkBackend, SimBackend
from engine.session.history import RunEntry, RunHistory, RunView
from engine.session.session import Session
from engine.session.snapshot import (
    BackendView,
    Event,
    FramesView,
    MetrologyView,
    ModelView,
    Plots,
    Snapshot,
    TaughtView,
    TruthView,
)
from engine.session.worker import CommandWorker, SessionBusy

__all__ = [
    "Backend",
    "BackendView",
    "CommandWorker",
    "Event",
    "FramesView",
    "MetrologyView",
    "ModelView",
    "NetworkBackend",
    "Plots",
    "RunEntry",
    "RunHistory",
    "RunView",
    "Session",
    "SessionBusy",
    "SimBackend",
    "Snapshot",
    "TaughtView",
    "TruthView",
]
