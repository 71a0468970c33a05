"""The cell description: one TOML file per robot cell under ``robots/``, loaded and validated.

Everything an experiment varies lives in the file, not in code. Values are read in operator
units (mm, degrees) and held here in SI (m, rad); `dataclasses.replace` makes variants.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.cell import ranges
from engine.cell.fields import Range, Table
from engine.errors import ConfigError
from engine.geometry import make_transform, pose_from_xyzwpr_mmdeg
from engine.robot.urdf_check import ARM_JOINTS, check_urdf

ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"
CELLS = ("lrmate200ic", "m20ia")
ATTACHMENTS = ("tool", "workpiece", "world")
# A target set whose targets lie within this of one line cannot fix the rotation about it
# against the tracker's noise (tens of micrometres per target) [m].
MIN_MODEL_SPREAD = 5e-3
MM = 1e-3
ARCMIN = np.pi / (180 * 60)  # [rad]
DEG = np.pi / 180


@dataclass(frozen=True)
class RobotErrors:
    """Standard deviations of the true robot's errors against its nominal model [m, rad]."""

    seed: int
    joint_origin: float
    joint_axis: float
    joint_offset: float
    compliance: NDArray[np.float64]  # [rad/(N·m)] per joint
    transmission: NDArray[np.float64]  # [rad] peak-to-peak gear transmission error per joint
    tool_frame_pos: float
    tool_frame_rot: float
    user_frame_pos: float
    user_frame_rot: float


@dataclass(frozen=True)
class DpmLimits:
    """DPM schedule limits, per axis: position [m] and orientation [rad]."""

    max_per_path_pos: float
    max_per_path_rot: float
    max_per_itp_pos: float
    max_per_itp_rot: float

    @property
    def per_path(self) -> NDArray[np.float64]:
        """The per-path limit of each channel X, Y, Z [m], W, P, R [rad]."""
        return np.array([self.max_per_path_pos] * 3 + [self.max_per_path_rot] * 3)

    @property
    def per_itp(self) -> NDArray[np.float64]:
        """The per-interpolation-period limit of each channel."""
        return np.array([self.max_per_itp_pos] * 3 + [self.max_per_itp_rot] * 3)


@dataclass(frozen=True)
class IoMap:
    """Digital signal numbers of the PC ⇄ TP program handshake."""

    di_start: int
    di_finish: int
    do_ready: int
    do_done: int
    di_heartbeat: int  # PC -> robot: toggled while the PC drives DPM tracking


@dataclass(frozen=True)
class ControllerSpec:
    """Limits and timing of the simulated FANUC controller (SI units)."""

    itp: float  # [s]
    linear_speed: float  # [m/s]
    linear_accel: float  # [m/s²]
    rotation_speed: float  # [rad/s]
    rotation_accel: float  # [rad/s²]
    servo_tau: float  # [s]
    inpos_tolerance: float  # [rad]
    settle_time: float  # [s]
    pc_latency: float  # [s]
    heartbeat_timeout: float  # [s] the TP program ends DPM tracking when the PC falls silent
    joint_speed_fraction: float
    dpm: DpmLimits
    io: IoMap


@dataclass(frozen=True)
class ModelSpec:
    """A rigid target set measured by the tracker: points and normals in its own frame [m]."""

    name: str
    attached_to: str
    points: NDArray[np.float64]
    normals: NDArray[np.float64]


@dataclass(frozen=True)
class NoiseSpec:
    """Tracker noise: per-target white noise, common drift, systematic field (SI)."""

    reference_distance: float
    sigma_lateral: NDArray[np.float64]  # (2,) x, y of C at the reference distance
    sigma_depth: float
    drift_sigma: NDArray[np.float64]  # (3,) in C
    drift_tau: float
    systematic: float
    systematic_wavelength: float
    seed: int


@dataclass(frozen=True)
class TrackerSpec:
    """Placement and performance of the optical CMM."""

    T_B_C: NDArray[np.float64]
    rate: float  # [Hz]
    latency: float  # [s]
    baseline: float  # [m]
    range_min: float  # [m] along C's z
    range_max: float  # [m]
    half_angle_x: float  # [rad]
    half_angle_y: float  # [rad]
    max_incidence: float  # [rad] between a target's normal and the line to a camera
    noise: NoiseSpec


@dataclass(frozen=True)
class ToolSpec:
    """The tool: its TCP in the faceplate frame and the pin [m]."""

    T_F_T: NDArray[np.float64]
    pin_diameter: float  # [m]
    pin_length: float  # [m]


