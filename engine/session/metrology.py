"""The metrology an operator runs from a session: the repeatability tests and the static
calibration, with their progress, their results, and the measurement kept across a Stop.

Everything here runs on the session's cell thread, inside its commands; the records are plain
values (mm, degrees) for the snapshot.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from engine.calibration.chain import position_only
from engine.calibration.export import controller_model
from engine.calibration.measure import Measurement, MeasureSettings
from engine.calibration.plan import measured_point
from engine.errors import CalibrationError, InputError
from engine.session.snapshot import MeasurementView, MetrologyView
from engine.sim.calibration import CalibrationRun, calibrate, measure_cell
from engine.sim.experiment import Experiment
from engine.sim.repeatability import iso_test, paper_test

Progress = Callable[[int, int], None]

REPEATABILITY_KINDS = ("paper", "iso")
MIN_VISITS, MAX_VISITS = 2, 100  # of a repeatability test (visits or cycles)
MAX_CANDIDATES = 2000
MIN_SELECTED = 10  # ⌈27 / 3⌉ + 1: fewer poses cannot determine the 27 parameters


@dataclass
class _Plan:
    """A calibration being measured: what was asked, and what was measured so far."""

    candidates: int
    settings: MeasureSettings
    seed: int
    measurement: Measurement = field(default_factory=Measurement)

    def next_index(self) -> int:
        done = self.measurement.planned + [k for k, _ in self.measurement.skipped]
        return max(done) + 1 if done else 0

    def complete(self) -> bool:
        return self.next_index() >= self.candidates


def check_calibration_request(candidates: object, selected: object, filter: object) -> None:
    """Refuse what a calibration cannot run with, naming what is allowed."""
    for name, value, lo, hi in (
        ("configurations to measure", candidates, MIN_SELECTED + 1, MAX_CANDIDATES),
        ("poses to identify from", selected, MIN_SELECTED, MAX_CANDIDATES - 1),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise InputError(f"{name} {value!r} invalid; allowed an integer {lo}..{hi}")
    assert isinstance(candidates, int) and isinstance(selected, int)
    if selected >= candidates:
        raise InputError(
            f"poses to identify from ({selected}) must be fewer than the configurations "
            f"measured ({candidates}): the others validate"
        )
    MeasureSettings(filter=str(filter)).check()


class Metrology:
    """The session's metrology state."""

    def __init__(self) -> None:
        self.repeatability: dict[str, dict] = {}
        self.plan: _Plan | None = None
        self.run: CalibrationRun | None = None
        self.result: dict | None = None
        self.model_in_use = "nominal"
        self._taught_tool: np.ndarray | None = None  # UT1 as taught, while the model is in use
        self.discarded = 0  # poses of an earlier request the last measurement started over from
        self._shown: tuple[dict, MappingProxyType] | None = None  # the result, as viewed
        self._lock = threading.Lock()

    # -- repeatability ----------------------------------------------------------------

    def repeatability_test(
        self, exp: Experiment, kind: str, count: int, progress: Progress, stop: threading.Event
    ) -> str:
        if kind == "paper":
            test = paper_test(exp.cell, visits=count, progress=progress, stop=stop)
            rec = test.as_record() | {
                "readings_mm": np.round(test.readings * 1e3, 5).tolist(),
                "stopped": stop.is_set(),
            }
            text = f"RP = {rec['rp_mm']:.4f} mm over {rec['visits']} visits"
        else:
            iso = iso_test(exp.cell, cycles=count, progress=progress, stop=stop)
            rec = iso.as_record() | {"stopped": stop.is_set()}
            worst = max(p["RP_l_mm"] for p in rec["poses"])
            text = f"{rec['cycles']} cycles; RP_l at most {worst:.4f} mm"
        with self._lock:
            self.repeatability[kind] = rec
        return text

    # -- calibration ------------------------------------------------------------------

    def measure(
        self,
        exp: Experiment,
        candidates: int,
        settings: MeasureSettings,
        seed: int,
        progress: Progress,
        stop: threading.Event,
    ) -> Measurement:
        """Measure the planned configurations; a plan stopped before with the same request is
        continued where it stopped."""
        plan = self.plan
        same = (
            plan is not None
            and plan.candidates == candidates
            and plan.settings == settings
            and plan.seed == seed
        )
        self.discarded = 0
        if not same:
            self.discarded = 0 if plan is None else len(plan.measurement)
            plan = _Plan(candidates, settings, seed)
            with self._lock:
                self.plan, self.run, self.result = plan, None, None
        assert plan is not None
        if not plan.complete():
            measure_cell(
                exp.cell,
                candidates,
                settings=settings,
                seed=seed,
                into=plan.measurement,
                progress=progress,
                stop=stop,
                first=plan.next_index(),
            )
        return plan.measurement

    def identify(self, exp: Experiment, selected: int, compliance: bool, seed: int) -> str:
        plan = self.plan
        if plan is None or len(plan.measurement) == 0:
            raise CalibrationError("nothing measured yet: start a calibration first")
        run = calibrate(
            exp.cell,
            plan.measurement,
            selected=selected,
            free=position_only(compliance=compliance),
            seed=seed,
        )
        rec = run.as_record()
        rec["complete"] = plan.complete()
        rec["planned"] = plan.candidates
        with self._lock:
            self.run, self.result = run, rec
        cal = rec["calibrated"]["against_measurement"]
        return (
            f"{rec['poses_identified']} poses identified, {rec['poses_validated']} validated: "
            f"{cal['mean_mm']:.3f} mm mean, {cal['max_mm']:.3f} mm max"
        )

    def use_model(self, exp: Experiment, calibrated: bool) -> str:
        """Load the calibrated arm (its World where the calibration puts the robot's base,
        UT1's TCP moved to where the calibrated point puts it, UT1's rotation as taught), or
        the nominal arm with the tool frame as it was."""
        cell = exp.cell
        ctl = cell.controller
        if not calibrated:
            ctl.load_model(cell.nominal)
            if self._taught_tool is not None:
                exp.link.set_tool_frame(1, self._taught_tool)
                self._taught_tool = None
            self.model_in_use = "nominal"
            return "the controller now moves with the nominal model and UT1 as taught"
        run = self.run
        if run is None:
            raise CalibrationError("no calibration identified yet: run one first")
        if any(n.endswith(".c") for n in run.identification.free.names):
            raise CalibrationError(
                "this calibration identified the J2, J3 compliances, which a controller does "
                "not apply: identify without them to move with the model"
            )
        cm = controller_model(cell.nominal, run.nominal, run.identification.model)
        taught = self._taught_tool if self._taught_tool is not None else ctl.utools[1].copy()
        T_F_T = cm.tool_frame(taught, measured_point(cell.spec)[0])
        ctl.load_model(cm.arm)
        exp.link.set_tool_frame(1, T_F_T)
        self._taught_tool = taught
        self.model_in_use = "calibrated"
        moved = float(np.linalg.norm(T_F_T[:3, 3] - taught[:3, 3]) * 1e3)
        return (
            f"the controller now moves with the calibrated model (UT1's TCP moved {moved:.3f} mm)"
        )

    def view(self) -> MetrologyView:
        """The state as a snapshot shows it."""
        with self._lock:
            plan = self.plan
            measured = None
            if plan is not None:
                m = plan.measurement
                measured = MeasurementView(
                    planned=plan.candidates,
                    measured=len(m),
                    skipped=len(m.skipped),
                    filter=plan.settings.filter,
                    frames=plan.settings.frames,
                    complete=plan.complete(),
                )
            result = self.result
            if result is not None and (self._shown is None or self._shown[0] is not result):
                self._shown = (result, MappingProxyType(result))  # one view per result
            return MetrologyView(
                repeatability=MappingProxyType(
                    {k: MappingProxyType(v) for k, v in self.repeatability.items()}
                ),
                measurement=measured,
                calibration=None if result is None or self._shown is None else self._shown[1],
                model_in_use=self.model_in_use,
            )
