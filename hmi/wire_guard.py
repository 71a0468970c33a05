"""The wire's gate: every message a browser sends is checked before viser 1.1.1 handles it.

viser applies what a client sends to the widget it names, and broadcasts it to every browser,
before any callback of ours runs; it keeps the last value of each widget for the browsers that
connect later. A value it cannot serialise (an integer beyond 64 bits: "1e30" typed into an
integer field becomes one) then breaks the broadcast: every browser is disconnected and every
new one gets no GUI, no E-STOP. A property other than ``value`` (``visible``, ``label``) would
hide or rename a widget for everyone; a gizmo pose of text would reach every scene.

So the gate lets through only the messages a browser of this HMI sends, in the shape it sends
them: a widget's ``value`` of the widget's own kind (a button: pressed; a dropdown or button
group: one of its options; a checkbox: true or false; a text: text of at most `TEXT_MAX`
characters), for a widget that is enabled and shown; a form's submit or dirty mark; the
gizmo's drag with a finite pose. Anything else is dropped: the sender is told why (at most
once a second), and the widget it edited is sent the value in force again. Who may command
is not the gate's business (`Hmi.command` is); the share-URL tunnel is refused here.

This relies on viser's private dispatch (``_handle_incoming_message`` and the registries of
inputs, forms and gizmos); viser is pinned, and this module is where that is known.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages as msg

from hmi.inputs import TEXT_MAX

NOTICE_PERIOD = 1.0  # [s] at most one refusal notice a browser per this
GIZMO_REACH = 100.0  # [m] a gizmo dragged farther than this from the origin is no drag
Notify = Callable[[Any, str, str, str], None]  # (client, title, body, colour)

_GIZMO_MESSAGES = (
    msg.TransformControlsUpdateMessage,
    msg.TransformControlsDragStartMessage,
    msg.TransformControlsDragEndMessage,
)
_SHARE_MESSAGES = (msg.ShareUrlRequest, msg.ShareUrlDisconnect)
# Handled by each browser's own connection (its camera, its answers), never at this level:
# passed on, which does nothing here.
_PER_CONNECTION = (
    msg.ViewerCameraMessage,
    msg.GetRenderResponseMessage,
    msg.LocalStorageGetItemResponseMessage,
)


def _finite(values: object, n: int) -> bool:
    return (
        isinstance(values, tuple)
        and len(values) == n
        and all(isinstance(v, float) and math.isfinite(v) for v in values)
    )


def value_refusal(handle: Any, value: object) -> str | None:
    """Why ``value`` is not one ``handle``'s widget sends (None: it is)."""
    if isinstance(handle, viser.GuiButtonHandle):
        return None if value is True else "a button is only pressed"
    if isinstance(handle, viser.GuiButtonGroupHandle | viser.GuiDropdownHandle):
        if isinstance(value, str) and value in handle.options:
            return None
        return f"allowed one of {', '.join(handle.options)}"
    if isinstance(handle, viser.GuiCheckboxHandle):
        return None if isinstance(value, bool) else "allowed true or false"
    if isinstance(handle, viser.GuiTextHandle):
        if isinstance(value, str) and len(value) <= TEXT_MAX:
            return None
        return f"allowed text of at most {TEXT_MAX} characters"
    return "this HMI takes no input from this widget"


