"""The operator's panels: Cell, Frames, Teach, Control and Result. Widgets and presentation
only: each button or edit becomes one call of the engine's `Session` (through `Hmi.command`,
which checks the control token and shows a refusal), and each panel shows a `Snapshot`."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from engine.cell.description import cell_path, load_cell
from engine.dpc.rest_estimate import CONFIDENCE
from engine.errors import InputError
from engine.session import RunView, Snapshot
from engine.session.session import AXES, JOG_FRAMES, WORKPIECE_METHODS
from engine.sim.experiment import TABLE1_INITIAL_ERROR, check_initial_error
from hmi import inputs
from hmi.fields import Field
from hmi.inputs import MODE_LABELS, ControlForm, options_from_form, settings_from_form
from hmi.markdown import plain

if TYPE_CHECKING:
    from hmi.app import Hmi


def cell_names() -> list[str]:
    """The cells shipped in ``robots/`` (by file name)."""
    return sorted(p.stem for p in cell_path("lrmate200ic").parent.glob("*.toml"))


def _fmt(values: Any, digits: int = 3) -> str:
    return ", ".join(f"{float(v):+.{digits}f}" for v in values)


def _error_table(rows: list[tuple[str, Any]]) -> str:
    head = "| | X | Y | Z | W | P | R |\n|---|---|---|---|---|---|---|\n"
    body = ""
    for name, v in rows:
        if v is None:
            body += f"| {name} | – | | | | | |\n"
        else:
            body += f"| {name} | " + " | ".join(f"{float(x):+.4f}" for x in v) + " |\n"
    return head + body


class Mirror:
    """Writes engine values into widgets only when the engine's value changed, so that an
    operator's edit in progress is not overwritten by a refresh."""

    def __init__(self) -> None:
        self._shown: dict[int, Any] = {}

    def show(self, handle: Any, value: Any) -> None:
        key = id(handle)
        if self._shown.get(key, object()) != value:
            self._shown[key] = value
            handle.value = value

    def forget(self) -> None:
        self._shown.clear()


class CellPanel:
    """Robot, seed, simulation settings, how a reset sets the cell up; the cube's place."""

    def __init__(self, app: Hmi) -> None:
        gui, snap = app.server.gui, app.session.snapshot()
        self.app = app
        assert snap.sim is not None  # the Cell tab is the simulation's
        opts, spec = snap.sim.options, snap.spec
        self.robot = gui.add_dropdown("Robot", cell_names(), initial_value=snap.robot)
        self.seed = Field(app, inputs.SEED, snap.sim.seed)
        self.noise = Field(app, inputs.NOISE, opts.noise_scale)
        self.errors = Field(app, inputs.ERRORS, opts.error_scale)
        self.tracker_latency = Field(app, inputs.TRACKER_LATENCY, _ms(spec.tracker.latency))
        self.pc_latency = Field(app, inputs.PC_LATENCY, _ms(spec.controller.pc_latency))
        self.initial = Field(
            app,
            inputs.START_ERROR,
            tuple(float(v) for v in TABLE1_INITIAL_ERROR),
            on_commit=self._check_initial,
            hint="X, Y, Z [mm], W, P, R [°] from the pose taught at a reset",
        )
        self.over_hole = gui.add_checkbox(
            "Teach over the hole", False, hint="Set up for the insertion task (dpc run --insert)"
        )
        self.reset = gui.add_button("Reset cell", hint="A new cell, set up as at the start")
        read = (self.seed, self.noise, self.errors, self.tracker_latency, self.pc_latency)
        app.listen(self.reset.on_click, app.on(self._reset, reads=(*read, self.initial)))
        with gui.add_folder("Workpiece (cube)"):
            self.move_xyz = Field(app, inputs.MOVE_MM, (0.0, 0.0, 0.0))
            self.move_wpr = Field(app, inputs.TURN_DEG, (0.0, 0.0, 0.0))
            self.move = gui.add_button("Move cube")
            app.listen(self.move.on_click, app.on(self._move, reads=(self.move_xyz, self.move_wpr)))
            self.gizmo_on = gui.add_checkbox("Move with the gizmo", False)
            app.editable(self.gizmo_on, self._gizmo)
        app.watch_only(self.robot)
        app.watch_only(self.over_hole)
        self.mirror = Mirror()

    def _check_initial(self) -> None:
        check_initial_error(self.app.session.snapshot().spec, self.initial.value)

    def _reset(self) -> None:
        robot = self.robot.value
        file = load_cell(robot)  # the latencies a cell file gives are not overridden
        tracker_ms, pc_ms = self.tracker_latency.value, self.pc_latency.value
        options = options_from_form(self.noise.value, self.errors.value, tracker_ms, pc_ms)
        if math.isclose(tracker_ms, file.tracker.latency * 1e3):
            options = replace(options, tracker_latency=None)
        if math.isclose(pc_ms, file.controller.pc_latency * 1e3):
            options = replace(options, pc_latency=None)
        self.app.session.reset(
            robot,
            seed=self.seed.value,
            options=options,
            initial_error_mmdeg=list(self.initial.value),
            over_hole=bool(self.over_hole.value),
        )

    def _move(self) -> None:
        self.app.session.move_workpiece([*self.move_xyz.value, *self.move_wpr.value])

    def _gizmo(self) -> None:
        self.app.show_gizmo(bool(self.gizmo_on.value))

    def refresh(self, snap: Snapshot) -> None:
        """Show the cell as it is (after a reset: its robot, seed, settings, latencies)."""
        spec, sim = snap.spec, snap.sim
        if sim is None:
            return
        self.mirror.show(self.robot, snap.robot)
        self.seed.show(sim.seed)
        self.noise.show(sim.options.noise_scale)
        self.errors.show(sim.options.error_scale)
        self.tracker_latency.show(_ms(spec.tracker.latency))
        self.pc_latency.show(_ms(spec.controller.pc_latency))


