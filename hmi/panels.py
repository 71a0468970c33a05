"""The operator's panels: Cell, Frames, Teach, Control and Result. Widgets and presentation
only: each button or edit becomes one call of the engine's `Session` (through `Hmi.command`,
which checks the control token and shows a refusal), and each panel shows a `Snapshot`."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from engine.cell.description import cell_path, load_cell
from engine.errors import InputError
from engine.session import Snapshot
from engine.session.session import AXES, JOG_FRAMES, WORKPIECE_METHODS
from engine.sim.experiment import TABLE1_INITIAL_ERROR
from engine.sim.options import ERROR_SCALE_MAX, NOISE_SCALE_MAX
from hmi.inputs import (
    MODE_LABELS,
    ControlForm,
    format_axes,
    initial_error_from,
    move_from,
    options_from_form,
    seed_from,
    settings_from_form,
)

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
        opts, spec = snap.options, snap.spec
        self.robot = gui.add_dropdown("Robot", cell_names(), initial_value=snap.robot)
        self.seed = gui.add_number("Seed", snap.seed, min=0, step=1)
        self.noise = gui.add_slider("Noise ×", 0.0, NOISE_SCALE_MAX, 0.1, opts.noise_scale)
        self.errors = gui.add_slider("Robot error ×", 0.0, ERROR_SCALE_MAX, 0.1, opts.error_scale)
        self.tracker_latency = gui.add_number(
            "Tracker latency [ms]", round(spec.tracker.latency * 1e3, 3), step=1.0
        )
        self.pc_latency = gui.add_number(
            "PC link latency [ms]", round(spec.controller.pc_latency * 1e3, 3), step=1.0
        )
        self.initial = gui.add_text(
            "Start error (mm, °)", format_axes(TABLE1_INITIAL_ERROR), hint="X, Y, Z, W, P, R"
        )
        self.over_hole = gui.add_checkbox(
            "Teach over the hole", False, hint="Set up for the insertion task (dpc run --insert)"
        )
        self.reset = gui.add_button("Reset cell", hint="A new cell, set up as at the start")
        self.reset.on_click(app.on(self._reset))
        with gui.add_folder("Workpiece (cube)"):
            self.move_xyz = gui.add_vector3("Move [mm]", (0.0, 0.0, 0.0), step=1.0)
            self.move_wpr = gui.add_vector3("Turn [deg]", (0.0, 0.0, 0.0), step=0.5)
            self.move = gui.add_button("Move cube")
            self.move.on_click(app.on(self._move))
            self.gizmo_on = gui.add_checkbox("Move with the gizmo", False)
            app.editable(self.gizmo_on, self._gizmo)
        inputs: tuple[Any, ...] = (self.robot, self.seed, self.noise, self.errors, self.initial)
        for h in (*inputs, self.tracker_latency, self.pc_latency, self.move_xyz, self.move_wpr):
            app.watch_only(h)
        app.watch_only(self.over_hole)
        self.mirror = Mirror()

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
            seed=seed_from(self.seed.value),
            options=options,
            initial_error_mmdeg=initial_error_from(self.initial.value),
            over_hole=bool(self.over_hole.value),
        )

    def _move(self) -> None:
        self.app.session.move_workpiece(move_from(self.move_xyz.value, self.move_wpr.value))

    def _gizmo(self) -> None:
        self.app.show_gizmo(bool(self.gizmo_on.value))

    def refresh(self, snap: Snapshot) -> None:
        """Show the cell as it is (after a reset: its robot, seed, settings, latencies)."""
        m, spec = self.mirror, snap.spec
        m.show(self.robot, snap.robot)
        m.show(self.seed, snap.seed)
        m.show(self.noise, snap.options.noise_scale)
        m.show(self.errors, snap.options.error_scale)
        m.show(self.tracker_latency, round(spec.tracker.latency * 1e3, 3))
        m.show(self.pc_latency, round(spec.controller.pc_latency * 1e3, 3))


class FramesPanel:
    """Probing the user and the workpiece frames, the TCP by pivoting; their residuals."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        gui.add_markdown(
            "Three points with the probe: origin, on +X, in the XY plane; or 3-2-1 on the "
            "cube's faces: four on the top (plane), three along a side (line), one on the end."
        )
        self.user = gui.add_button("Probe user frame (U)")
        self.user.on_click(app.on(app.session.probe_user_frame))
        self.method = gui.add_dropdown("Workpiece by", WORKPIECE_METHODS, initial_value="3-2-1")
        app.watch_only(self.method)
        self.workpiece = gui.add_button("Probe workpiece frame (W)")
        self.workpiece.on_click(
            app.on(lambda: app.session.probe_workpiece_frame(self.method.value))
        )
        self.tcp = gui.add_button("TCP by pivoting")
        self.tcp.on_click(app.on(app.session.pivot_tcp))
        self.report = gui.add_markdown("_Nothing probed yet._")

    def refresh(self, snap: Snapshot) -> None:
        lines = [f"**User frame used by the cycles:** {snap.user_frame}"]
        for name, title in (("user", "User frame U"), ("workpiece", "Workpiece frame W")):
            r = snap.frames_report.get(name)
            if r is not None:
                d = r["deviation_mmdeg"]
                res = r.get("residuals_mm") or {}
                fit = "".join(f"; {k.replace('_', ' ')} {v:.4f} mm" for k, v in res.items())
                lines.append(
                    f"**{title}** ({r.get('method', 'three-point')}): squareness "
                    f"{r['squareness_deg']:.4f}°{fit}; against {r['against']}: "
                    f"{_fmt(d[:3])} mm, {_fmt(d[3:])} °"
                )
        tcp = snap.frames_report.get("tcp")
        if tcp is not None:
            lines.append(
                f"**TCP (pivot, {tcp['poses']} poses, {tcp['max_rotation_deg']:g}°)**: the "
                f"controller's TCP at {_fmt(tcp['tcp_in_T_mm'])} mm in the tool's target "
                f"frame; residual RMS {tcp['rms_residual_mm']:.4f} mm"
            )
        self.report.content = "\n\n".join(lines)