class WireGuard:
    """Installed on a server, checks each message of every browser before viser sees it."""

    def __init__(self, server: viser.ViserServer, notify: Notify) -> None:
        self.server, self._notify = server, notify
        self._ws = server._websock_server
        for kind in _SHARE_MESSAGES:  # viser's tunnel handlers: the tunnel is never started
            self._ws._incoming_handlers.pop(kind, None)
        self._inner = self._ws._handle_incoming_message
        # An instance attribute in front of the method viser calls for every message (mypy
        # forbids assigning to a method, hence setattr).
        setattr(self._ws, "_handle_incoming_message", self._dispatch)  # noqa: B010
        self._noticed: dict[int, float] = {}
        self.notice_period = NOTICE_PERIOD  # [s]
        self._lock = threading.Lock()
        self.refused = 0  # messages dropped so far
        self.failed = 0  # messages viser failed on (a bug here or in viser)

    async def _dispatch(self, client_id: Any, message: Any) -> None:
        try:
            reason = self.refusal(message)
        except Exception as e:  # a check that cannot read the message: it is not one we take
            reason = f"unreadable message ({type(e).__name__})"
        if reason is not None:
            self._refuse(client_id, message, reason)
            return
        try:
            await self._inner(client_id, message)
        except Exception:
            traceback.print_exc(file=sys.stderr)
            with self._lock:
                self.failed += 1
            self._tell(client_id, "Error", f"{type(message).__name__} failed on the server")

    def refusal(self, message: Any) -> str | None:
        """Why ``message`` is dropped (None: viser handles it)."""
        if isinstance(message, msg.GuiUpdateMessage):
            return self._gui_update(message)
        if isinstance(message, msg.GuiFormSubmitMessage | msg.GuiFormDirtyMessage):
            form = self.server.gui._container_handle_from_uuid.get(message.uuid)
            return None if isinstance(form, viser.GuiFormHandle) else "no such form"
        if isinstance(message, _GIZMO_MESSAGES):
            return self._gizmo(message)
        if isinstance(message, _PER_CONNECTION):
            return None
        if isinstance(message, _SHARE_MESSAGES):
            return (
                "sharing this HMI through a public URL is disabled: anyone with the link "
                "could take control of the cell"
            )
        return f"{type(message).__name__} is not a message this HMI takes"

    def _gui_update(self, message: msg.GuiUpdateMessage) -> str | None:
        uuid, updates = message.uuid, message.updates
        handle = self._input(uuid)
        if handle is None:
            return "no such input"
        label = getattr(handle, "label", "") or "this widget"
        if not isinstance(updates, dict) or list(updates) != ["value"]:
            return f"{label}: only its value is set from a browser"
        if getattr(handle, "disabled", False) or not getattr(handle, "visible", True):
            return f"{label} is not available now"
        why = value_refusal(handle, updates["value"])
        return None if why is None else f"{label}: {why}"

    def _input(self, uuid: object) -> Any:
        if not isinstance(uuid, str):
            return None
        handle = self.server.gui._gui_input_handle_from_uuid.get(uuid)
        return None if handle is None or handle._impl.removed else handle

    def _gizmo(self, message: Any) -> str | None:
        gizmos = self.server.scene._handle_from_transform_controls_name
        if not isinstance(message.name, str) or message.name not in gizmos:
            return "no such gizmo"
        if not isinstance(message.owner, str):
            return "malformed gizmo message"
        if isinstance(message, msg.TransformControlsUpdateMessage):
            q, p = message.wxyz, message.position
            if not (_finite(q, 4) and 0.5 < math.hypot(*q) < 2.0):
                return "a gizmo orientation is four finite numbers of a unit quaternion"
            if not (_finite(p, 3) and math.hypot(*p) <= GIZMO_REACH):
                return f"a gizmo position is three finite numbers within {GIZMO_REACH:g} m"
        return None

    def _refuse(self, client_id: int, message: Any, reason: str) -> None:
        with self._lock:
            self.refused += 1
        self._tell(client_id, "Refused", reason)
        if isinstance(message, msg.GuiUpdateMessage):
            handle = self._input(message.uuid)
            if handle is not None and not isinstance(handle, viser.GuiButtonHandle):
                client = self.server.get_clients().get(client_id)
                if client is not None:  # the sender's widget shows the value in force again
                    client._websock_connection.queue_message(
                        msg.GuiUpdateMessage(message.uuid, {"value": handle.value})
                    )

    def _tell(self, client_id: int, title: str, body: str) -> None:
        client = self.server.get_clients().get(client_id)
        if client is None:  # not connected yet, or gone
            return
        now = time.monotonic()
        with self._lock:
            if now - self._noticed.get(client_id, -math.inf) < self.notice_period:
                return
            self._noticed[client_id] = now
        self._notify(client, title, body, "red")
