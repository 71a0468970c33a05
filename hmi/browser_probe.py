"""A real browser for the HMI benchmark: Debian's Chromium, headless, driven by Playwright in a
process of its own, with the page open; every websocket frame the page receives is decoded
here (as `hmi.wire_client` does) to time the scene's and the plots' updates.

Run: python -m hmi.browser_probe URL SECONDS  (prints one JSON object)
"""

from __future__ import annotations

import json
import shutil
import sys
import time

from playwright.sync_api import WebSocket, sync_playwright

from hmi.wire_client import decode

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # WebGL in software, without the deprecated fallback
    "--disable-background-networking",  # the machine's network is closed
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]


def probe(url: str, seconds: float) -> dict:
    """Open ``url`` for ``seconds``; when scene updates and position-plot data arrived."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise SystemExit("no chromium on PATH (Debian: apt-get install chromium)")
    received: list[tuple[float, dict]] = []

    def on_socket(ws: WebSocket) -> None:
        def frame(payload: bytes | str) -> None:
            if isinstance(payload, bytes):
                now = time.monotonic()
                received.extend((now, m) for m in decode(payload))

        ws.on("framereceived", frame)

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        page.on("websocket", on_socket)
        page.goto(url)
        page.wait_for_function(
            "() => !document.body.innerText.includes('Connecting')", timeout=60_000
        )
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            page.wait_for_timeout(200)  # Playwright delivers the frame events meanwhile
        browser.close()
    plot = next(
        m["uuid"]
        for _, m in received
        if m["type"] == "GuiUplotMessage" and m["props"].get("title") == "Position error [mm]"
    )
    scene = sorted({t for t, m in received if str(m.get("name", "")).startswith("/cell/")})
    data = [
        t
        for t, m in received
        if m["type"] == "GuiUpdateMessage" and m["uuid"] == plot and "data" in m["updates"]
    ]
    return {"scene": scene, "plot": data, "messages": len(received)}


if __name__ == "__main__":
    print(json.dumps(probe(sys.argv[1], float(sys.argv[2]))))
