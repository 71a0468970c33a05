"""The HMI wired to a live session, in process on a server at a free port, driven through the
wire as a browser drives it (no browser: `hmi.wire_client`)."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from engine.session import Session
from engine.sim.experiment import run_experiment
from hmi.app import Hmi
from hmi.inputs import ControlForm, axes, settings_from_form
from hmi.wire_client import WireClient

COMPARED = (
    "converged",
    "reason",
    "time_to_tolerance_s",
    "corrections",
    "final_error_measured",
    "final_error_true",
    "trical_mm",
)


@pytest.fixture
def hmi() -> Iterator[Hmi]:
    session = Session(seed=5, realtime=False)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = Hmi(server, session)
    stop = threading.Event()
    loop = threading.Thread(target=app.run, args=(stop,), daemon=True)
    loop.start()
    yield app
    stop.set()
    loop.join(timeout=5)
    session.close()
    server.stop()


def _client(app: Hmi) -> WireClient:
    return WireClient(app.server.get_port())


def _notified(client: WireClient, title: str, timeout: float = 10.0) -> dict:
    return client.wait_for(
        lambda m: m["type"] == "NotificationShowMessage" and m["props"]["title"] == title,
        timeout,
    )


def test_a_watcher_cannot_command(hmi: Hmi) -> None:
    """Start DPC from a browser without control is refused; the engine never sees it."""
    c = _client(hmi)
    try:
        c.click("Start DPC")
        body = _notified(c, "Watching only")["props"]["body"]
        assert "Take control" in body
        assert len(hmi.session.history) == 0 and hmi.session.busy is None
    finally:
        c.close()


def test_start_from_the_hmi_equals_dpc_run(hmi: Hmi) -> None:
    """Take control, Start DPC: the result shows Converged, and equals `dpc run`'s with the
    same seed and settings (the paper's cycle with DPM)."""
    c = _client(hmi)
    try:
        c.click("Take control")
        _notified(c, "You have control")
        c.click("Start DPC")
        content = c.markdown_containing("## Converged")
        assert "PASS" in content or "FAIL" in content
        assert hmi.session.wait_idle()
        report = hmi.session.history.entries()[-1].report
        reference = run_experiment("lrmate200ic", seed=5, mode="dpm", algorithm="paper")
        for key in COMPARED:
            assert report[key] == reference[key], key
    finally:
        c.close()


def test_control_passes_and_estop_works_from_every_browser(hmi: Hmi) -> None:
    """A takes control, B takes it from A (A is told); A's commands are then refused; A's
    E-STOP still stops the cell (SRVO-001), and only the holder can reset it."""
    a, b = _client(hmi), _client(hmi)
    try:
        a.click("Take control")
        _notified(a, "You have control")
        b.click("Take control")
        _notified(b, "You have control")
        _notified(a, "Control taken")
        a.click("Start DPC")
        _notified(a, "Watching only")
        a.click("E-STOP")
        assert hmi.session.wait_idle()
        _notified(b, "E-STOP")
        assert hmi.session.snapshot().alarm is not None
        assert "SRVO-001" in str(hmi.session.snapshot().alarm)
        a.click("Reset alarm")
        _notified(a, "Watching only")
        b.click("Reset alarm")
        _notified(b, "Alarm reset")
        assert hmi.session.snapshot().alarm is None
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize(
    ("label", "value", "allowed"),
    [
        ("Kp (X…R)", "nan, 0.8, 0.8, 0.8, 0.8, 0.8", "allowed 0 to 1.9"),
        ("Ki [1/s] (X…R)", "-0.1", "allowed 0 to 50"),
        ("Tolerance [mm]", 50.0, "allowed 0.001 to 10 mm"),
        ("Tolerance [deg]", float("nan"), "allowed 0.001 to 5 deg"),
    ],
)
def test_bad_input_is_refused_before_the_engine(
    hmi: Hmi, label: str, value: object, allowed: str
) -> None:
    """A NaN, a negative gain or an out-of-range tolerance gets a notification naming what
    is allowed; the session's settings are unchanged and the widget shows them again."""
    before = hmi.session.snapshot().settings
    c = _client(hmi)
    try:
        c.click("Take control")
        _notified(c, "You have control")
        c.set_value(label, value)
        body = _notified(c, "Refused")["props"]["body"]
        assert allowed in body
        assert hmi.session.snapshot().settings.as_record() == before.as_record()
    finally:
        c.close()


def test_a_valid_edit_reaches_the_engine(hmi: Hmi) -> None:
    """Kp per axis typed by the holder becomes the session's gains (preset: custom)."""
    c = _client(hmi)
    try:
        c.click("Take control")
        _notified(c, "You have control")
        c.set_value("Kp (X…R)", "0.5, 0.6, 0.7, 0.8, 0.9, 1.0")
        for _ in range(500):
            snap = hmi.session.snapshot()
            if snap.algorithm == "custom":
                break
            threading.Event().wait(0.01)
        np.testing.assert_allclose(snap.settings.gains.arrays()[0], [0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    finally:
        c.close()


def test_live_plots_and_scene_reach_the_browser(hmi: Hmi) -> None:
    """During and after a cycle the uPlot data and the tool's pose arrive on the wire; the
    tool frame shown is the snapshot's true tool, and the targets are sent in float32."""
    c = _client(hmi)
    try:
        c.click("Take control")
        _notified(c, "You have control")
        c.click("Start DPC")
        c.markdown_containing("## Converged")
        assert hmi.session.wait_idle()
        threading.Event().wait(0.5)  # a few presentation ticks after the end
        assert hmi.scene is not None
        np.testing.assert_allclose(
            hmi.scene.tool.position, hmi.session.snapshot().T_B_T[:3, 3], atol=1e-9
        )
        assert hmi.scene.targets.points.dtype == np.float32
        uplots = c.messages(lambda m: m["type"] == "GuiUplotMessage")
        titles = {m["props"]["title"] for m in uplots}
        assert {"Position error [mm]", "Orientation error [deg]", "Corrections sent"} <= titles
        uuid = next(m["uuid"] for m in uplots if m["props"]["title"] == "Position error [mm]")
        assert c.updates_of(uuid, "data")  # the data reached the client
    finally:
        c.close()


def test_form_parsing() -> None:
    """One gain for all axes or six; six values per axis reach the settings in SI."""
    assert axes("0.8", "Kp", 0, 1.9) == [0.8] * 6
    assert axes("1 2 3 4 5 6", "Ki", 0, 50) == [1, 2, 3, 4, 5, 6]
    session = Session(seed=0, realtime=False)
    try:
        base = session.snapshot().settings
        s = settings_from_form(
            ControlForm("Without DPM (PR)", "block_rms", 10, "1", "0", "0", 0.03, 0.02), base
        )
        assert s.mode == "pr" and s.tolerance_pos == pytest.approx(0.03e-3)
        assert s.tolerance_rot == pytest.approx(np.radians(0.02))
    finally:
        session.close()


def _drag_gizmo(c: WireClient, position: np.ndarray, wxyz: tuple[float, ...]) -> None:
    c.send("TransformControlsDragStartMessage", name="/gizmo")
    c.send(
        "TransformControlsUpdateMessage",
        name="/gizmo",
        wxyz=wxyz,
        position=tuple(float(v) for v in position),
    )
    c.send("TransformControlsDragEndMessage", name="/gizmo")


def test_the_gizmo_moves_the_cube_for_the_holder_only(hmi: Hmi) -> None:
    """Dragging the workpiece gizmo puts the cube where it is released (the holder's drag);
    a watcher's drag is refused and the cube stays."""
    a, b = _client(hmi), _client(hmi)
    try:
        a.click("Take control")
        _notified(a, "You have control")
        a.set_value("Move with the gizmo", True)
        for _ in range(500):
            if hmi.gizmo.visible:
                break
            threading.Event().wait(0.01)
        T0 = hmi.session.snapshot().T_B_W
        q0 = tuple(float(v) for v in hmi.gizmo.wxyz)
        _drag_gizmo(b, T0[:3, 3] + [0.05, 0.0, 0.0], q0)
        _notified(b, "Watching only")
        assert hmi.session.wait_idle()
        np.testing.assert_allclose(hmi.session.snapshot().T_B_W, T0, atol=1e-12)
        _drag_gizmo(a, T0[:3, 3] + [0.02, -0.01, 0.0], q0)
        for _ in range(500):
            if not np.allclose(hmi.session.snapshot().T_B_W, T0):
                break
            threading.Event().wait(0.01)
        assert hmi.session.wait_idle()
        T1 = hmi.session.snapshot().T_B_W
        np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], [0.02, -0.01, 0.0], atol=1e-9)
        np.testing.assert_allclose(T1[:3, :3], T0[:3, :3], atol=1e-9)
    finally:
        a.close()
        b.close()


def test_the_metrology_tabs_run_their_commands(hmi: Hmi) -> None:
    """From the browser: the paper's repeatability test and a small calibration run, their
    results reach the page, and a whole-number field refuses 10.5 before the engine."""
    c = _client(hmi)
    try:
        c.click("Take control")
        _notified(c, "You have control")
        c.set_value("Visits / cycles", 5.0)
        c.click("Start test")
        c.markdown_containing("RP = L̄ + 3 S_L")
        assert hmi.session.snapshot().metrology["repeatability"]["paper"]["visits"] == 5
        c.set_value("Configurations", 10.5)
        c.click("Start / continue calibration")
        refused = _notified(c, "Refused")
        assert "allowed a whole number" in refused["props"]["body"]
        c.set_value("Configurations", 30.0)
        c.set_value("Identify from", 12.0)
        c.set_value("Frames per pose", 10.0)
        c.click("Start / continue calibration")
        c.markdown_containing("rank 27", timeout=60.0)
        cal = hmi.session.snapshot().metrology["calibration"]
        assert cal["poses_identified"] == 12
        titles = {
            m["props"]["title"]: m["uuid"]
            for m in c.messages(lambda m: m["type"] == "GuiUplotMessage")
        }
        hist = titles["Validation errors after calibration (against the tracker)"]
        assert c.updates_of(hist, "data")  # the histogram reached the browser
    finally:
        c.close()
