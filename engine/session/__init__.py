"""A live session on the simulated cell: commands in, snapshots out (what the HMI drives)."""

from engine.session.history import RunEntry, RunHistory
from engine.session.session import Session, SessionBusy
from engine.session.snapshot import Event, ModelView, Plots, Snapshot, TaughtView

__all__ = [
    "Event",
    "ModelView",
    "Plots",
    "RunEntry",
    "RunHistory",
    "Session",
    "SessionBusy",
    "Snapshot",
    "TaughtView",
]
