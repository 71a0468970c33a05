"""`engine.interfaces.RobotLink` for the DPM mode on a FANUC controller: RMI and SNPX together.

RMI (`RmiLink`) carries frames, positions, registers, moves and alarms, as in the PR mode.
SNPX carries what RMI cannot: the TP program's handshake signals and DPM's offsets.

=================  ===========================================================================
``set_di``         %Q bit DI[n] (a robot input is a PLC output)
``get_do``         %I bit DO[n]
``dpm_write``      the six ``$INI_OFS`` channels in one write of %R1..%R12 (mm, deg as REALs),
                   refused (DpmRefused) unless tracking is on (DO[ready]) and the last offset
                   is consumed (all six read 0), as the in-process link refuses it
``dpm_consumed``   all six channels read 0 again (the controller zeroes each as it applies it)
``dpm_disable``    the six channels written 0 (an offset not applied is dropped); tracking
                   itself ends in the TP program (DI[finish]) or with a hold
``dpm_enable``     refused: tracking is the TP program's (``Track DPM``), started by DI[start]
``hold``           UOP UI[2] *HOLD pulsed off and on: every program pauses, DPM tracking ends
                   (RMI's ``FRC_Pause`` if SNPX is down)
=================  ===========================================================================

Neither protocol can be used without the other in this mode; the runner's faults (a link
that times out or drops) come from either.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.dpc.records import TO_MM_DEG
from engine.errors import DpmRefused, RobotError
from engine.robot.model import ArmModel
from engine.sim.links import check_signal
from engine.wire import snpx_protocol as s
from engine.wire.rmi_client import DEFAULT_TIMEOUT
from engine.wire.rmi_link import RmiLink
from engine.wire.snpx_client import DPM_ADDRESS, DPM_CHANNELS, SnpxClient

UI_HOLD = 2


class FanucLink(RmiLink):
    """RMI at ``host:rmi_port`` and SNPX at ``snpx_host:snpx_port`` (connected by
    `connect`); ``io`` is the TP program's signals and ``arm`` the arm's nominal model (the
    cell file's)."""

    def __init__(
        self,
        host: str,
        rmi_port: int,
        snpx_host: str,
        snpx_port: int,
        *,
        arm: ArmModel,
        io: IoMap,
        timeout: float = DEFAULT_TIMEOUT,
    ) -> None:
        super().__init__(host, rmi_port, arm=arm, timeout=timeout)
        self.snpx = SnpxClient(snpx_host, snpx_port, timeout=timeout)
        self.io = io

    def connect(self) -> None:
        self.rmi.connect()
        self.snpx.connect()

    def close(self) -> None:
        try:
            self.rmi.disconnect()
        finally:
            self.snpx.close()

    # -- the TP program's signals --------------------------------------------------------

    def set_di(self, n: int, value: bool) -> None:
        check_signal(n, "DI")
        if not isinstance(value, bool | np.bool_):
            raise RobotError(f"DI[{n}] value {value!r} invalid; allowed True or False")
        self.snpx.write_bit(s.Q_BITS, n, bool(value))

    def get_do(self, n: int) -> bool:
        check_signal(n, "DO")
        return self.snpx.read_bit(s.I_BITS, n)

    def hold(self) -> None:
        self._forget_program()
        try:
            self.snpx.write_bit(s.Q_BITS, s.UI_OFFSET + UI_HOLD, False)
            self.snpx.write_bit(s.Q_BITS, s.UI_OFFSET + UI_HOLD, True)
        except (OSError, RobotError):
            super().hold()  # SNPX down: RMI_MOVE held at least

    # -- DPM ---------------------------------------------------------------------------

    def _offsets(self) -> list[float]:
        return self.snpx.read_floats(DPM_ADDRESS, DPM_CHANNELS)

    def dpm_enable(self) -> None:
        raise DpmRefused(
            "over the network DPM tracking is the TP program's (Track DPM): set "
            f"DI[{self.io.di_start}] and wait for DO[{self.io.do_ready}]"
        )

    def dpm_write(self, offset: NDArray) -> None:
        d = np.asarray(offset, dtype=np.float64)
        if d.shape != (6,) or not np.isfinite(d).all():
            raise DpmRefused(
                f"DPM offset must be 6 finite numbers (x, y, z, w, p, r), got {offset!r}"
            )
        if not self.get_do(self.io.do_ready):
            raise DpmRefused(
                f"DPM offset refused: tracking is not active (DO[{self.io.do_ready}] off)"
            )
        pending = self._offsets()
        if any(pending):
            raise DpmRefused(f"DPM offset refused: the previous offset is not consumed ({pending})")
        self.snpx.write_floats(DPM_ADDRESS, (d * TO_MM_DEG).tolist())

    def dpm_consumed(self) -> bool:
        return not any(self._offsets())

    def dpm_disable(self) -> None:
        self.snpx.write_floats(DPM_ADDRESS, [0.0] * DPM_CHANNELS)
