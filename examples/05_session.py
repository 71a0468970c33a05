"""05 — An operator's session scripted: what the HMI does, through the same engine API.

A session starts with a pose taught and the robot at the paper's Table 1 error from it; a
cycle corrects it. The cube is then moved (the taught pose, defined on it, follows), the user
frame probed (the cycles then use it), and a second cycle corrects onto the cube where it now
is. Every command is checked before it reaches the cell; a bad one raises at once.

Run: python examples/05_session.py [--realtime]
"""

from __future__ import annotations

import sys

from engine.errors import InputError
from engine.session import Session


def main(seed: int = 2, realtime: bool = False) -> dict:
    session = Session("lrmate200ic", seed=seed, realtime=realtime, record_dir=None)
    try:
        session.start_cycle()
        session.wait_idle()
        first = session.snapshot().last_run
        try:
            session.jog("user", "X", float("nan"))
        except InputError as e:
            refused = str(e)  # "jog step nan mm invalid; allowed 0 < |step| <= 50 mm"
        session.move_workpiece([15.0, -10.0, 0.0, 0.0, 0.0, 2.0])  # mm, deg
        session.wait_idle()
        session.probe_user_frame()
        session.wait_idle()
        session.start_cycle()
        session.wait_idle()
        snap = session.snapshot()
        second = snap.last_run
        assert first is not None and second is not None and snap.frames.user is not None
        return {
            "first": {k: first.report[k] for k in ("converged", "time_to_tolerance_s", "passed")},
            "refused": refused,
            "user_frame": list(snap.frames.user.deviation_mmdeg),
            "second": {k: second.report[k] for k in ("converged", "time_to_tolerance_s", "passed")},
            "runs": len(snap.runs),
        }
    finally:
        session.close()


if __name__ == "__main__":
    for key, value in main(realtime="--realtime" in sys.argv).items():
        print(f"{key}: {value}")
