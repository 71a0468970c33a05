"""One browser at a time commands the cell: the control token (who holds it, taking it, giving
it up when that browser goes away)."""

from __future__ import annotations

import threading


class ControlToken:
    """Which client (viser client id) holds control; None when no one does."""

    def __init__(self) -> None:
        self._holder: int | None = None
        self._lock = threading.Lock()

    @property
    def holder(self) -> int | None:
        return self._holder

    def holds(self, client_id: int | None) -> bool:
        return client_id is not None and client_id == self._holder

    def take(self, client_id: int) -> int | None:
        """Give control to ``client_id``; returns who held it before."""
        with self._lock:
            previous, self._holder = self._holder, client_id
            return previous

    def release(self, client_id: int) -> bool:
        """``client_id`` gives control up (or went away); True if it held it."""
        with self._lock:
            if self._holder == client_id:
                self._holder = None
                return True
            return False
