"""The cell description: one TOML file per robot cell under ``robots/``, loaded and validated.

Everything an experiment varies lives in the file, not in code. Values are read in operator
units (mm, degrees) and held here in SI (m, rad); `dataclasses.replace` makes variants.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from engine.cell.fields import Table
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


def _pose(t: Table) -> NDArray[np.float64]:
    xyz = t.vector("xyz_mm", 3)
    wpr = t.vector("wpr_deg", 3, lo=-360, hi=360)
    return pose_from_xyzwpr_mmdeg(np.concatenate([xyz, wpr]))


def _look_at(
    position: NDArray[np.float64], target: NDArray[np.float64], t: Table
) -> NDArray[np.float64]:
    z = target - position
    if np.linalg.norm(z) < 1e-6 or np.linalg.norm(z[:2]) < 1e-6:
        raise t._fail("look_at_mm", "must differ from position_mm and not be straight below it")
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])  # horizontal, so that C's y points down-ish
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), position)


def _second_spread(points: NDArray[np.float64]) -> float:
    """RMS distance of the points from their best-fit line [m] (0 when collinear)."""
    q = points - points.mean(axis=0)
    return float(np.sqrt(np.linalg.eigvalsh(q.T @ q)[1] / len(points)))


def _models(root: Table) -> tuple[ModelSpec, ...]:
    out = []
    for t in root.tables("models"):
        pts = t.points("targets_mm", min_count=4) * MM
        if t.has("normals"):
            normals = t.points("normals", min_count=len(pts))
            if len(normals) != len(pts):
                raise t._fail("normals", f"has {len(normals)} rows for {len(pts)} targets")
        else:
            normals = np.tile(t.vector("normal", 3), (len(pts), 1))
        lengths = np.linalg.norm(normals, axis=1)
        if np.any(lengths < 1e-9):
            raise t._fail("normals", "must be non-zero vectors")
        spread = _second_spread(pts)
        if spread < MIN_MODEL_SPREAD:
            raise t._fail(
                "targets_mm",
                f"are (nearly) collinear or coincident: {spread * 1e3:.2f} mm of spread off "
                f"their line; at least {MIN_MODEL_SPREAD * 1e3:g} mm needed",
            )
        out.append(
            ModelSpec(
                t.string("name"),
                t.string("attached_to", choices=ATTACHMENTS),
                pts,
                normals / lengths[:, None],
            )
        )
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        raise root._fail("models", f"names must be unique, got {names}")
    for required in ("tool", "workpiece"):
        if required not in names:
            raise root._fail("models", f"needs a model named {required!r}; have {names}")
    return tuple(out)


def _presets(root: Table) -> dict[str, DpcPreset]:
    out = {}
    dpc = root.table("dpc")
    for name in list(dpc.data):
        t = dpc.table(name)
        out[name] = DpcPreset(
            filter=t.string("filter", choices=("block_rms", "sliding", "stepwise")),
            filter_length=t.integer("filter_length", lo=1, hi=1000),
            kp=t.vector("kp", 6, lo=0, hi=1.9),
            ki=t.vector("ki", 6, lo=0, hi=50),
            kd=t.vector("kd", 6, lo=0, hi=5),
            kp_pr=t.vector("kp_pr", 6, lo=0, hi=1.9),
            dwell=t.number("dwell_s", lo=0, hi=10),
            pr_speed=t.number("pr_speed_mm_s", lo=0, lo_open=True, hi=2000) * MM,
            pr_settle=t.number("pr_settle_s", lo=0, hi=10),
        )
        if out[name].filter == "stepwise":
            # Per axis of the user frame (x, y, z; w, p, r): the tracker's noise is not
            # isotropic.
            sigma_pos = t.vector("frame_sigma_mm", 3, lo=1e-6, hi=1) * MM
            sigma_rot = t.vector("frame_sigma_deg", 3, lo=1e-6, hi=1) * DEG
            out[name] = replace(
                out[name],
                frame_sigma=np.concatenate([sigma_pos, sigma_rot]),
                lever=t.number("lever_mm", lo=0, lo_open=True, hi=5000) * MM,
            )
    return out


def load_cell(name_or_path: str | Path) -> CellSpec:
    """Load and validate a cell file.

    Raises:
        ConfigError: The file is missing or malformed; the message names the file and field.
    """
    path = cell_path(name_or_path)
    if not path.is_file():
        raise ConfigError(f"{path}: cell file not found; known cells: {', '.join(CELLS)}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    root = Table(data, path)
    robot = root.table("robot")
    urdf = path.parent / robot.string("urdf")
    if not urdf.is_file():
        raise robot._fail(
            "urdf", f"names {urdf.name!r}, which does not exist next to the cell file"
        )
    err = robot.table("errors")
    ctl = root.table("controller")
    dpm = ctl.table("dpm")
    io = ctl.table("io")
    trk = root.table("tracker")
    noise = trk.table("noise")
    tool = root.table("tool")
    wp = root.table("workpiece")
    rng = trk.vector("range_mm", 2, lo=0) * MM
    if not rng[0] < rng[1]:
        raise trk._fail("range_mm", f"= {(rng / MM).tolist()} must be [near, far] with near < far")
    position = trk.vector("position_mm", 3) * MM
    spec = CellSpec(
        name=root.string("name"),
        path=path,
        urdf=urdf,
        robot_model=robot.string("model"),
        repeatability=robot.number("repeatability_mm", lo=0) * MM,
        home_joints=robot.vector("home_joints_deg", 6, lo=-360, hi=360) * DEG,
        payload_mass=robot.number("payload_kg", lo=0, hi=1000),
        payload_com_F=robot.vector("payload_com_mm", 3) * MM,
        errors=RobotErrors(
            seed=err.integer("seed"),
            joint_origin=err.number("joint_origin_mm", lo=0, hi=10) * MM,
            joint_axis=err.number("joint_axis_deg", lo=0, hi=5) * DEG,
            joint_offset=err.number("joint_offset_deg", lo=0, hi=5) * DEG,
            compliance=err.vector("compliance_rad_per_Nm", 6, lo=0, hi=1e-3),
            transmission=err.vector("transmission_error_arcmin", 6, lo=0, hi=60) * ARCMIN,
            tool_frame_pos=err.number("tool_frame_mm", lo=0, hi=10) * MM,
            tool_frame_rot=err.number("tool_frame_deg", lo=0, hi=5) * DEG,
            user_frame_pos=err.number("user_frame_mm", lo=0, hi=10) * MM,
            user_frame_rot=err.number("user_frame_deg", lo=0, hi=5) * DEG,
        ),
        controller=ControllerSpec(
            itp=ctl.number("interpolation_period_s", lo=0.001, hi=0.1),
            linear_speed=ctl.number("linear_speed_mm_s", lo=0, lo_open=True, hi=1e4) * MM,
            linear_accel=ctl.number("linear_accel_mm_s2", lo=0, lo_open=True, hi=1e5) * MM,
            rotation_speed=ctl.number("rotation_speed_deg_s", lo=0, lo_open=True, hi=3600) * DEG,
            rotation_accel=ctl.number("rotation_accel_deg_s2", lo=0, lo_open=True, hi=1e5) * DEG,
            servo_tau=ctl.number("servo_time_constant_s", lo=0, hi=1),
            inpos_tolerance=ctl.number("inpos_tolerance_deg", lo=0, lo_open=True, hi=1) * DEG,
            settle_time=ctl.number("settle_time_s", lo=0, hi=5),
            pc_latency=ctl.number("pc_latency_s", lo=0, hi=1),
            joint_speed_fraction=ctl.number("max_joint_speed_fraction", lo=0, lo_open=True, hi=1),
            dpm=DpmLimits(
                max_per_path_pos=dpm.number("max_offset_per_path_mm", lo=0, lo_open=True) * MM,
                max_per_path_rot=dpm.number("max_offset_per_path_deg", lo=0, lo_open=True) * DEG,
                max_per_itp_pos=dpm.number("max_offset_per_itp_mm", lo=0, lo_open=True) * MM,
                max_per_itp_rot=dpm.number("max_offset_per_itp_deg", lo=0, lo_open=True) * DEG,
            ),
            io=IoMap(
                *(
                    io.integer(k, lo=1, hi=1024)
                    for k in ("di_start", "di_finish", "do_ready", "do_done")
                )
            ),
        ),
        T_B_U=_pose(root.table("user_frame")),
        tool=ToolSpec(
            T_F_T=_pose(tool),
            pin_diameter=tool.number("pin_diameter_mm", lo=0, lo_open=True) * MM,
            pin_length=tool.number("pin_length_mm", lo=0, lo_open=True) * MM,
        ),
        workpiece=WorkpieceSpec(
            T_B_W=_pose(wp),
            size=wp.number("size_mm", lo=0, lo_open=True) * MM,
            hole_W=wp.vector("hole_xyz_mm", 3) * MM,
            hole_diameter=wp.number("hole_diameter_mm", lo=0, lo_open=True) * MM,
            hole_depth=wp.number("hole_depth_mm", lo=0, lo_open=True) * MM,
        ),
        models=_models(root),
        dpc=_presets(root),
        tracker=TrackerSpec(
            T_B_C=_look_at(position, trk.vector("look_at_mm", 3) * MM, trk),
            rate=trk.number("rate_hz", lo=0, lo_open=True, hi=1000),
            latency=trk.number("latency_s", lo=0, hi=1),
            baseline=trk.number("camera_baseline_mm", lo=0, lo_open=True) * MM,
            range_min=float(rng[0]),
            range_max=float(rng[1]),
            half_angle_x=trk.number("half_angle_x_deg", lo=0, lo_open=True, hi=89) * DEG,
            half_angle_y=trk.number("half_angle_y_deg", lo=0, lo_open=True, hi=89) * DEG,
            max_incidence=trk.number("max_incidence_deg", lo=0, lo_open=True, hi=90) * DEG,
            noise=NoiseSpec(
                reference_distance=noise.number("reference_distance_mm", lo=0, lo_open=True) * MM,
                sigma_lateral=noise.vector("sigma_lateral_mm", 2, lo=0) * MM,
                sigma_depth=noise.number("sigma_depth_mm", lo=0) * MM,
                drift_sigma=noise.vector("drift_sigma_mm", 3, lo=0) * MM,
                drift_tau=noise.number("drift_time_constant_s", lo=0, lo_open=True),
                systematic=noise.number("systematic_mm", lo=0) * MM,
                systematic_wavelength=noise.number("systematic_wavelength_mm", lo=0, lo_open=True)
                * MM,
                seed=noise.integer("seed"),
            ),
        ),
    )
    root.check_unknown()
    _check_consistency(spec, robot, dpm, io)
    return spec


def _check_consistency(spec: CellSpec, robot: Table, dpm: Table, io: Table) -> None:
    """Checks across fields and against the URDF: home inside the joint limits, DPM limits."""
    root, _ = check_urdf(spec.urdf)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for k, name in enumerate(ARM_JOINTS):
        limit = joints[name].find("limit")
        assert limit is not None  # check_urdf guarantees it
        lo, hi = float(limit.get("lower", 0)), float(limit.get("upper", 0))
        if not lo <= spec.home_joints[k] <= hi:
            raise robot._fail(
                "home_joints_deg",
                f"J{k + 1} = {np.degrees(spec.home_joints[k]):.3f} is outside the joint limits; "
                f"allowed {np.degrees(lo):.3f} to {np.degrees(hi):.3f} (FANUC convention)",
            )
    sig = spec.controller.io
    if sig.di_start == sig.di_finish or sig.do_ready == sig.do_done:
        raise io._fail(
            "di_start",
            f"and the other handshake signals must differ: DI start/finish "
            f"{sig.di_start}/{sig.di_finish}, DO ready/done {sig.do_ready}/{sig.do_done}",
        )
    d = spec.controller.dpm
    if d.max_per_itp_pos > d.max_per_path_pos or d.max_per_itp_rot > d.max_per_path_rot:
        raise dpm._fail(
            "max_offset_per_itp_mm",
            "and max_offset_per_itp_deg must not exceed the per-path limits",
        )
