"""A browser stand-in for tests and the HMI benchmark: a websocket client speaking viser
1.1.1's wire format (its private protocol: kept in this one module, and viser is pinned).

Server to client: ``u64 LE len(msgpack)``, ``u64 LE len(zstd)``, the zstd-compressed msgpack of
``{"messages": [...], "timestampSec", "binaryBufferLengths"}``, then 8-byte-aligned raw
arrays (placeholders ``{"__binary_index": i, ...}`` in the messages). Client to server: plain
msgpack of ``{"type": <message class>, ...fields}``, after a first camera message (without it
the server never counts the client as connected).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import zstandard
from websockets.sync.client import connect
from websockets.typing import Subprotocol

SUBPROTOCOL = "viser-v1.1.1"


def decode(frame: bytes) -> list[dict]:
    """The messages of one server frame (binary arrays left as placeholders)."""
    n_compressed = int.from_bytes(frame[8:16], "little")
    n_inner = int.from_bytes(frame[0:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + n_compressed], n_inner)
    return list(msgspec.msgpack.decode(inner)["messages"])


class WireClient:
    """One connected client; records every message it receives, with its arrival time."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.ws = connect(
            f"ws://{host}:{port}",
            subprotocols=[Subprotocol(SUBPROTOCOL)],
            max_size=None,
            open_timeout=10,
        )
        self.received: list[tuple[float, dict]] = []
        self.lock = threading.Lock()
        self._closed = False
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.send(
            "ViewerCameraMessage",
            wxyz=(1.0, 0.0, 0.0, 0.0),
            position=(1.0, -1.0, 0.5),
            fov=1.0,
            near=0.01,
            far=100.0,
            image_height=720,
            image_width=1280,
            look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0),
        )

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, bytes):
                    now = time.monotonic()
                    msgs = decode(frame)
                    with self.lock:
                        self.received += [(now, m) for m in msgs]
        except Exception:  # the connection closed
            return

    def send(self, type_: str, **fields: Any) -> None:
        self.ws.send(msgspec.msgpack.encode({"type": type_, **fields}))

    def close(self) -> None:
        self.ws.close()
        self._reader.join(timeout=5)

    def messages(self, pred: Callable[[dict], bool] = lambda m: True) -> list[dict]:
        with self.lock:
            return [m for _, m in self.received if pred(m)]

    def wait_for(self, pred: Callable[[dict], bool], timeout: float = 20.0) -> dict:
        """The first message received matching ``pred`` (waiting for it)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            found = self.messages(pred)
            if found:
                return found[0]
            time.sleep(0.01)
        raise TimeoutError("no matching message")

    def gui(self, label: str, type_: str | None = None) -> dict:
        """The creation message of the GUI element labelled ``label``."""

        def match(m: dict) -> bool:
            props = m.get("props")
            return (
                m["type"].startswith("Gui")
                and isinstance(props, dict)
                and props.get("label") == label
                and (type_ is None or m["type"] == type_)
            )

        return self.wait_for(match)

    def click(self, label: str) -> None:
        """Press the button labelled ``label``."""
        uuid = self.gui(label, "GuiButtonMessage")["uuid"]
        self.send("GuiUpdateMessage", uuid=uuid, updates={"value": True})

    def set_value(self, label: str, value: Any) -> None:
        """Enter ``value`` in the input labelled ``label``."""
        uuid = self.gui(label)["uuid"]
        self.send("GuiUpdateMessage", uuid=uuid, updates={"value": value})

    def enter(self, label: str, text: str) -> None:
        """Type ``text`` into the field labelled ``label`` and press Enter (its form's
        submit, as the browser sends it)."""
        field = self.gui(label, "GuiTextMessage")
        self.send("GuiUpdateMessage", uuid=field["uuid"], updates={"value": text})
        self.send("GuiFormSubmitMessage", uuid=field["container_uuid"])

    def value_of(self, label: str) -> Any:
        """The value the widget labelled ``label`` shows now (its creation, then updates)."""
        created = self.gui(label)
        updates = self.updates_of(created["uuid"], "value")
        return updates[-1][1] if updates else created["value"]

    def updates_of(self, uuid: str, prop: str) -> list[tuple[float, Any]]:
        """Every update of ``prop`` of the GUI element ``uuid`` received, with its time."""
        with self.lock:
            return [
                (t, m["updates"][prop])
                for t, m in self.received
                if m["type"] == "GuiUpdateMessage" and m["uuid"] == uuid and prop in m["updates"]
            ]

    def markdown_containing(self, text: str, timeout: float = 30.0) -> str:
        """Wait until a markdown element shows ``text``; returns its content."""

        def content(m: dict) -> str:  # the rendered markdown travels as ``_markdown``
            if m["type"] == "GuiMarkdownMessage":
                return str(m["props"].get("_markdown", ""))
            if m["type"] == "GuiUpdateMessage":
                return str(m["updates"].get("_markdown", ""))
            return ""

        return content(self.wait_for(lambda m: text in content(m), timeout))


def probe(port: int, seconds: float) -> dict:
    """Connect for ``seconds`` and report when scene updates and the position-error plot's
    data arrived (monotonic seconds, the clock every process of the machine shares)."""
    client = WireClient(port)
    try:
        plot = client.wait_for(
            lambda m: (
                m["type"] == "GuiUplotMessage" and m["props"].get("title") == "Position error [mm]"
            )
        )["uuid"]
        time.sleep(seconds)
        with client.lock:
            received = list(client.received)
    finally:
        client.close()
    # A scene update: a frame (one arrival instant) carrying changes of the cell's nodes (the
    # robot, the tool, the targets measured in a new tracker frame, ...).
    scene = sorted({t for t, m in received if str(m.get("name", "")).startswith("/cell/")})
    data = [
        t
        for t, m in received
        if m["type"] == "GuiUpdateMessage" and m["uuid"] == plot and "data" in m["updates"]
    ]
    n_bytes = sum(len(str(m)) for _, m in received)
    return {"scene": scene, "plot": data, "messages": len(received), "approx_chars": n_bytes}


if __name__ == "__main__":  # python -m hmi.wire_client PORT SECONDS: a probe for benchmarks
    import json
    import sys

    print(json.dumps(probe(int(sys.argv[1]), float(sys.argv[2]))))