class NetworkPanel:
    """The cell over the network: where it is, what is known of it, the link's state."""

    def __init__(self, app: Hmi) -> None:
        self.state = app.server.gui.add_markdown("")

    def refresh(self, snap: Snapshot) -> None:
        b = snap.backend
        truth = (
            "a truth port: the true error and the TriCal are shown"
            if b.truth
            else "no truth source: the verdict rests on the tracker's measurement alone"
        )
        link = "answering" if snap.link_fault is None else f"**not answering** ({snap.link_fault})"
        self.state.content = (
            f"**Cell:** {plain(snap.robot_model)} over the network: {plain(b.description)}\n\n"
            f"**Known:** {truth}\n\n**Controller:** {link}\n\n**E-STOP here:** "
            f"{plain(b.estop)}\n\n_The simulation's settings, probing with the simulated "
            "probe, the cube's move and the metrology tabs belong to the simulated cell._"
        )


class FramesPanel:
    """Probing the user and the workpiece frames, the TCP by pivoting; their residuals."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        gui.add_markdown(
            "Three points with the probe: origin, on +X, in the XY plane; or 3-2-1 on the "
            "cube's faces: four on the top (plane), three along a side (line), one on the end."
        )
        simulated = app.session.snapshot().backend.simulated  # the probe is the simulation's
        self.user = gui.add_button("Probe user frame (U)", visible=simulated)
        app.listen(self.user.on_click, app.on(app.session.probe_user_frame))
        self.method = gui.add_dropdown(
            "Workpiece by", WORKPIECE_METHODS, initial_value="3-2-1", visible=simulated
        )
        app.watch_only(self.method)
        self.workpiece = gui.add_button("Probe workpiece frame (W)", visible=simulated)
        app.listen(
            self.workpiece.on_click,
            app.on(lambda: app.session.probe_workpiece_frame(self.method.value)),
        )
        self.tcp = gui.add_button("TCP by pivoting")
        app.listen(self.tcp.on_click, app.on(app.session.pivot_tcp))
        self.report = gui.add_markdown("_Nothing probed yet._")

    def refresh(self, snap: Snapshot) -> None:
        frames = snap.frames
        lines = [f"**User frame used by the cycles:** {frames.user_frame}"]
        for r, title in ((frames.user, "User frame U"), (frames.workpiece, "Workpiece frame W")):
            if r is not None:
                d = r.deviation_mmdeg
                res = r.residuals_mm
                fit = "".join(f"; {k.replace('_', ' ')} {v:.4f} mm" for k, v in res.items())
                lines.append(
                    f"**{title}** ({r.method}): squareness "
                    f"{r.squareness_deg:.4f}°{fit}; against {r.against}: "
                    f"{_fmt(d[:3])} mm, {_fmt(d[3:])} °"
                )
        tcp = frames.tcp
        if tcp is not None:
            lines.append(
                f"**TCP (pivot, {tcp.poses} poses, {tcp.max_rotation_deg:g}°)**: the "
                f"controller's TCP at {_fmt(tcp.tcp_in_T_mm)} mm in the tool's target "
                f"frame; residual RMS {tcp.rms_residual_mm:.4f} mm"
            )
        self.report.content = "\n\n".join(lines)


class TeachPanel:
    """Jogging in the user or tool frame, teaching, the list of taught poses."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        self.pendant = gui.add_markdown("")
        self.frame = gui.add_dropdown("Jog frame", JOG_FRAMES, initial_value="user")
        self.step_mm = Field(app, inputs.STEP_MM, 1.0)
        self.step_deg = Field(app, inputs.STEP_DEG, 0.5)
        self.plus = gui.add_button_group("Jog +", AXES)
        self.minus = gui.add_button_group("Jog −", AXES)
        app.listen(self.plus.on_click, lambda e: self._jog(e, +1))
        app.listen(self.minus.on_click, lambda e: self._jog(e, -1))
        simulated = app.session.snapshot().backend.simulated  # the hole is the simulation's
        self.hole = gui.add_button(
            "Jog over the hole", hint="The insertion task's start", visible=simulated
        )
        app.listen(self.hole.on_click, app.on(app.session.jog_over_hole))
        self.name = gui.add_text("Pose name", "", hint="Plain text, 1 to 32 characters")
        self.teach = gui.add_button("Teach desired pose", color="blue")
        app.listen(self.teach.on_click, app.on(self._teach))
        self.poses = gui.add_dropdown("Taught poses", ["P1"], initial_value="P1")
        app.listen(self.poses.on_update, lambda e: app.edit(e, self.poses, self._select))
        self.goto = gui.add_button("Move to selected pose")
        app.listen(self.goto.on_click, app.on(app.session.move_to_taught))
        self.list = gui.add_markdown("")
        app.watch_only(self.frame)
        app.watch_only(self.name)
        self.mirror = Mirror()

    def _jog(self, event: Any, sign: int) -> None:
        """One jog along the button's axis, by the step the field shows (committed first)."""
        axis = event.target.value
        step = self.step_mm if AXES.index(axis) < 3 else self.step_deg
        jog = lambda: self.app.session.jog(self.frame.value, axis, sign * step.value)  # noqa: E731
        self.app.command(event, jog, reads=(step,))

    def _teach(self) -> None:
        name = self.name.value.strip() or None
        self.app.session.teach(name)
        self.name.value = ""  # type: ignore[misc]

    def _select(self) -> None:
        names = [t.name for t in self.app.session.snapshot().taught]
        self.app.session.select(names.index(self.poses.value))

    def refresh(self, snap: Snapshot) -> None:
        p = snap.pendant_mmdeg
        self.pendant.content = (
            "**Position (UF1, UT1)** not read yet"
            if p is None
            else f"**Position (UF1, UT1)** X {p[0]:.3f} Y {p[1]:.3f} Z {p[2]:.3f} mm · "
            f"W {p[3]:.3f} P {p[4]:.3f} R {p[5]:.3f}°"
        )
        names = tuple(t.name for t in snap.taught)
        if tuple(self.poses.options) != names:
            self.poses.options = names
            self.mirror.forget()
        if snap.selected is not None:
            self.mirror.show(self.poses, names[snap.selected])
        rows = "| | pose | X, Y, Z [mm] in W | W, P, R [°] | frames | ±mm |\n"
        rows += "|---|---|---|---|---|---|\n"
        for k, t in enumerate(snap.taught):
            mark = "**>**" if k == snap.selected else ""
            x = t.xyzwpr_W
            rows += (
                f"| {mark} | {plain(t.name)} | {x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f} | "
                f"{x[3]:.3f}, {x[4]:.3f}, {x[5]:.3f} | {t.frames} | {t.standard_error_mm:.4f} |\n"
            )
        self.list.content = rows