@dataclass(frozen=True)
class WorkpieceSpec:
    """The cube: its frame W in World, edge, and the hole (mouth centre in W) [m]."""

    T_B_W: NDArray[np.float64]
    size: float  # [m]
    hole_W: NDArray[np.float64]  # [m]
    hole_diameter: float  # [m]
    hole_depth: float  # [m]


@dataclass(frozen=True)
class DpcPreset:
    """A correction-cycle preset of the cell file (``[dpc.<algorithm>]``), in SI."""

    filter: str
    filter_length: int
    kp: NDArray[np.float64]  # per axis, DPM mode [-]
    ki: NDArray[np.float64]  # [1/s]
    kd: NDArray[np.float64]  # [s]
    kp_pr: NDArray[np.float64]  # per axis, position-register mode [-]
    dwell: float  # [s]
    pr_speed: float  # [m/s]
    pr_settle: float  # [s]
    frame_sigma: NDArray[np.float64] | None = None  # (6,) [m, rad]: stepwise cycle only
    lever: float | None = None  # [m]: stepwise cycle only


# ISO 9283 RP = mean + 3·sd of the distances to the barycentre; for an isotropic 3-D normal
# error of σ per axis the distance is Maxwell distributed: mean 1.596σ, sd 0.673σ.
RP_PER_SIGMA = 2 * np.sqrt(2 / np.pi) + 3 * np.sqrt(3 - 8 / np.pi)


_T_B_WORLD = np.eye(4)  # the pose of World in World, for models fixed in the cell
_T_B_WORLD.flags.writeable = False


@dataclass(frozen=True)
class CellSpec:
    """Everything that describes one simulated cell."""

    name: str
    path: Path
    urdf: Path
    robot_model: str
    repeatability: float  # [m], ISO 9283 RP
    home_joints: NDArray[np.float64]  # FANUC angles [rad]
    payload_mass: float  # [kg]
    payload_com_F: NDArray[np.float64]  # [m]
    errors: RobotErrors
    controller: ControllerSpec
    T_B_U: NDArray[np.float64]
    tool: ToolSpec
    workpiece: WorkpieceSpec
    models: tuple[ModelSpec, ...]
    tracker: TrackerSpec
    dpc: dict[str, DpcPreset]

    def model_poses(
        self, T_B_T: NDArray[np.float64], T_B_W: NDArray[np.float64]
    ) -> dict[str, NDArray[np.float64]]:
        """The pose in World of each model's frame, given the tool's and the workpiece's
        (a model fixed in the cell stands in World)."""
        frames = {"tool": T_B_T, "workpiece": T_B_W, "world": _T_B_WORLD}
        return {m.name: frames[m.attached_to] for m in self.models}

    def model(self, name: str) -> ModelSpec:
        for m in self.models:
            if m.name == name:
                return m
        raise ConfigError(
            f"{self.path}: no model named {name!r}; have {[m.name for m in self.models]}"
        )


def cell_path(name_or_path: str | Path) -> Path:
    """Resolve a cell name (``lrmate200ic``, ``m20ia``) or a path to its TOML file."""
    if str(name_or_path) in CELLS:
        return ROBOTS_DIR / f"{name_or_path}.toml"
    return Path(name_or_path)


def _pose(t: Table, position: Range) -> NDArray[np.float64]:
    """A pose ``xyz_mm``, ``wpr_deg`` of the table, its position in ``position``."""
    xyz = t.vector("xyz_mm", 3, position)
    wpr = t.vector("wpr_deg", 3, ranges.POSE_ANGLE)
    return pose_from_xyzwpr_mmdeg(np.concatenate([xyz, wpr]))


def _look_at(
    position: NDArray[np.float64], target: NDArray[np.float64], t: Table
) -> NDArray[np.float64]:
    z = target - position
    if np.linalg.norm(z) < 1e-6 or np.linalg.norm(z[:2]) < 1e-6:
        raise t.fail("look_at_mm", "must differ from position_mm and not be straight below it")
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])  # horizontal, so that C's y points down-ish
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), position)


def _second_spread(points: NDArray[np.float64]) -> float:
    """RMS distance of the points from their best-fit line [m] (0 when collinear)."""
    q = points - points.mean(axis=0)
    return float(np.sqrt(np.linalg.eigvalsh(q.T @ q)[1] / len(points)))


