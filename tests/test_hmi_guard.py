"""The wire's gate (`hmi.wire_guard`): nothing a browser sends takes the HMI down, and every
browser keeps its E-STOP. Driven through the wire (`hmi.wire_client`), seeded."""

from __future__ import annotations

import random
from collections.abc import Callable

import msgspec
import pytest
import viser
from waiting import until

from hmi.app import Hmi
from hmi.wire_client import WireClient
from hmi.wire_fuzz import fuzz, widgets
from hmi.wire_guard import WireGuard


def _client(app: Hmi) -> WireClient:
    c = WireClient(app.server.get_port())
    c.markdown_containing("Browser ")  # counted as connected by the HMI
    return c


def _until(condition: Callable[[], bool], timeout: float = 120.0) -> None:
    until(condition, timeout)


def _labels(c: WireClient) -> set[str]:
    """The labels of every GUI element a client was sent at connection."""
    return {
        str(m["props"]["label"])
        for m in c.messages()
        if m["type"].startswith("Gui")
        and isinstance(m.get("props"), dict)
        and "label" in m["props"]
    }


def _estop_works(app: Hmi) -> None:
    """A browser that connects now gets the full GUI and its E-STOP stops the cell."""
    c = _client(app)
    try:
        c.gui("E-STOP", "GuiButtonMessage")
        c.click("E-STOP")
        _until(lambda: "SRVO-001" in str(app.session.snapshot().alarm))
    finally:
        c.close()


def test_the_fuzzed_widgets_leave_every_browser_its_estop(hmi: Hmi) -> None:
    """Every widget sent values of every kind, properties, forms, gizmo poses and foreign
    messages, from a watcher and from the holder: no callback and no viser handler fails, the
    two browsers stay connected, and a new one gets the full GUI and an E-STOP that works."""
    watcher, holder = _client(hmi), _client(hmi)
    try:
        holder.click("Take control")
        _until(lambda: hmi.token.holder is not None)
        reference = _labels(watcher)
        assert {"E-STOP", "Run #", "Seed", "Step [mm]", "Kp (X…R)"} <= reference
        assert len(widgets(watcher)) >= 40
        sent = fuzz(watcher, random.Random(11), press=True, spare=("Take control", "E-STOP"))
        sent += fuzz(holder, random.Random(12), press=False)
        # Each connection's messages are served in order, the two connections side by side:
        # an entry taken says that its sender's fuzz is all served, not the other's. So the
        # holder's first (its fuzz ends), then the watcher's (its own), then the holder's
        # again, which nothing left of either fuzz can overwrite.
        for c, run in ((holder, "8"), (watcher, "7"), (holder, "8")):
            c.enter("Run #", run)
            _until(lambda run=run: hmi.result.run.value == int(run))
        assert hmi.session.wait_idle(timeout=60.0)
        assert hmi.guard.refused > sent // 2 and hmi.guard.failed == 0
        assert hmi.errors == []
        assert hmi.server._share_tunnel is None  # the share request was not served
        fresh = _client(hmi)
        try:
            _until(lambda: _labels(fresh) >= reference)
        finally:
            fresh.close()
        _estop_works(hmi)
        watcher.markdown_containing("ALARM SRVO")  # the fuzzers' connections still serve
        holder.click("Reset alarm")
        _until(lambda: hmi.session.snapshot().alarm is None)
    finally:
        watcher.close()
        holder.close()


@pytest.mark.parametrize(
    ("label", "value"),
    [("Run #", 1e30), ("Seed", 1e20), ("Run #", 2**64 - 1), ("E-STOP", False)],
)
def test_a_value_of_the_wrong_kind_is_refused_on_the_wire(
    hmi: Hmi, label: str, value: object
) -> None:
    """The number that once disconnected every browser (viser's broadcast could not serialise
    it) is refused with a notification; the widget keeps its value; E-STOP still works."""
    c = _client(hmi)
    try:
        before = c.value_of(label)
        c.set_value(label, value)
        body = c.wait_for(lambda m: m["type"] == "NotificationShowMessage")["props"]["body"]
        assert body.startswith(f"{label}: ")
        assert c.value_of(label) == before
        _estop_works(hmi)
    finally:
        c.close()