GAINS_UNUSED = (
    "_Kp, Ki, Kd: not used by the stepwise cycle, which averages frames at rest until the "
    "error is known well enough (at most the filter length), then corrects all of it at once._"
)


class ControlPanel:
    """Mode, filter, gains per axis, tolerances, insertion; Start DPC and Stop."""

    def __init__(self, app: Hmi) -> None:
        gui, snap = app.server.gui, app.session.snapshot()
        self.app = app
        s = snap.settings
        self.preset = gui.add_dropdown(
            "Preset", ("paper", "best", "custom"), initial_value=snap.algorithm
        )
        self.mode = gui.add_dropdown(
            "Mode", tuple(MODE_LABELS.values()), initial_value=MODE_LABELS[s.mode]
        )
        self.filter = gui.add_dropdown(
            "Filter", ("block_rms", "sliding", "stepwise"), initial_value=s.filter
        )
        kp, ki, kd = s.gains.arrays()
        apply = self._apply
        self.length = Field(app, inputs.FILTER_LENGTH, s.filter_length, on_commit=apply)
        self.kp = Field(app, inputs.KP, _axes(kp), on_commit=apply)
        self.ki = Field(app, inputs.KI, _axes(ki), on_commit=apply)
        self.kd = Field(app, inputs.KD, _axes(kd), on_commit=apply)
        self.gains_note = gui.add_markdown("")
        self.tol_mm = Field(app, inputs.TOLERANCE_MM, _tol_mm(s.tolerance_pos), on_commit=apply)
        self.tol_deg = Field(app, inputs.TOLERANCE_DEG, _tol_deg(s.tolerance_rot), on_commit=apply)
        self.fields = (self.length, self.kp, self.ki, self.kd, self.tol_mm, self.tol_deg)
        self.insert = gui.add_checkbox(
            "Insert after convergence", snap.insert, visible=snap.backend.simulated
        )
        self.start = gui.add_button("Start DPC", color="green")
        app.listen(self.start.on_click, app.on(app.session.start_cycle, reads=self.fields))
        self.stop = gui.add_button("Stop", color="orange")
        app.listen(self.stop.on_click, app.on(app.session.stop))
        app.listen(self.preset.on_update, lambda e: app.edit(e, self.preset, self._preset))
        app.editable(self.insert, self._insert)
        app.editable(self.mode, self._apply)
        app.editable(self.filter, self._apply)
        self.mirror = Mirror()

    def _insert(self) -> None:
        self.app.session.configure(insert=bool(self.insert.value))

    def _preset(self) -> None:
        if self.preset.value != "custom":
            modes = {label: mode for mode, label in MODE_LABELS.items()}
            self.app.session.load_preset(self.preset.value, modes.get(self.mode.value))

    def _apply(self) -> None:
        """The settings the widgets hold (the fields' values in force) to the engine."""
        form = ControlForm(
            self.mode.value,
            self.filter.value,
            self.length.value,
            self.kp.value,
            self.ki.value,
            self.kd.value,
            self.tol_mm.value,
            self.tol_deg.value,
        )
        snap = self.app.session.snapshot()
        settings = settings_from_form(form, snap.settings)  # raises before the engine sees it
        if settings.mode != snap.settings.mode and snap.algorithm != "custom":
            self.app.session.load_preset(snap.algorithm, settings.mode)  # the preset's gains
        elif settings.as_record() != snap.settings.as_record():
            self.app.session.configure(settings, algorithm="custom")

    def refresh(self, snap: Snapshot, *, force: bool = False) -> None:
        """Show the engine's settings (all of them with ``force``: after a refused edit)."""
        if force:
            self.mirror.forget()
            for f in self.fields:
                f.forget()
        s, m = snap.settings, self.mirror
        kp, ki, kd = s.gains.arrays()
        m.show(self.preset, snap.algorithm)
        m.show(self.mode, MODE_LABELS[s.mode])
        m.show(self.filter, s.filter)
        self.length.show(s.filter_length)
        self.kp.show(_axes(kp))
        self.ki.show(_axes(ki))
        self.kd.show(_axes(kd))
        self.tol_mm.show(_tol_mm(s.tolerance_pos))
        self.tol_deg.show(_tol_deg(s.tolerance_rot))
        for f in (self.kp, self.ki, self.kd):  # what the cycle does not use is not offered
            f.handle.disabled = not s.uses_gains
        self.gains_note.content = "" if s.uses_gains else GAINS_UNUSED
        m.show(self.insert, snap.insert)
        running = snap.busy == "Correction cycle"
        self.start.disabled = snap.busy is not None or snap.alarm is not None
        self.stop.disabled = not running


