"""A numeric field: a text input whose value in force is what `hmi.inputs.parse` accepted.

viser's number inputs coerce what is typed in the browser ("1e9" arrives as 19), so every
number is typed as text and parsed on the server. Typing changes nothing; the field is
*committed* when the operator presses Enter in it (its own form's submit) or runs a command
that reads it. A commit parses the text strictly, then (for a setting) applies it to the
engine; a refusal of either is a notification naming the field, what was typed and what is
allowed, and the field shows the value in force again.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from engine.errors import DpcError
from hmi.inputs import Spec, format_value, parse

if TYPE_CHECKING:
    from hmi.app import Hmi


class Field:
    """One numeric field of a panel.

    Args:
        app: The HMI (its GUI, control token and notifications).
        spec: What the field accepts; its label is the widget's.
        value: The value in force at the start.
        on_commit: Called once a new value is in force (it reads `value`); raising
            `DpcError` or `ValueError` refuses the value (a setting the engine refuses).
        anyone: Every browser may edit it, not only the one in control.
        hint: The widget's tooltip.
    """

    def __init__(
        self,
        app: Hmi,
        spec: Spec,
        value: Any,
        *,
        on_commit: Callable[[], None] | None = None,
        anyone: bool = False,
        hint: str | None = None,
    ) -> None:
        gui = app.server.gui
        self.app, self.spec, self.value = app, spec, value
        self._text = format_value(value, per_axis=spec.per_axis)  # of the value in force
        self._shown: Any = value  # the engine's value last shown (`show`)
        with gui.add_form(None) as form:  # Enter in the field submits its form: a commit
            self.handle = gui.add_text(spec.label, self._text, hint=hint)
        self._on_commit, self.anyone = on_commit, anyone
        self._lock = threading.Lock()
        app.listen(self.handle.on_update, self._typed)
        app.listen(form.on_submit, self._entered)
        app.fields[spec.label] = self

    @property
    def text(self) -> str:
        """The text of the value in force."""
        return self._text

    def _may_edit(self, event: Any) -> bool:
        return self.anyone or self.app.token.holds(event.client_id)

    def _typed(self, event: Any) -> None:
        if event.client is None or self._may_edit(event):
            return  # the HMI's own write, or an edit in progress
        self.app.refuse_watcher(event.client)
        self._put(self._text)

    def _entered(self, event: Any) -> None:
        if event.client is None:
            return
        if self._may_edit(event):
            self.commit(event.client)
        else:
            self.app.refuse_watcher(event.client)
            self._put(self._text)

    def commit(self, client: Any) -> bool:
        """Put what the field shows in force (for ``client``, who is told of a refusal);
        True if it is in force."""
        with self._lock:
            text = self.handle.value
            if text == self._text:
                return True
            previous = self.value
            try:
                self.value = parse(self.spec, text)
                if self._on_commit is not None:
                    self._on_commit()
            except (DpcError, ValueError) as e:
                self.value = previous
                self._put(self._text)
                reason = str(e)
                if not reason.startswith(self.spec.label):  # the engine's words
                    reason = f"{self.spec.label}: {text!r} refused: {reason}"
                self.app.notify(client, "Refused", reason, "red")
                return False
            self._text = text
            return True

    def show(self, value: Any) -> None:
        """Show the engine's ``value`` (put in force) when it changed since it was last shown,
        so that a refresh does not overwrite an edit in progress."""
        with self._lock:
            if _same(value, self._shown):
                return
            self._shown = self.value = value
            self._text = format_value(value, per_axis=self.spec.per_axis)
            self._put(self._text)

    def _put(self, text: str) -> None:
        self.handle.value = text  # type: ignore[misc]  # viser's setter, untyped

    def forget(self) -> None:
        """The next `show` writes whatever the engine's value is."""
        with self._lock:
            self._shown = object()


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b) and type(a) is type(b)
    except (TypeError, ValueError):
        return False