def test_a_property_a_browser_never_sets_is_refused(hmi: Hmi) -> None:
    """Hiding or renaming E-STOP from a browser is refused: every browser keeps it."""
    c = _client(hmi)
    try:
        uuid = c.gui("E-STOP", "GuiButtonMessage")["uuid"]
        c.send("GuiUpdateMessage", uuid=uuid, updates={"visible": False})
        c.send("GuiUpdateMessage", uuid=uuid, updates={"label": "nothing"})
        _until(lambda: hmi.guard.refused >= 2)
        assert hmi.estop.visible and hmi.estop.label == "E-STOP"
        assert not c.updates_of(uuid, "visible") and not c.updates_of(uuid, "label")
    finally:
        c.close()


def test_a_share_url_request_is_refused(hmi: Hmi, monkeypatch: pytest.MonkeyPatch) -> None:
    """viser's share tunnel is never started, whoever asks: the request is refused with a
    notification that says why."""
    asked: list[bool] = []
    monkeypatch.setattr(hmi.server, "request_share_url", lambda *a, **k: asked.append(True))
    c = _client(hmi)
    try:
        c.click("Take control")
        _until(lambda: hmi.token.holder is not None)
        hmi.guard.notice_period = 0.0  # every refusal told, not one a second
        c.send("ShareUrlRequest")
        notice = c.wait_for(
            lambda m: m["type"] == "NotificationShowMessage" and "public URL" in m["props"]["body"]
        )
        assert notice["props"]["title"] == "Refused"
        assert not asked and hmi.server._share_tunnel is None
        ws = hmi.server._websock_server
        assert not ws._incoming_handlers.get(viser._messages.ShareUrlRequest)
    finally:
        c.close()


def test_a_message_viser_cannot_decode_ends_only_its_sender(hmi: Hmi) -> None:
    """Bytes that are no message, an unknown type, a missing field or text in a field of
    numbers close that one connection; the other browser goes on and a new one is served."""
    other = _client(hmi)
    try:
        for raw in (
            b"\xc1not msgpack",
            msgspec.msgpack.encode({"type": "NoSuchMessage"}),
            msgspec.msgpack.encode({"type": "GuiUpdateMessage"}),
            msgspec.msgpack.encode(
                {
                    "type": "TransformControlsUpdateMessage",
                    "name": "/gizmo",
                    "wxyz": ["a", "b", "c", "d"],
                    "position": [0, 0, 0],
                }
            ),
        ):
            bad = _client(hmi)
            bad.ws.send(raw)
            bad._reader.join(timeout=10)  # the server closed it
            assert not bad._reader.is_alive()
        _estop_works(hmi)
        other.markdown_containing("ALARM SRVO")
    finally:
        other.close()


def test_the_gate_checks_each_kind_of_widget() -> None:
    """What each kind of widget may send: a button only pressed, a dropdown one of its
    options, a checkbox true or false, a text within the length; a number widget nothing."""
    from hmi.inputs import TEXT_MAX
    from hmi.wire_guard import value_refusal

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        gui = server.gui
        button, drop = gui.add_button("b"), gui.add_dropdown("d", ("a", "b"))
        box, text, number = (
            gui.add_checkbox("c", False),
            gui.add_text("t", ""),
            gui.add_number("n", 1),
        )
        for handle, good, bad in (
            (button, [True], [False, 1, "x", None]),
            (drop, ["a", "b"], ["c", 1, None, ["a"]]),
            (box, [True, False], [1, 0, "true", None]),
            (text, ["", "x" * TEXT_MAX], ["x" * (TEXT_MAX + 1), 1, None, b"x", ["x"]]),
            (number, [], [1, 1.0, 1e30]),
        ):
            assert all(value_refusal(handle, v) is None for v in good), handle
            assert all(value_refusal(handle, v) is not None for v in bad), handle
        guard = WireGuard(server, lambda *a: None)
        assert (
            guard.refusal(viser._messages.GuiUpdateMessage(button._impl.uuid, {"value": True}))
            is None
        )
        assert guard.refusal(viser._messages.ShareUrlRequest()) is not None
    finally:
        server.stop()