def _ending(r: RunView) -> str:
    """What the verdict rests on and where the cycle left the robot, as the engine says."""
    kept = ", ".join(f"{n} {k}" for k, n in r.frames_kept_out.items() if n)
    lines = [
        f"**Verdict:** {plain(r.verdict_basis)}" if r.verdict_basis else "",
        f"**Robot left:** {plain(r.safe_state or '')}",
        f"**Frames kept out:** {plain(kept)}" if kept else "",
        f"**Cause:** {plain(r.cause)}" if r.cause else "",
    ]
    return "".join(f"\n\n{line}" for line in lines if line)


class ResultPanel:
    """The last run's outcome and the history of runs, each downloadable."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        self.state = gui.add_markdown("**No run yet.** Take control, then Start DPC.")
        self.history = gui.add_markdown("")
        self.run = Field(app, inputs.RUN, 1, anyone=True)  # any browser may download
        self.download = gui.add_button("Download run record")
        app.listen(self.download.on_click, self._download)

    def _download(self, event: Any) -> None:
        client = event.client
        if client is None or not self.run.commit(client):
            return
        try:
            run = self.app.session.history.get(self.run.value)
        except InputError as e:
            self.app.notify(client, "Download refused", str(e), "red")
            return
        client.send_file_download(run.filename(), run.archive())

    def refresh(self, snap: Snapshot) -> None:
        r = snap.last_run
        if r is not None:
            self.state.content = _result(r)
        truth = snap.backend.truth
        rows = "| # | mode | result | t [s] |" + (" true mm | true ° |" if truth else "")
        rows += "\n|---|---|---|---|" + ("---|---|" if truth else "") + "\n"
        for run in snap.runs[-10:]:
            t = run.time_to_tolerance_s
            rows += (
                f"| {run.number} | {run.mode} | {plain(_grade(run))} | "
                f"{'–' if t is None else f'{t:.2f}'} |"
            )
            if truth:
                rows += f" {_opt(run.true_pos_mm)} | {_opt(run.true_rot_deg)} |"
            rows += "\n"
        self.history.content = f"**Runs** ({len(snap.runs)})\n\n" + rows


def _grade(r: RunView) -> str:
    """PASS or FAIL by the TriCal where there is one; the measured verdict where not."""
    if not r.converged:
        return r.reason
    if r.passed is None:
        return "in tolerance (measured)"
    return "PASS" if r.passed else "FAIL"


def _opt(value: float | None) -> str:
    return "–" if value is None else f"{value:.4f}"


def _result(r: RunView) -> str:
    """The last run's outcome, as the Result tab shows it."""
    head = "Converged" if r.converged else f"Not converged — {plain(r.reason)}"
    verdict = "" if r.passed is None else f"### {'PASS' if r.passed else 'FAIL'}\n\n"
    t = r.time_to_tolerance_s
    rows: list[tuple[str, Any]] = [("measured (mm, °)", r.final_error_measured)]
    if r.verdict_bound:
        rows.append((f"bound, {CONFIDENCE:g}σ (mm, °)", r.verdict_bound))
    if r.final_error_true is not None:
        rows.append(("true (mm, °)", r.final_error_true))
    trical = r.trical_mm
    if r.final_error_true is None:
        check = "\n**Independent check:** none (no truth source, no TriCal on this cell)"
    else:
        check = f"\n**TriCal [mm]:** {'beyond travel' if trical is None else _fmt(trical)}"
    return (
        f"## {head}\n\n{verdict}"
        f"Run {r.number} · {plain(r.robot)} · {MODE_LABELS[r.mode]} · "
        f"{plain(r.algorithm)} · pose {plain(r.taught or '')}\n\n"
        f"**Time to tolerance:** {'–' if t is None else f'{t:.2f} s'} · "
        f"**corrections:** {r.corrections}\n\n" + _error_table(rows) + check + _ending(r)
    )


def _ms(seconds: float) -> float:
    return round(seconds * 1e3, 3)


def _axes(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _tol_mm(metres: float) -> float:
    return round(metres * 1e3, 6)


def _tol_deg(radians: float) -> float:
    return round(math.degrees(radians), 6)
