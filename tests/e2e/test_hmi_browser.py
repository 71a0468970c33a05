"""End to end: ``dpc hmi`` in a real headless Chromium (Debian's ``chromium`` package, driven
by Playwright through ``executable_path``; no browser is downloaded). The operator's first
session: open the page, take control, teach, jog away, Start DPC, wait for Converged; the
numeric fields refusing what they cannot take; the widgets fuzzed over the wire, after which
a browser still gets the whole GUI and an E-STOP that works.

Skipped where Chromium or Playwright is missing, unless ``DPC_REQUIRE_BROWSER=1`` (set by
``.ci/run``, which installs both), where their absence fails the test.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from served_cell import DPC, served
from waiting import until

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "e2e"

try:
    from playwright.sync_api import Locator, Page, expect, sync_playwright

    from hmi.browser_probe import CHROMIUM_ARGS
    from hmi.wire_client import WireClient
    from hmi.wire_fuzz import fuzz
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


@contextmanager
def _hmi(*args: str) -> Iterator[str]:
    """``dpc hmi`` with ``args`` on a free port, until SIGTERM stops it cleanly."""
    port = _free_port()
    proc = subprocess.Popen(
        [*DPC, "hmi", "--port", str(port), "--no-record", *args],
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
            pytest.fail("dpc hmi exited before serving:\n" + "".join(output))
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


@pytest.fixture
def hmi_url() -> Iterator[str]:
    with _hmi() as url:
        yield url


@pytest.fixture
def network_hmi_url() -> Iterator[str]:
    """``dpc hmi`` pointed at a ``dpc sim serve`` cell: RMI, SNPX for DPM, the tracker's
    stream and the truth port, each a process of its own on loopback."""
    with served("--seed", "4") as ports:
        at = "127.0.0.1"
        with _hmi(
            "--controller", f"rmi://{at}:{ports['rmi']}",
            "--dpm", f"snpx://{at}:{ports['snpx']}",
            "--tracker", f"tcp://{at}:{ports['tracker']}",
            "--truth", f"tcp://{at}:{ports['truth']}",
        ) as url:  # fmt: skip
            yield url


@contextmanager
def _in_control(url: str, screenshot: str) -> Iterator[Page]:
    """The HMI open in Chromium with this browser in control; the page's screenshot is kept
    under ``build/e2e`` at the end, whatever happened."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    assert sync_playwright is not None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        page.set_default_timeout(90_000)  # software WebGL on a busy machine answers slowly
        try:
            _open(page, url)
            yield page
        finally:
            page.screenshot(path=str(ARTIFACTS / screenshot))
            browser.close()


def _open(page: Page, url: str) -> None:
    """Load the HMI and take control from this browser."""
    page.goto(url)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting')", timeout=60_000)
    page.get_by_text("Ready", exact=False).first.wait_for()
    page.get_by_text(": watching", exact=False).first.wait_for()  # the server counts it in
    _click(page, "Take control")
    page.get_by_text("IN CONTROL").wait_for()


def _click(page: Page, name: str) -> None:
    page.get_by_role("button", name=name, exact=True).first.click()


def _click_until(page: Page, name: str, done: Locator, tries: int = 3) -> None:
    """Click ``name`` until ``done`` is enabled, as an operator clicks again when nothing
    happened: viser's browser client keeps only the latest pending message (one per 50 ms),
    so a click that races another message can be the one it drops. A refused command
    (a notification) is not retried into success: ``done`` never becomes enabled."""
    for _ in range(tries):
        _click(page, name)
        try:
            expect(done).to_be_enabled(timeout=10_000)
            return
        except AssertionError:
            continue
    expect(done).to_be_enabled(timeout=1_000)


def _field(page: Page, label: str) -> Locator:
    """The text input of the field labelled ``label`` (viser's text inputs carry no id for
    their label: the input of the row the label heads)."""
    row = f"//label[normalize-space(.)='{label}']/ancestor::div[contains(@class,'Flex-root')][1]"
    return page.locator(f"xpath={row}//input")


def _pendant(page: Page) -> str:
    """The controller's position line, as the Teach tab shows it."""
    text = page.locator("p", has_text="Position (UF1, UT1)").first.inner_text()
    assert " mm · W " in text, text
    return text


def _x_mm(pendant: str) -> float:
    found = re.search(r"X (-?[0-9.]+)", pendant)
    assert found is not None, pendant
    return float(found.group(1))


def _until(condition: Callable[[], bool], timeout: float = 30.0) -> None:
    until(condition, timeout, poll=0.05)


def _notices(c: WireClient, title: str) -> list[dict]:
    return c.messages(
        lambda m: m["type"] == "NotificationShowMessage" and m["props"]["title"] == title
    )


def _refused(page: Page, field: Locator, label: str, text: str, shown: str) -> None:
    """Type ``text``, press Enter: the notification names the field, what was typed and what
    is allowed; the field shows the value in force again."""
    field.fill(text)
    field.press("Enter")
    page.get_by_text(f"{label}: {text!r} refused:", exact=False).first.wait_for(timeout=10_000)
    expect(field).to_have_value(shown, timeout=10_000)


def _teach_jog_correct(page: Page, pose: str) -> None:
    """Teach ``pose`` where the robot stands, jog + X 1 mm, Start DPC: wait for Converged on
    the Result tab."""
    page.get_by_role("tab", name="Teach").click()
    _click(page, "Teach desired pose")  # 300 frames at 29 Hz: about 10 s
    page.get_by_text(f"{pose} taught").first.wait_for(timeout=60_000)
    page.get_by_role("button", name="X").first.click()  # Jog + X, 1 mm
    page.get_by_text("Ready", exact=False).first.wait_for(timeout=30_000)
    page.get_by_role("tab", name="Control").click()
    _click(page, "Start DPC")
    page.get_by_role("tab", name="Result").click()
    page.get_by_role("heading", name="Converged").wait_for(timeout=60_000)


