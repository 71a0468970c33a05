"""Taught poses kept on disk: a program taught once and corrected in later sessions.

One JSON file holds a list of taught poses, each with everything a cycle uses: the
tool-to-workpiece relation, how many frames it was averaged over and its standard error, the
workpiece's rotation as averaged while teaching (so a cycle can hold it), and where the robot
stood (for the approach move). SI units, as the engine keeps them; the file says so. It is
written to a temporary file beside it and renamed into place, so a crash leaves the old file
or the new one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from engine.dpc.error import TaughtPose
from engine.errors import GeometryError, InputError
from engine.filters.static_model import RotationAverage
from engine.geometry import check_transform

FORMAT = "dpc taught poses 1"


def _pose_record(pose: TaughtPose) -> dict:
    w = pose.workpiece
    return {
        "T_W_Tdes": pose.T_W_Tdes.tolist(),
        "frames": pose.frames,
        "T_U_T_robot": None if pose.T_U_T_robot is None else pose.T_U_T_robot.tolist(),
        "standard_error_m_rad": [None if not math.isfinite(v) else v for v in pose.standard_error],
        "workpiece": None
        if w is None
        else {
            "R_C_W": w.R.tolist(),
            "frames": w.frames,
            "rms_rad": w.rms if math.isfinite(w.rms) else None,  # None: one frame, no scatter
        },
        "workpiece_centroid_m": None
        if pose.workpiece_centroid is None
        else pose.workpiece_centroid.tolist(),
    }


def save_taught(path: str | Path, poses: Sequence[TaughtPose]) -> Path:
    """Write ``poses`` to ``path`` (JSON, SI units), atomically; returns the path."""
    if not all(isinstance(p, TaughtPose) for p in poses):
        raise InputError("save_taught: every pose must be a TaughtPose")
    path = Path(path)
    doc = {"format": FORMAT, "units": "m, rad", "poses": [_pose_record(p) for p in poses]}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=1, allow_nan=False)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _pose(rec: object, where: str) -> TaughtPose:
    if not isinstance(rec, dict):
        raise InputError(f"{where}: expected an object, got {type(rec).__name__}")

    def field(name: str) -> object:
        if name not in rec:
            raise InputError(f"{where}: missing {name!r}")
        return rec[name]

    try:
        T = check_transform(np.array(field("T_W_Tdes"), dtype=float), f"{where}.T_W_Tdes")
        robot = field("T_U_T_robot")
        T_robot = (
            None
            if robot is None
            else check_transform(np.array(robot, dtype=float), f"{where}.T_U_T_robot")
        )
        w = field("workpiece")
        workpiece = None
        if w is not None:
            if not isinstance(w, dict):
                raise InputError(f"{where}.workpiece: expected an object")
            R = np.eye(4)
            R[:3, :3] = np.array(w["R_C_W"], dtype=float)
            check_transform(R, f"{where}.workpiece.R_C_W")
            rms = float("inf") if w["rms_rad"] is None else float(w["rms_rad"])
            workpiece = RotationAverage(R[:3, :3], int(w["frames"]), rms)
        c = field("workpiece_centroid_m")
        centroid = None if c is None else np.array(c, dtype=float).reshape(3)
    except (TypeError, ValueError, KeyError) as exc:
        raise InputError(f"{where}: malformed ({exc})") from None
    except GeometryError as exc:
        raise InputError(str(exc)) from None
    frames = field("frames")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise InputError(f"{where}.frames: a positive integer, got {frames!r}")
    se = field("standard_error_m_rad")
    if not isinstance(se, list) or len(se) != 2:
        raise InputError(f"{where}.standard_error_m_rad: two numbers or nulls, got {se!r}")
    pos, rot = (float("nan") if v is None else float(v) for v in se)
    if any(math.isfinite(v) and v < 0 for v in (pos, rot)):
        raise InputError(f"{where}.standard_error_m_rad: must not be negative, got {se!r}")
    if centroid is not None and not np.isfinite(centroid).all():
        raise InputError(f"{where}.workpiece_centroid_m: must be finite")
    return TaughtPose(T, frames, T_robot, (pos, rot), workpiece, centroid)


def load_taught(path: str | Path) -> list[TaughtPose]:
    """The poses saved in ``path``.

    Raises:
        InputError: The file is missing, not this format, or a pose in it is malformed
            (naming the file, the pose and the field).
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{path}: not a file of taught poses (format {FORMAT!r} expected)")
    poses = doc.get("poses")
    if not isinstance(poses, list):
        raise InputError(f"{path}: 'poses' must be a list")
    return [_pose(rec, f"{path.name}: pose {i}") for i, rec in enumerate(poses)]
