"""The metrology tabs: Repeatability (the paper's test, ISO 9283) and Calibration (measure,
choose by observability, identify, validate; the O1 convergence curve and the histogram of the
validation errors). Widgets and presentation only: each button is one `Session` command."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from engine.calibration.measure import FILTERS
from engine.session import Snapshot
from engine.session.session import CALIBRATION, REPEATABILITY
from hmi import inputs
from hmi.fields import Field
from hmi.panels import Mirror

if TYPE_CHECKING:
    from hmi.app import Hmi

TEST_LABELS = {"paper": "Paper (30 visits, TriCal)", "iso": "ISO 9283 (5 poses, cube)"}


def _progress(bar: Any, label: Any, snap: Snapshot, busy_name: str) -> None:
    p = snap.progress
    running = snap.busy == busy_name
    bar.visible = label.visible = running
    if running:
        done, total = (p[1], p[2]) if p is not None else (0, 1)
        bar.value = 100.0 * done / max(total, 1)
        what = p[0] if p is not None else "starting"
        label.content = f"{busy_name}: {what} {done} of {total}"


def _outline(edges: NDArray[np.float64], counts: NDArray[np.float64]) -> tuple[Any, Any]:
    """A histogram's outline as a line: x at both ends of each bin, y its count."""
    x = np.repeat(edges, 2)[1:-1]
    y = np.repeat(counts, 2)
    return np.concatenate([[edges[0]], x, [edges[-1]]]), np.concatenate([[0.0], y, [0.0]])


