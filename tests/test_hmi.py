"""The HMI wired to a live session, in process on a server at a free port, driven through the
wire as a browser drives it (no browser: `hmi.wire_client`)."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
import pytest
from waiting import until

from engine.dpc.settings import DEFAULT_ALGORITHM
from engine.sim.experiment import run_experiment
from hmi.app import Hmi
from hmi.markdown import plain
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


def _client(app: Hmi) -> WireClient:
    """A browser stand-in, once the HMI counts it as connected (its own status line)."""
    c = WireClient(app.server.get_port())
    c.markdown_containing("Browser ")
    return c


def _in_control(app: Hmi) -> WireClient:
    c = _client(app)
    c.click("Take control")
    _notified(c, "You have control")
    return c


def _until(condition: Callable[[], bool], timeout: float = 10.0) -> None:
    """Wait until ``condition()`` (a state the HMI reaches after a message)."""
    until(condition, timeout)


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
    same seed and settings (the default cycle, the project's, with DPM)."""
    assert hmi.session.snapshot().algorithm == DEFAULT_ALGORITHM == "best"
    c = _in_control(hmi)
    try:
        c.click("Start DPC")
        content = c.markdown_containing("## Converged")
        assert "PASS" in content or "FAIL" in content
        assert hmi.session.wait_idle()
        report = hmi.session.history.entries()[-1].report
        reference = run_experiment("lrmate200ic", seed=5, mode="dpm", algorithm=DEFAULT_ALGORITHM)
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
        _until(lambda: hmi.alarm_reset.visible)  # as the browsers show it
        seen = len(_notices(a))
        a.click("Reset alarm")
        _until(lambda: len(_notices(a)) > seen)
        assert _notices(a)[seen]["props"]["title"] == "Watching only"
        b.click("Reset alarm")
        _notified(b, "Alarm reset")
        assert hmi.session.snapshot().alarm is None
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize(
    ("label", "text", "allowed"),
    [
        (
            "Kp (X…R)",
            "nan, 0.8, 0.8, 0.8, 0.8, 0.8",
            "'nan' is not a number; allowed a number 0 to 1.9",
        ),
        ("Ki [1/s] (X…R)", "-0.1", "-0.1 is out of range; allowed a number 0 to 50"),
        ("Tolerance [mm]", "50", "50 is out of range; allowed a number 0.001 to 10 mm"),
        ("Tolerance [deg]", "NaN", "'NaN' is not a number"),
        ("Filter length [frames]", "2.5", "2.5 is not a whole number"),
        (
            "Filter length [frames]",
            "2000",
            "2000 is out of range; allowed a whole number 1 to 1000",
        ),
    ],
)
def test_bad_input_is_refused_before_the_engine(
    hmi: Hmi, label: str, text: str, allowed: str
) -> None:
    """A NaN, a negative gain, a fraction in a whole-number field or an out-of-range value
    (the engine's range) gets a notification naming the field, what was typed and what is
    allowed; the session's settings are unchanged and the field shows them again."""
    hmi.session.load_preset("paper")  # a cycle that uses the gains: they are editable
    assert hmi.session.wait_idle()
    before = hmi.session.snapshot().settings
    c = _in_control(hmi)
    field = hmi.fields[label]
    try:
        c.enter(label, text)
        body = _notified(c, "Refused")["props"]["body"]
        assert body.startswith(f"{label}: {text!r} refused: ") and allowed in body
        assert hmi.session.snapshot().settings.as_record() == before.as_record()
        _until(lambda: c.value_of(label) == field.text != text)  # the value in force
    finally:
        c.close()