def _model(t: Table) -> ModelSpec:
    """One ``[[models]]`` entry: its targets in the frame it is attached to, unit normals."""
    attached_to = t.string("attached_to", choices=ATTACHMENTS)
    frame = ranges.TOOL_POSITION if attached_to == "tool" else ranges.CELL_POSITION
    pts = t.points("targets_mm", frame, min_count=4) * MM
    if t.has("normals"):
        key = "normals"
        normals = t.points(key, ranges.DIRECTION, min_count=len(pts))
        if len(normals) != len(pts):
            raise t.fail(key, f"has {len(normals)} rows for {len(pts)} targets")
    else:
        key = "normal"
        normals = np.tile(t.vector(key, 3, ranges.DIRECTION), (len(pts), 1))
    lengths = np.linalg.norm(normals, axis=1)
    if np.any(lengths < 1e-9):
        raise t.fail(key, f"must be non-zero vectors, got {normals[lengths < 1e-9][0].tolist()}")
    spread = _second_spread(pts)
    if spread < MIN_MODEL_SPREAD:
        raise t.fail(
            "targets_mm",
            f"are (nearly) collinear or coincident: {spread * 1e3:.2f} mm of spread off "
            f"their line; at least {MIN_MODEL_SPREAD * 1e3:g} mm needed",
        )
    return ModelSpec(t.string("name"), attached_to, pts, normals / lengths[:, None])


def _models(root: Table) -> tuple[ModelSpec, ...]:
    out = tuple(_model(t) for t in root.tables("models"))
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        raise root.fail("models", f"names must be unique, got {names}")
    for required in ("tool", "workpiece"):
        if required not in names:
            raise root.fail("models", f"needs a model named {required!r}; have {names}")
    return out


def _preset(t: Table) -> DpcPreset:
    """One ``[dpc.<algorithm>]`` table."""
    preset = DpcPreset(
        filter=t.string("filter", choices=("block_rms", "sliding", "stepwise")),
        filter_length=t.integer(
            "filter_length", ranges.FILTER_LENGTH_MIN, ranges.FILTER_LENGTH_MAX
        ),
        kp=t.vector("kp", 6, ranges.KP),
        ki=t.vector("ki", 6, ranges.KI),
        kd=t.vector("kd", 6, ranges.KD),
        kp_pr=t.vector("kp_pr", 6, ranges.KP),
        dwell=t.number("dwell_s", ranges.CYCLE_WAIT),
        pr_speed=t.number("pr_speed_mm_s", ranges.PR_SPEED) * MM,
        pr_settle=t.number("pr_settle_s", ranges.CYCLE_WAIT),
    )
    if preset.filter != "stepwise":
        return preset
    # Per axis of the user frame (x, y, z; w, p, r): the tracker's noise is not isotropic.
    sigma_pos = t.vector("frame_sigma_mm", 3, ranges.FRAME_SIGMA_LENGTH) * MM
    sigma_rot = t.vector("frame_sigma_deg", 3, ranges.FRAME_SIGMA_ANGLE) * DEG
    return replace(
        preset,
        frame_sigma=np.concatenate([sigma_pos, sigma_rot]),
        lever=t.number("lever_mm", ranges.LEVER) * MM,
    )


def _presets(root: Table) -> dict[str, DpcPreset]:
    dpc = root.table("dpc")
    return {name: _preset(dpc.table(name)) for name in list(dpc.data)}


def _seed(t: Table) -> int:
    return t.integer("seed", ranges.SEED_MIN, ranges.SEED_MAX)


def _errors(err: Table) -> RobotErrors:
    """``[robot.errors]``: the true arm's error magnitudes against its nominal model."""
    length, angle = ranges.ERROR_LENGTH, ranges.ERROR_ANGLE
    return RobotErrors(
        seed=_seed(err),
        joint_origin=err.number("joint_origin_mm", length) * MM,
        joint_axis=err.number("joint_axis_deg", angle) * DEG,
        joint_offset=err.number("joint_offset_deg", angle) * DEG,
        compliance=err.vector("compliance_rad_per_Nm", 6, ranges.COMPLIANCE),
        transmission=err.vector("transmission_error_arcmin", 6, ranges.TRANSMISSION_ERROR) * ARCMIN,
        tool_frame_pos=err.number("tool_frame_mm", length) * MM,
        tool_frame_rot=err.number("tool_frame_deg", angle) * DEG,
        user_frame_pos=err.number("user_frame_mm", length) * MM,
        user_frame_rot=err.number("user_frame_deg", angle) * DEG,
    )