def test_operator_teaches_and_corrects(hmi_url: str) -> None:
    """Take control, teach, jog away, Start DPC: the Result tab reads Converged."""
    with _in_control(hmi_url, "hmi.png") as page:
        _teach_jog_correct(page, "P2")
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
            field = _field(page, label)
            field.fill(str(value))
            field.press("Enter")
            # viser's browser client sends one message per 50 ms and keeps only the latest
            # pending one, whichever widget it is from: a field typed within 50 ms of the one
            # before replaces that one's update, which never reaches the server (the start is
            # then refused, with a notification naming the value in force). Leaving a field
            # sends its value again, so a click that leaves it races that message and may be
            # the one dropped (the start never arrives). An operator never types three fields
            # and clicks that fast; the test leaves each field and waits as they would.
            field.blur()
            page.wait_for_timeout(200)
        stop = page.get_by_role("button", name="Stop (keeps what was measured)", exact=True)
        _click_until(page, "Start / continue calibration", stop.first)
        page.get_by_text("rank 27", exact=False).first.wait_for(timeout=120_000)
        text = page.inner_text("body")
        assert "15 poses identified, 25 validated" in text
        page.get_by_text("O1 against the number", exact=False).first.scroll_into_view_if_needed()
        time.sleep(1.0)


def test_fields_take_only_what_they_show(hmi_url: str) -> None:
    """ "1e9", "", "abc", "NaN", "-1" in Step [mm] and "2.5" in a whole-number field are each
    refused with a notification; the field shows the value in force and nothing moved; a jog
    then moves by the step shown (1 mm), not by anything typed before."""
    with _in_control(hmi_url, "fields.png") as page:
        page.get_by_role("tab", name="Teach").click()
        step = _field(page, "Step [mm]")
        expect(step).to_have_value("1")
        before = _pendant(page)
        for text in ("1e9", "", "abc", "NaN", "-1"):
            _refused(page, step, "Step [mm]", text, "1")
        allowed = page.get_by_text("allowed a number > 0 and <= 50 mm", exact=False)
        assert allowed.count() >= 1
        assert _pendant(page) == before  # nothing moved
        page.get_by_role("tab", name="Calibration").click()
        _refused(page, _field(page, "Configurations"), "Configurations", "2.5", "800")
        page.get_by_text("2.5 is not a whole number", exact=False).first.wait_for()
        page.get_by_role("tab", name="Teach").click()
        assert _pendant(page) == before
        x0 = _x_mm(before)
        page.get_by_role("button", name="X").first.click()  # Jog + X by the step in force
        _until(lambda: abs(_x_mm(_pendant(page)) - x0 - 1.0) < 0.05)
        page.get_by_text("Ready", exact=False).first.wait_for(timeout=30_000)
        assert abs(_x_mm(_pendant(page)) - x0 - 1.0) < 0.05  # 1 mm, and no more after


def test_fuzzed_widgets_leave_the_browser_its_estop(hmi_url: str) -> None:
    """Every widget fuzzed over the wire, from a browser without control and from the one
    in control: the page that was open still serves, a page opened after gets every tab, and
    its E-STOP stops the cell (SRVO-001)."""
    port = int(hmi_url.rsplit(":", 1)[1])
    with _in_control(hmi_url, "fuzzed.png") as page:
        watcher = WireClient(port)
        try:
            watcher.markdown_containing("Browser ")
            fuzz(watcher, random.Random(21), press=True, spare=("Take control", "E-STOP"))
            watcher.click("Take control")
            _until(lambda: len(_notices(watcher, "You have control")) == 1)
            fuzz(watcher, random.Random(22), press=False)
            watcher.click("Take control")  # answered once the server has read all before it
            _until(lambda: len(_notices(watcher, "You have control")) == 2)
        finally:
            watcher.close()
        page.get_by_text("watching", exact=False).first.wait_for(timeout=30_000)
        page.reload()
        _open(page, hmi_url)
        for tab in ("Cell", "Frames", "Teach", "Control", "Result", "Repeatability", "Calibration"):
            page.get_by_role("tab", name=tab).click()
        _click(page, "E-STOP")
        page.get_by_text("ALARM SRVO-001", exact=False).first.wait_for(timeout=30_000)


def test_operator_corrects_a_cell_over_the_network(network_hmi_url: str) -> None:
    """``dpc hmi`` on a ``dpc sim serve`` cell: the Cell tab says where the cell is, the
    simulation's own tabs are not there; teach, jog away, Start DPC: Converged, judged by the
    truth port's TriCal (PASS or FAIL shown), the true error in the table."""
    with _in_control(network_hmi_url, "hmi-network.png") as page:
        text = page.inner_text("body")
        assert "over the network" in text
        assert page.get_by_role("tab", name="Calibration").count() == 0
        assert page.get_by_role("tab", name="Repeatability").count() == 0
        _teach_jog_correct(page, "P1")  # nothing is taught at the start on a real cell
        text = page.inner_text("body")
        assert "PASS" in text or "FAIL" in text
        assert "Run 1" in text and "pose P1" in text and "true (mm, °)" in text
        page.get_by_role("tab", name="Cell").click()
        page.get_by_text("rmi://127.0.0.1:", exact=False).first.wait_for()
        time.sleep(1.0)  # the scene catches up before the screenshot