class TeachPanel:
    """Jogging in the user or tool frame, teaching, the list of taught poses."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        self.pendant = gui.add_markdown("")
        self.frame = gui.add_dropdown("Jog frame", JOG_FRAMES, initial_value="user")
        self.step_mm = gui.add_number("Step [mm]", 1.0, step=0.1)
        self.step_deg = gui.add_number("Step [deg]", 0.5, step=0.1)
        self.plus = gui.add_button_group("Jog +", AXES)
        self.minus = gui.add_button_group("Jog −", AXES)
        self.plus.on_click(lambda e: app.on(lambda: self._jog(e.target.value, +1))(e))
        self.minus.on_click(lambda e: app.on(lambda: self._jog(e.target.value, -1))(e))
        self.hole = gui.add_button("Jog over the hole", hint="The insertion task's start")
        self.hole.on_click(app.on(app.session.jog_over_hole))
        self.name = gui.add_text("Pose name", "")
        self.teach = gui.add_button("Teach desired pose", color="blue")
        self.teach.on_click(app.on(self._teach))
        self.poses = gui.add_dropdown("Taught poses", ["P1"], initial_value="P1")
        self.poses.on_update(lambda e: app.edit(e, self.poses, self._select))
        self.goto = gui.add_button("Move to selected pose")
        self.goto.on_click(app.on(app.session.move_to_taught))
        self.list = gui.add_markdown("")
        for h in (self.frame, self.step_mm, self.step_deg, self.name):
            app.watch_only(h)
        self.mirror = Mirror()

    def _jog(self, axis: str, sign: int) -> None:
        k = AXES.index(axis)
        step = self.step_mm.value if k < 3 else self.step_deg.value
        try:
            step = float(step)
        except (TypeError, ValueError):
            raise InputError(f"jog step {step!r} is not a number") from None
        self.app.session.jog(self.frame.value, axis, sign * step)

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
            f"**Position (UF1, UT1)** X {p[0]:.3f} Y {p[1]:.3f} Z {p[2]:.3f} mm · "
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
                f"| {mark} | {t.name} | {x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f} | "
                f"{x[3]:.3f}, {x[4]:.3f}, {x[5]:.3f} | {t.frames} | {t.standard_error_mm:.4f} |\n"
            )
        self.list.content = rows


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
        # A float widget: an int one would truncate 10.5 to 10 before the check sees it.
        self.length = gui.add_number("Filter length [frames]", float(s.filter_length), step=1.0)
        kp, ki, kd = s.gains.arrays()
        self.kp = gui.add_text("Kp (X…R)", format_axes(kp))
        self.ki = gui.add_text("Ki [1/s] (X…R)", format_axes(ki))
        self.kd = gui.add_text("Kd [s] (X…R)", format_axes(kd))
        self.tol_mm = gui.add_number("Tolerance [mm]", round(s.tolerance_pos * 1e3, 6), step=0.005)
        self.tol_deg = gui.add_number(
            "Tolerance [deg]", round(math.degrees(s.tolerance_rot), 6), step=0.005
        )
        self.insert = gui.add_checkbox("Insert after convergence", snap.insert)
        self.start = gui.add_button("Start DPC", color="green")
        self.start.on_click(app.on(app.session.start_cycle))
        self.stop = gui.add_button("Stop", color="orange")
        self.stop.on_click(app.on(app.session.stop))
        self.preset.on_update(lambda e: app.edit(e, self.preset, self._preset))
        app.editable(self.insert, self._insert)
        widgets: tuple[Any, ...] = (self.mode, self.filter, self.length, self.kp, self.ki)
        for h in (*widgets, self.kd, self.tol_mm, self.tol_deg):
            app.editable(h, self._apply)
        self.mirror = Mirror()

    def _insert(self) -> None:
        self.app.session.configure(insert=bool(self.insert.value))

    def _preset(self) -> None:
        if self.preset.value != "custom":
            modes = {label: mode for mode, label in MODE_LABELS.items()}
            self.app.session.load_preset(self.preset.value, modes.get(self.mode.value))

    def _apply(self) -> None:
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
        s, m = snap.settings, self.mirror
        kp, ki, kd = s.gains.arrays()
        m.show(self.preset, snap.algorithm)
        m.show(self.mode, MODE_LABELS[s.mode])
        m.show(self.filter, s.filter)
        m.show(self.length, float(s.filter_length))
        m.show(self.kp, format_axes(kp))
        m.show(self.ki, format_axes(ki))
        m.show(self.kd, format_axes(kd))
        m.show(self.tol_mm, round(s.tolerance_pos * 1e3, 6))
        m.show(self.tol_deg, round(math.degrees(s.tolerance_rot), 6))
        m.show(self.insert, snap.insert)
        running = snap.busy == "Correction cycle"
        self.start.disabled = snap.busy is not None or snap.alarm is not None
        self.stop.disabled = not running


class ResultPanel:
    """The last run's outcome and the history of runs, each downloadable."""

    def __init__(self, app: Hmi) -> None:
        gui = app.server.gui
        self.app = app
        self.state = gui.add_markdown("**No run yet.** Take control, then Start DPC.")
        self.history = gui.add_markdown("")
        self.run = gui.add_number("Run #", 1, min=1, step=1)
        self.download = gui.add_button("Download run record")
        self.download.on_click(self._download)
        app.watch_only(self.run, allow_all=True)

    def _download(self, event: Any) -> None:
        client = event.client
        if client is None:
            return
        try:
            run = self.app.session.history.get(int(self.run.value))
        except (InputError, TypeError, ValueError) as e:
            self.app.notify(client, "Download refused", str(e), "red")
            return
        client.send_file_download(run.filename(), run.archive())

    def refresh(self, snap: Snapshot) -> None:
        r = snap.last_run
        if r is not None:
            verdict = "PASS" if r["passed"] else "FAIL"
            head = "Converged" if r["converged"] else f"Not converged — {r['reason']}"
            t = r["time_to_tolerance_s"]
            trical = r["trical_mm"]
            self.state.content = (
                f"## {head}\n\n### {verdict}\n\n"
                f"Run {r['number']} · {r['robot']} · {MODE_LABELS[r['mode']]} · "
                f"{r['algorithm']} · pose {r['taught']}\n\n"
                f"**Time to tolerance:** {'–' if t is None else f'{t:.2f} s'} · "
                f"**corrections:** {r['corrections']}\n\n"
                + _error_table(
                    [
                        ("measured (mm, °)", r["final_error_measured"]),
                        ("true (mm, °)", r["final_error_true"]),
                    ]
                )
                + f"\n**TriCal [mm]:** {'beyond travel' if trical is None else _fmt(trical)}"
            )
        rows = "| # | mode | result | t [s] | true mm | true ° |\n|---|---|---|---|---|---|\n"
        for run in snap.runs[-10:]:
            t = run["time_to_tolerance_s"]
            result = ("PASS" if run["passed"] else "FAIL") if run["converged"] else run["reason"]
            rows += (
                f"| {run['number']} | {run['mode']} | {result} | "
                f"{'–' if t is None else f'{t:.2f}'} | {run['true_pos_mm']:.4f} | "
                f"{run['true_rot_deg']:.4f} |\n"
            )
        self.history.content = f"**Runs** ({len(snap.runs)})\n\n" + rows