def _dpm(dpm: Table) -> DpmLimits:
    """``[controller.dpm]``; each per-period limit at most its per-path limit."""
    limits = {}
    for key, per_path, per_itp in (
        ("mm", ranges.DPM_PER_PATH_LENGTH, ranges.DPM_PER_ITP_LENGTH),
        ("deg", ranges.DPM_PER_PATH_ANGLE, ranges.DPM_PER_ITP_ANGLE),
    ):
        path = dpm.number(f"max_offset_per_path_{key}", per_path)
        itp = dpm.number(f"max_offset_per_itp_{key}", per_itp)
        if itp > path:
            raise dpm.fail(
                f"max_offset_per_itp_{key}",
                f"= {itp!r} {key} exceeds max_offset_per_path_{key} = {path!r} {key}; "
                "allowed: at most the per-path limit",
            )
        limits[key] = (path, itp)
    (path_mm, itp_mm), (path_deg, itp_deg) = limits["mm"], limits["deg"]
    return DpmLimits(path_mm * MM, path_deg * DEG, itp_mm * MM, itp_deg * DEG)


def _io(io: Table) -> IoMap:
    """``[controller.io]``: the handshake's signals, start and finish (ready and done) apart."""
    sig = IoMap(
        *(
            io.integer(k, ranges.SIGNAL_MIN, ranges.SIGNAL_MAX)
            for k in ("di_start", "di_finish", "do_ready", "do_done", "di_heartbeat")
        )
    )
    for key, first, second in (
        ("di_finish", sig.di_start, sig.di_finish),
        ("do_done", sig.do_ready, sig.do_done),
        ("di_heartbeat", sig.di_start, sig.di_heartbeat),
        ("di_heartbeat", sig.di_finish, sig.di_heartbeat),
    ):
        if first == second:
            raise io.fail(key, f"= {second} is the same signal as its pair; they must differ")
    return sig


def _controller(ctl: Table) -> ControllerSpec:
    """``[controller]`` with its DPM limits and I/O map."""
    return ControllerSpec(
        itp=ctl.number("interpolation_period_s", ranges.ITP),
        linear_speed=ctl.number("linear_speed_mm_s", ranges.LINEAR_SPEED) * MM,
        linear_accel=ctl.number("linear_accel_mm_s2", ranges.LINEAR_ACCEL) * MM,
        rotation_speed=ctl.number("rotation_speed_deg_s", ranges.ROTATION_SPEED) * DEG,
        rotation_accel=ctl.number("rotation_accel_deg_s2", ranges.ROTATION_ACCEL) * DEG,
        servo_tau=ctl.number("servo_time_constant_s", ranges.SERVO_TIME_CONSTANT),
        inpos_tolerance=ctl.number("inpos_tolerance_deg", ranges.INPOS_TOLERANCE) * DEG,
        settle_time=ctl.number("settle_time_s", ranges.SETTLE_TIME),
        pc_latency=ctl.number("pc_latency_s", ranges.PC_LATENCY),
        heartbeat_timeout=ctl.number("pc_heartbeat_timeout_s", ranges.HEARTBEAT_TIMEOUT),
        joint_speed_fraction=ctl.number("max_joint_speed_fraction", ranges.JOINT_SPEED_FRACTION),
        dpm=_dpm(ctl.table("dpm")),
        io=_io(ctl.table("io")),
    )


def _tool(tool: Table) -> ToolSpec:
    """``[tool]``: the TCP in F and the pin."""
    return ToolSpec(
        T_F_T=_pose(tool, ranges.TOOL_POSITION),
        pin_diameter=tool.number("pin_diameter_mm", ranges.PIN_DIAMETER) * MM,
        pin_length=tool.number("pin_length_mm", ranges.PIN_LENGTH) * MM,
    )


def _workpiece(wp: Table) -> WorkpieceSpec:
    """``[workpiece]``: the cube in B and its hole, which fits inside it."""
    spec = WorkpieceSpec(
        T_B_W=_pose(wp, ranges.CELL_POSITION),
        size=wp.number("size_mm", ranges.WORKPIECE_SIZE) * MM,
        hole_W=wp.vector("hole_xyz_mm", 3, ranges.CELL_POSITION) * MM,
        hole_diameter=wp.number("hole_diameter_mm", ranges.HOLE_DIAMETER) * MM,
        hole_depth=wp.number("hole_depth_mm", ranges.HOLE_DEPTH) * MM,
    )
    for key, value in (
        ("hole_diameter_mm", spec.hole_diameter),
        ("hole_depth_mm", spec.hole_depth),
    ):
        if value > spec.size:
            raise wp.fail(
                key,
                f"= {value / MM:g} mm is larger than the cube (size_mm = {spec.size / MM:g} mm); "
                "allowed: at most size_mm",
            )
    return spec


