"""The live plots (uPlot): position and orientation error against the ±tolerance band, and the
corrections sent, over the rolling window of the session (time relative to now, seconds)."""

from __future__ import annotations

from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray

from engine.session import Snapshot
from engine.session.live import WINDOW

AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")  # x / w red, y / p green, z / r blue
BAND = "#888888"
TO_MM, TO_DEG = 1e3, 180 / np.pi


def _series(labels: tuple[str, ...], *, band: bool) -> tuple[Any, ...]:
    out: list[dict] = [{"label": "t [s]"}]
    for label, colour in zip(labels, AXIS_COLOURS * 2, strict=False):
        dash = (4.0, 3.0) if len(out) > 3 else None
        s = {"label": label, "stroke": colour, "width": 1.5}
        if dash is not None:
            s["dash"] = dash
        out.append(s)
    if band:
        out += [
            {"label": "+tol", "stroke": BAND, "width": 1.0, "dash": (6.0, 4.0)},
            {"label": "−tol", "stroke": BAND, "width": 1.0, "dash": (6.0, 4.0)},
        ]
    return tuple(out)


def _empty(n: int) -> tuple[NDArray[np.float64], ...]:
    return (np.array([-WINDOW, 0.0]), *(np.zeros(2) for _ in range(n)))


class LivePlots:
    """Three uPlot charts in the current GUI container, fed from snapshots."""

    def __init__(self, server: viser.ViserServer) -> None:
        gui = server.gui
        x_scale = {"x": {"time": False, "auto": False, "range": (-WINDOW, 0.0)}}
        common = {"scales": x_scale, "aspect": 2.0}
        self.position = gui.add_uplot(
            _empty(5),
            _series(("X [mm]", "Y [mm]", "Z [mm]"), band=True),
            title="Position error [mm]",
            **common,  # type: ignore[arg-type]
        )
        self.orientation = gui.add_uplot(
            _empty(5),
            _series(("W [deg]", "P [deg]", "R [deg]"), band=True),
            title="Orientation error [deg]",
            **common,  # type: ignore[arg-type]
        )
        self.offsets = gui.add_uplot(
            _empty(6),
            _series(("X [mm]", "Y [mm]", "Z [mm]", "W [deg]", "P [deg]", "R [deg]"), band=False),
            title="Corrections sent",
            **common,  # type: ignore[arg-type]
        )
        self.updates = 0

    def update(self, snap: Snapshot) -> None:
        """Show the snapshot's windows, time relative to the snapshot's instant."""
        p = snap.plots
        tol_mm = snap.settings.tolerance_pos * TO_MM
        tol_deg = snap.settings.tolerance_rot * TO_DEG
        if len(p.t_frames) >= 2:
            t = p.t_frames - snap.t
            e = p.error_frames
            band = np.ones_like(t)
            self.position.data = (
                t,
                *(e[:, k] * TO_MM for k in range(3)),
                band * tol_mm,
                -band * tol_mm,
            )
            self.orientation.data = (
                t,
                *(e[:, k] * TO_DEG for k in range(3, 6)),
                band * tol_deg,
                -band * tol_deg,
            )
        if len(p.t_estimates) >= 1:
            t = np.concatenate([p.t_estimates - snap.t, [0.0]])
            u = np.vstack([p.offsets, np.zeros((1, 6))])  # nothing sent since the last estimate
            scale = np.array([TO_MM] * 3 + [TO_DEG] * 3)
            self.offsets.data = (t, *(u[:, k] * scale[k] for k in range(6)))
        self.updates += 1
