"""Taught poses saved and loaded: what a later session's cycle needs, unchanged."""

from __future__ import annotations

import json

import numpy as np
import pytest

from engine.dpc.error import TaughtPose, teach
from engine.dpc.taught_file import load_taught, save_taught
from engine.errors import InputError
from engine.sim.cell import SimCell
from engine.sim.experiment import workpiece_centroid
from engine.sim.links import SimRobotLink, SimTrackerStream


def _taught() -> list[TaughtPose]:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    c = workpiece_centroid(cell.spec)
    return [
        teach(stream, 30, link=SimRobotLink(cell), workpiece_centroid=c),
        teach(stream, 1),  # one frame: no standard error, no robot position
    ]


def test_a_program_round_trips(tmp_path) -> None:
    poses = _taught()
    path = save_taught(tmp_path / "program.json", poses)
    back = load_taught(path)
    assert len(back) == 2
    for a, b in zip(poses, back, strict=True):
        np.testing.assert_array_equal(a.T_W_Tdes, b.T_W_Tdes)
        assert a.frames == b.frames
        np.testing.assert_array_equal(a.sigma(True), b.sigma(True))
        np.testing.assert_array_equal(a.sigma(False), b.sigma(False))
    assert back[0].T_U_T_robot is not None and back[1].T_U_T_robot is None
    assert back[0].workpiece is not None and back[0].workpiece.frames == 30
    np.testing.assert_array_equal(back[0].workpiece.R, poses[0].workpiece.R)  # type: ignore[union-attr]
    assert not np.isfinite(back[1].standard_error[0])
    assert not list(tmp_path.glob(".program.json.*"))  # no temporary file left


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="other"), "not a file of taught poses"),
        (lambda d: d["poses"][0].pop("T_W_Tdes"), "pose 0: missing 'T_W_Tdes'"),
        (lambda d: d["poses"][0].update(frames=0), "pose 0.frames: a positive integer"),
        (lambda d: d["poses"][0]["T_W_Tdes"][0].__setitem__(0, 2.0), "T_W_Tdes"),
        (lambda d: d["poses"][1].update(standard_error_m_rad=[-1, 0]), "must not be negative"),
    ],
)
def test_a_bad_file_is_refused_naming_what_is_wrong(tmp_path, edit, message: str) -> None:
    path = save_taught(tmp_path / "program.json", _taught())
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=message):
        load_taught(path)


def test_a_missing_or_broken_file_is_refused(tmp_path) -> None:
    with pytest.raises(InputError, match="cannot be read"):
        load_taught(tmp_path / "none.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(InputError, match="not JSON"):
        load_taught(tmp_path / "broken.json")