class RepeatabilityPanel:
    """Start and Stop a repeatability test; its progress and result."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        self.kind = gui.add_dropdown(
            "Test", tuple(TEST_LABELS.values()), initial_value=TEST_LABELS["paper"]
        )
        self.count = Field(app, inputs.VISITS, 30)
        self.fast = gui.add_checkbox("Simulate at full speed", False)
        self.start = gui.add_button("Start test", color="green")
        app.listen(self.start.on_click, app.on(self._start, reads=(self.count,)))
        self.stop = gui.add_button("Stop", color="orange")
        app.listen(self.stop.on_click, app.on(app.session.stop))
        self.label = gui.add_markdown("", visible=False)
        self.bar = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.result = gui.add_markdown("_No test run yet._")
        app.watch_only(self.kind)
        app.watch_only(self.fast)

    def _start(self) -> None:
        kinds = {label: kind for kind, label in TEST_LABELS.items()}
        self.app.session.run_repeatability(
            kinds[self.kind.value], self.count.value, full_speed=bool(self.fast.value)
        )

    def refresh(self, snap: Snapshot) -> None:
        _progress(self.bar, self.label, snap, REPEATABILITY)
        self.start.disabled = snap.busy is not None or snap.alarm is not None
        self.stop.disabled = snap.busy != REPEATABILITY
        rec = snap.metrology.repeatability
        lines = []
        paper = rec.get("paper")
        if paper is not None:
            stopped = " (stopped)" if paper["stopped"] else ""
            lines.append(
                f"**Paper's test{stopped}:** RP = L̄ + 3 S_L = **{paper['rp_mm']:.4f} mm** "
                f"(L̄ {paper['l_mean_mm']:.4f}, S_L {paper['s_l_mm']:.4f} mm, "
                f"{paper['visits']} visits; paper: 0.021 mm LR Mate, 0.08 mm M-20iA)"
            )
        iso = rec.get("iso")
        if iso is not None:
            rows = "| pose | AP_p [mm] | RP_l [mm] | RP a, b, c [°] |\n|---|---|---|---|\n"
            for p in iso["poses"]:
                abc = ", ".join(f"{v:.4f}" for v in p["RP_abc_deg"])
                rows += f"| {p['pose']} | {p['AP_p_mm']:.3f} | {p['RP_l_mm']:.4f} | ±{abc} |\n"
            lines.append(
                f"**ISO 9283:** cube {iso['cube_side_mm']:.0f} mm, {iso['cycles']} cycles "
                "P1 → P5 → P4 → P3 → P2, measured by the tracker\n\n" + rows
            )
        self.result.content = "\n\n".join(lines) or "_No test run yet._"


class CalibrationPanel:
    """Measure, identify and validate; the results, the O1 curve and the error histogram."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        self.candidates = Field(app, inputs.CANDIDATES, 800)
        self.selected = Field(app, inputs.SELECTED, 100)
        self.filter = gui.add_dropdown("Filter of the frames", FILTERS, initial_value="rms")
        self.frames = Field(app, inputs.FRAMES, 80)
        self.compliance = gui.add_checkbox("With J2, J3 compliance", False)
        self.fast = gui.add_checkbox(
            "Simulate at full speed", True, hint="800 poses take 50 min in real time"
        )
        self.start = gui.add_button("Start / continue calibration", color="green")
        reads = (self.candidates, self.selected, self.frames)
        app.listen(self.start.on_click, app.on(self._start, reads=reads))
        self.stop = gui.add_button("Stop (keeps what was measured)", color="orange")
        app.listen(self.stop.on_click, app.on(app.session.stop))
        self.identify = gui.add_button("Identify from what was measured")
        app.listen(self.identify.on_click, app.on(self._identify, reads=(self.selected,)))
        self.use = gui.add_checkbox("Controller uses the calibrated model", False)
        app.editable(self.use, self._use)
        self.label = gui.add_markdown("", visible=False)
        self.bar = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.summary = gui.add_markdown("_Not calibrated yet._")
        common: dict[str, Any] = {"aspect": 2.0}
        self.o1 = gui.add_uplot(
            (np.array([1.0, 2.0]), np.zeros(2)),
            ({"label": "poses"}, {"label": "O1", "stroke": "#1f77b4", "width": 1.5}),
            title="O1 against the number of poses (greedy D-optimal)",
            scales={"x": {"time": False, "auto": True}},
            **common,
        )
        self.histogram = gui.add_uplot(
            (np.array([0.0, 1.0]), np.zeros(2)),
            (
                {"label": "error [mm]"},
                {
                    "label": "poses",
                    "stroke": "#2ca02c",
                    "fill": "rgba(44, 160, 44, 0.25)",
                    "width": 1.5,
                    "points": {"show": False},
                },
            ),
            title="Validation errors after calibration (against the tracker)",
            scales={"x": {"time": False, "auto": True}},
            **common,
        )
        for h in (self.filter, self.compliance, self.fast):
            app.watch_only(h)
        self._plotted: Any = None
        self.mirror = Mirror()

    def _start(self) -> None:
        self.app.session.run_calibration(
            self.candidates.value,
            self.selected.value,
            filter=self.filter.value,
            frames=self.frames.value,
            compliance=bool(self.compliance.value),
            full_speed=bool(self.fast.value),
        )

    def _identify(self) -> None:
        self.app.session.identify_calibration(
            self.selected.value, compliance=bool(self.compliance.value)
        )

    def _use(self) -> None:
        self.app.session.use_calibrated_model(bool(self.use.value))

    def refresh(self, snap: Snapshot) -> None:
        met = snap.metrology
        _progress(self.bar, self.label, snap, CALIBRATION)
        idle = snap.busy is None and snap.alarm is None
        self.start.disabled = not idle
        self.identify.disabled = not idle or met.measurement is None
        self.stop.disabled = snap.busy != CALIBRATION
        lines = []
        m = met.measurement
        if m is not None:
            state = "complete" if m.complete else "stopped, kept: Start continues it"
            lines.append(
                f"**Measured:** {m.measured} of {m.planned} configurations "
                f"({m.skipped} skipped; {m.filter} of {m.frames} frames) — {state}"
            )
        cal = met.calibration
        if cal is not None:
            lines.append(self._table(cal))
            if self._plotted is not cal:
                self._plot(cal)
        lines.append(f"**Controller model:** {met.model_in_use}")
        self.summary.content = "\n\n".join(lines)
        self.mirror.show(self.use, met.model_in_use == "calibrated")

    def _table(self, cal: Mapping[str, Any]) -> str:
        sel, every = cal["observability_selected"], cal["observability_all"]
        u, c = cal["uncalibrated"], cal["calibrated"]

        def row(name: str, v: dict) -> str:
            a, t = v["against_measurement"], v["against_truth"]
            return (
                f"| {name} | {a['mean_mm']:.4f} | {a['max_mm']:.4f} | {t['mean_mm']:.4f} | "
                f"{t['max_mm']:.4f} |\n"
            )

        errors = (
            "| held-out poses | mean [mm] | max [mm] | mean, truth | max, truth |\n"
            "|---|---|---|---|---|\n" + row("nominal model", u) + row("calibrated", c)
        )
        obs = "| | O1 | O2 | O3 | O4 | O5 | cond. |\n|---|---|---|---|---|---|---|\n" + "".join(
            f"| {name} | {o['O1']:.4g} | {o['O2']:.4g} | {o['O3']:.4g} | {o['O4']:.4g} | "
            f"{o['O5']:.4g} | {o['condition']:.1f} |\n"
            for name, o in ((f"{sel['poses']} chosen", sel), (f"all {every['poses']}", every))
        )
        return (
            f"**{cal['model']}**: {cal['parameters']} parameters, rank {cal['rank']}, "
            f"condition {cal['condition']:.1f}, noise σ̂ {cal['sigma_mm']:.4f} mm; "
            f"{cal['poses_identified']} poses identified, {cal['poses_validated']} validated "
            f"(paper: 0.092 mm mean, 0.266 mm max)\n\n{errors}\n{obs}\n"
            f"O1 of {sel['poses']} random poses: {cal['o1_random']:.4g}"
        )

    def _plot(self, cal: Mapping[str, Any]) -> None:
        curve = np.asarray(cal["o1_curve"], dtype=np.float64)
        n = np.arange(1, len(curve) + 1, dtype=np.float64)
        keep = curve > 0
        if keep.sum() >= 2:
            self.o1.data = (n[keep], curve[keep])
        h = cal["histogram_mm"]
        edges = np.asarray(h["edges"], dtype=np.float64)
        counts = np.asarray(h["counts"], dtype=np.float64)
        if len(counts):
            self.histogram.data = _outline(edges, counts)
        self._plotted = cal