def _noise(noise: Table) -> NoiseSpec:
    """``[tracker.noise]``."""
    sigma = ranges.TRACKER_NOISE
    return NoiseSpec(
        reference_distance=noise.number("reference_distance_mm", ranges.TRACKER_DISTANCE) * MM,
        sigma_lateral=noise.vector("sigma_lateral_mm", 2, sigma) * MM,
        sigma_depth=noise.number("sigma_depth_mm", sigma) * MM,
        drift_sigma=noise.vector("drift_sigma_mm", 3, sigma) * MM,
        drift_tau=noise.number("drift_time_constant_s", ranges.DRIFT_TIME_CONSTANT),
        systematic=noise.number("systematic_mm", sigma) * MM,
        systematic_wavelength=noise.number("systematic_wavelength_mm", ranges.SYSTEMATIC_WAVELENGTH)
        * MM,
        seed=_seed(noise),
    )


def _tracker(trk: Table) -> TrackerSpec:
    """``[tracker]``: its placement, rate, latency, measuring volume and noise."""
    near, far = trk.vector("range_mm", 2, ranges.TRACKER_DISTANCE) * MM
    if not near < far:
        raise trk.fail(
            "range_mm",
            f"= {[float(near / MM), float(far / MM)]} mm must be [near, far] with near < far",
        )
    position = trk.vector("position_mm", 3, ranges.CELL_POSITION) * MM
    look_at = trk.vector("look_at_mm", 3, ranges.CELL_POSITION) * MM
    return TrackerSpec(
        T_B_C=_look_at(position, look_at, trk),
        rate=trk.number("rate_hz", ranges.TRACKER_RATE),
        latency=trk.number("latency_s", ranges.TRACKER_LATENCY),
        baseline=trk.number("camera_baseline_mm", ranges.CAMERA_BASELINE) * MM,
        range_min=float(near),
        range_max=float(far),
        half_angle_x=trk.number("half_angle_x_deg", ranges.HALF_ANGLE) * DEG,
        half_angle_y=trk.number("half_angle_y_deg", ranges.HALF_ANGLE) * DEG,
        max_incidence=trk.number("max_incidence_deg", ranges.MAX_INCIDENCE) * DEG,
        noise=_noise(trk.table("noise")),
    )


def load_cell(name_or_path: str | Path) -> CellSpec:
    """Load and validate a cell file.

    Raises:
        ConfigError: The file is missing or malformed, or a value is outside its physical
            range (``engine.cell.ranges``); the message names the file, the field, the value
            and what is allowed.
    """
    path = cell_path(name_or_path)
    if not path.is_file():
        raise ConfigError(f"{path}: cell file not found; known cells: {', '.join(CELLS)}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return parse_cell(data, path)


def parse_cell(data: dict[str, Any], path: Path) -> CellSpec:
    """Validate a parsed cell file; ``path`` names it in errors and locates its URDF.

    Raises:
        ConfigError: As `load_cell`.
    """
    root = Table(data, path)
    robot = root.table("robot")
    urdf = path.parent / robot.string("urdf")
    if not urdf.is_file():
        raise robot.fail("urdf", f"names {urdf.name!r}, which does not exist next to the cell file")
    spec = CellSpec(
        name=root.string("name"),
        path=path,
        urdf=urdf,
        robot_model=robot.string("model"),
        repeatability=robot.number("repeatability_mm", ranges.REPEATABILITY) * MM,
        home_joints=robot.vector("home_joints_deg", 6, ranges.JOINT_ANGLE) * DEG,
        payload_mass=robot.number("payload_kg", ranges.PAYLOAD),
        payload_com_F=robot.vector("payload_com_mm", 3, ranges.TOOL_POSITION) * MM,
        errors=_errors(robot.table("errors")),
        controller=_controller(root.table("controller")),
        T_B_U=_pose(root.table("user_frame"), ranges.CELL_POSITION),
        tool=_tool(root.table("tool")),
        workpiece=_workpiece(root.table("workpiece")),
        models=_models(root),
        dpc=_presets(root),
        tracker=_tracker(root.table("tracker")),
    )
    root.check_unknown()
    _check_home(spec, robot)
    return spec


def _check_home(spec: CellSpec, robot: Table) -> None:
    """The home joints inside the URDF's joint limits."""
    root, _ = check_urdf(spec.urdf)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for k, name in enumerate(ARM_JOINTS):
        limit = joints[name].find("limit")
        assert limit is not None  # check_urdf guarantees it
        lo, hi = float(limit.get("lower", 0)), float(limit.get("upper", 0))
        if not lo <= spec.home_joints[k] <= hi:
            raise robot.fail(
                f"home_joints_deg[{k}]",
                f"= {np.degrees(spec.home_joints[k]):.3f} deg is outside J{k + 1}'s limits; "
                f"allowed {np.degrees(lo):.3f} to {np.degrees(hi):.3f} deg (FANUC convention)",
            )