def test_a_valid_edit_reaches_the_engine(hmi: Hmi) -> None:
    """Kp per axis typed by the holder (Enter) becomes the session's gains (preset: custom)."""
    hmi.session.load_preset("paper")
    assert hmi.session.wait_idle()
    c = _in_control(hmi)
    try:
        c.enter("Kp (X…R)", "0.5, 0.6, 0.7, 0.8, 0.9, 1.0")
        _until(lambda: hmi.session.snapshot().algorithm == "custom")
        snap = hmi.session.snapshot()
        np.testing.assert_allclose(snap.settings.gains.arrays()[0], [0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    finally:
        c.close()


def test_the_step_field_is_strict_and_the_jog_is_what_it_shows(hmi: Hmi) -> None:
    """In Step [mm], "1e9", "", "abc", "NaN", "-1" are each refused with a notification naming
    the field, the text and the range; the field shows the value in force (1 mm) again and
    nothing moved; Jog +X then moves exactly 1 mm."""
    c = _in_control(hmi)
    try:
        p0 = hmi.session.snapshot().pendant_mmdeg.copy()
        for k, text in enumerate(("1e9", "", "abc", "NaN", "-1")):
            c.enter("Step [mm]", text)
            _until(lambda k=k: len(_bodies(c, "Step [mm]")) == k + 1)
            assert _bodies(c, "Step [mm]")[-1].startswith(f"Step [mm]: {text!r} refused: ")
            assert "allowed a number > 0 and <= 50 mm" in _bodies(c, "Step [mm]")[-1]
            _until(lambda: c.value_of("Step [mm]") == "1")
        assert hmi.teach.step_mm.value == 1.0 and hmi.session.busy is None
        np.testing.assert_array_equal(hmi.session.snapshot().pendant_mmdeg, p0)
        _jog_plus_x(c)
        _until(lambda: hmi.session.snapshot().pendant_mmdeg[0] - p0[0] > 0.5)
        assert hmi.session.wait_idle()
        moved = hmi.session.snapshot().pendant_mmdeg - p0
        assert moved[0] == pytest.approx(1.0, abs=0.05) and np.abs(moved[1:3]).max() < 0.05
    finally:
        c.close()


def test_a_command_commits_the_field_it_reads(hmi: Hmi) -> None:
    """A step typed without Enter is what Jog uses (what the field shows); a bad one typed
    without Enter refuses the jog, and nothing moves."""
    c = _in_control(hmi)
    try:
        uuid = c.gui("Step [mm]", "GuiTextMessage")["uuid"]
        c.send("GuiUpdateMessage", uuid=uuid, updates={"value": "abc"})
        p0 = hmi.session.snapshot().pendant_mmdeg.copy()
        _jog_plus_x(c)
        _until(lambda: len(_bodies(c, "Step [mm]")) == 1)
        assert hmi.session.wait_idle()
        np.testing.assert_array_equal(hmi.session.snapshot().pendant_mmdeg, p0)
        c.send("GuiUpdateMessage", uuid=uuid, updates={"value": "2"})
        _jog_plus_x(c)
        _until(lambda: hmi.session.snapshot().pendant_mmdeg[0] - p0[0] > 1.5)
        assert hmi.session.wait_idle()
        assert hmi.session.snapshot().pendant_mmdeg[0] - p0[0] == pytest.approx(2.0, abs=0.05)
        assert hmi.teach.step_mm.value == 2.0
    finally:
        c.close()


def test_a_watcher_cannot_edit_a_field(hmi: Hmi) -> None:
    """A browser without control that types and enters a step is refused; the value in force
    stays and every browser's field shows it."""
    holder, watcher = _in_control(hmi), _client(hmi)
    try:
        watcher.enter("Step [mm]", "5")
        _notified(watcher, "Watching only")
        _until(lambda: holder.value_of("Step [mm]") == "1")
        assert hmi.teach.step_mm.value == 1.0
    finally:
        holder.close()
        watcher.close()


def test_gains_the_cycle_does_not_use_are_not_offered(hmi: Hmi) -> None:
    """The default cycle (stepwise) uses no gains: Kp, Ki, Kd are disabled with a word why;
    the paper's preset enables them."""
    c = _in_control(hmi)
    try:
        kp = c.gui("Kp (X…R)", "GuiTextMessage")["uuid"]
        _until(lambda: any(v for _, v in c.updates_of(kp, "disabled")))
        c.markdown_containing("not used by the stepwise cycle")
        c.set_value("Preset", "paper")
        _until(lambda: c.updates_of(kp, "disabled")[-1][1] is False)
        assert hmi.session.snapshot().settings.uses_gains
    finally:
        c.close()


def test_a_pose_name_is_plain_text(hmi: Hmi) -> None:
    """A pose named with markdown and HTML shows as typed, and the table keeps its columns."""
    name = "<b>x</b> | y"
    c = _in_control(hmi)
    try:
        c.set_value("Pose name", name)
        c.click("Teach desired pose")
        table = c.markdown_containing(plain(name), timeout=60.0)
        rows = [r for r in table.splitlines() if r.startswith("|")]
        assert all(len(_cells(r)) == len(_cells(rows[0])) for r in rows), table
        assert "<b>" not in table
    finally:
        c.close()


def test_a_failing_callback_is_a_notification(hmi: Hmi, monkeypatch: pytest.MonkeyPatch) -> None:
    """A command that raises what no one expected (a bug) is shown to the browser that
    pressed it, and the HMI goes on serving it."""

    def broken(name: str | None = None) -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(hmi.session, "teach", broken)
    c = _in_control(hmi)
    try:
        c.click("Teach desired pose")
        assert "RuntimeError: a bug" in _notified(c, "Error")["props"]["body"]
        assert hmi.errors == ["RuntimeError: a bug"]
        c.click("E-STOP")
        _until(lambda: hmi.session.snapshot().alarm is not None)
    finally:
        c.close()


def _notices(c: WireClient) -> list[dict]:
    return c.messages(lambda m: m["type"] == "NotificationShowMessage")


def _bodies(c: WireClient, label: str) -> list[str]:
    return [m["props"]["body"] for m in _notices(c) if m["props"]["body"].startswith(f"{label}: ")]


def _cells(row: str) -> list[str]:
    return [cell for cell in row.replace("\\|", "").split("|")][1:-1]


def _jog_plus_x(c: WireClient) -> None:
    c.send(
        "GuiUpdateMessage",
        uuid=c.gui("Jog +", "GuiButtonGroupMessage")["uuid"],
        updates={"value": "X"},
    )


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
        c.enter("Visits / cycles", "5")
        c.click("Start test")
        c.markdown_containing("RP = L̄ + 3 S_L")
        assert hmi.session.snapshot().metrology.repeatability["paper"]["visits"] == 5
        c.enter("Configurations", "10.5")
        refused = _notified(c, "Refused")
        assert "10.5 is not a whole number; allowed a whole number" in refused["props"]["body"]
        c.enter("Configurations", "30")
        c.enter("Identify from", "12")
        c.enter("Frames per pose", "10")
        c.click("Start / continue calibration")
        c.markdown_containing("rank 27", timeout=60.0)
        cal = hmi.session.snapshot().metrology.calibration
        assert cal["poses_identified"] == 12
        titles = {
            m["props"]["title"]: m["uuid"]
            for m in c.messages(lambda m: m["type"] == "GuiUplotMessage")
        }
        hist = titles["Validation errors after calibration (against the tracker)"]
        assert c.updates_of(hist, "data")  # the histogram reached the browser
    finally:
        c.close()
