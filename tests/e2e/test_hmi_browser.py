"""End to end: ``dpc hmi`` in a real headless Chromium (Debian's ``chromium`` package, driven
by Playwright through ``executable_path``; no browser is downloaded). The operator's first
session: open the page, take control, teach, jog away, Start DPC, wait for Converged.

Skipped where Chromium or Playwright is missing, unless ``DPC_REQUIRE_BROWSER=1`` (set by
``.ci/run``, which installs both), where their absence fails the test.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "e2e"

try:
    from playwright.sync_api import Page, sync_playwright

    from hmi.browser_probe import CHROMIUM_ARGS
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None

if os.environ.get("DPC_REQUIRE_BROWSER") == "1":
    assert CHROMIUM is not None, "DPC_REQUIRE_BROWSER=1 but no chromium on PATH"
    assert sync_playwright is not None, "DPC_REQUIRE_BROWSER=1 but playwright is not installed"
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or sync_playwright is None, reason="needs Debian's chromium and playwright"
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def hmi_url() -> Iterator[str]:
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "engine.cli.main", "hmi", "--port", str(port), "--no-record"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = f"http://127.0.0.1:{port}"
    output: list[str] = []
    drain = None
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # the server says where it listens once it does
            output.append(line)
            if line.startswith("dpc hmi: http://"):
                assert url in line, line
                break
        else:
            pytest.fail("dpc hmi exited before serving")
        # Keep reading what it prints: a full pipe would block the process.
        drain = threading.Thread(target=lambda: output.extend(proc.stdout), daemon=True)
        drain.start()
        yield url
    finally:
        proc.terminate()  # SIGTERM: the HMI stops its session and its server
        try:
            rc = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGUSR1)  # every thread's stack, to say where it hangs
            time.sleep(2.0)
            proc.kill()
            proc.wait(10)
            if drain is not None:
                drain.join(5)
            pytest.fail("dpc hmi did not stop within 30 s of SIGTERM:\n" + "".join(output))
        assert rc == 0, "".join(output)


@contextmanager
def _in_control(url: str, screenshot: str) -> Iterator[Page]:
    """The HMI open in Chromium with this browser in control; the page's screenshot is kept
    under ``build/e2e`` at the end, whatever happened."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    assert sync_playwright is not None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        try:
            page.goto(url)
            page.wait_for_function(
                "() => !document.body.innerText.includes('Connecting')", timeout=60_000
            )
            page.get_by_text("Ready", exact=False).first.wait_for(timeout=30_000)
            _click(page, "Take control")
            page.get_by_text("IN CONTROL").wait_for(timeout=10_000)
            yield page
        finally:
            page.screenshot(path=str(ARTIFACTS / screenshot))
            browser.close()


def _click(page: Page, name: str) -> None:
    page.get_by_role("button", name=name, exact=True).first.click()


def test_operator_teaches_and_corrects(hmi_url: str) -> None:
    """Take control, teach, jog away, Start DPC: the Result tab reads Converged."""
    with _in_control(hmi_url, "hmi.png") as page:
        page.get_by_role("tab", name="Teach").click()
        _click(page, "Teach desired pose")  # 300 frames: about 10 s
        page.get_by_text("P2 taught").first.wait_for(timeout=60_000)
        page.get_by_role("button", name="X").first.click()  # Jog + X, 1 mm
        page.get_by_text("Ready", exact=False).first.wait_for(timeout=30_000)
        page.get_by_role("tab", name="Control").click()
        _click(page, "Start DPC")
        page.get_by_role("tab", name="Result").click()
        page.get_by_role("heading", name="Converged").wait_for(timeout=60_000)
        time.sleep(1.0)  # the scene and the plots catch up with the end of the cycle
        text = page.inner_text("body")
        assert "PASS" in text or "FAIL" in text
        assert "Run 1" in text and "pose P2" in text


def test_operator_calibrates(hmi_url: str) -> None:
    """The Calibration tab: a small calibration (40 configurations, 15 identified, 10 frames
    each, at full speed) ends with its table, the O1 curve and the histogram on the page."""
    with _in_control(hmi_url, "calibration.png") as page:
        page.get_by_role("tab", name="Calibration").click()
        for label, value in (
            ("Configurations", 40),
            ("Identify from", 15),
            ("Frames per pose", 10),
        ):
            field = page.get_by_label(label, exact=True)
            field.fill(str(value))
            field.press("Enter")
        _click(page, "Start / continue calibration")
        page.get_by_text("rank 27", exact=False).first.wait_for(timeout=120_000)
        text = page.inner_text("body")
        assert "15 poses identified, 25 validated" in text
        page.get_by_text("O1 against the number", exact=False).first.scroll_into_view_if_needed()
        time.sleep(1.0)
