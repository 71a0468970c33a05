"""``$SNPX_ASG``: the table that maps controller data onto %R words (FANUC B-82604EN ch. 6 as
the project's reference restates it, §2.6).

Each of the 80 slots maps ``size`` words from %R ``address`` (1-based) onto a variable; a
size beyond one element maps the elements that follow (R[n], R[n+1], …). The lower slot wins
where slots overlap; an unassigned word reads 0 and a write to one is dropped. ``multiply``
0 is an IEEE float over 2 words (low word first); any other value an int32 of
round(value × multiply). For I/O, multiply 1 is one word per signal and 0 sixteen signals
per word, the lowest in bit 0. ``var@a.b`` maps b words from word a of each element.

The variables this simulated controller has: ``R[n]``, ``PR[n]`` / ``PR[Gg:n]`` (50-word
position), ``POS[uf]`` (the current position, read only), DPM's
``$DPM_SCH[1].$GRP[1].$OFS[c].$INI_OFS`` (c 1-3: x, y, z [mm], 4-6: w, p, r [deg]),
``$MCR.$GENOVERRIDE`` and the signals ``DI[n]``, ``DI[Sn]``, ``DO[n]``.
Anything else is refused (`AsgError`).
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.dpc.records import TO_MM_DEG
from engine.geometry import pose_from_xyzwpr_mmdeg, xyzwpr_mmdeg_from_pose
from engine.robot.controller import JointRegister, SimController
from engine.wire import rmi_protocol

SLOTS = 80
MAX_ADDRESS = 16384
POSITION_WORDS = 50
CURRENT_FRAME = 15  # UF/UT 15 in a position: "the current one"


class AsgError(ValueError):
    """A SETASG that cannot be taken, or a write the variable refuses."""


def _scalar(value: float, multiply: int) -> bytes:
    if multiply == 0:
        return struct.pack("<f", value)
    scaled = round(value * multiply)
    if not -(2**31) <= scaled < 2**31:
        raise AsgError(f"{value} x {multiply} does not fit an int32")
    return struct.pack("<i", scaled)


def _unscalar(data: bytes, multiply: int) -> float:
    if multiply == 0:
        value = float(struct.unpack("<f", data)[0])
        if not np.isfinite(value):
            raise AsgError(f"{value} is not a finite number")
        return value
    return int(struct.unpack("<i", data)[0]) / multiply


class Variable:
    """One kind of controller data: ``words`` per element; read and write element ``k``
    (the k-th after the named one) as bytes, with the slot's multiply."""

    words = 2
    multiply = 0  # the multiply SETVAR writes a value with (0: float)

    def set(self, ctl: SimController, value: float) -> None:
        """``SETVAR``: the variable set to ``value`` (a 2-word one only)."""
        if self.words != 2:
            raise AsgError(f"SETVAR takes a numeric variable, not {self}")
        self.write(ctl, 0, _scalar(value, self.multiply), self.multiply)

    def read(self, ctl: SimController, k: int, multiply: int) -> bytes:
        raise NotImplementedError

    def write(self, ctl: SimController, k: int, data: bytes, multiply: int) -> None:
        raise AsgError(f"{self} is read only")


@dataclass(frozen=True)
class NumericRegister(Variable):
    n: int

    def read(self, ctl: SimController, k: int, multiply: int) -> bytes:
        return _scalar(ctl.numeric_registers.get(self.n + k, 0.0), multiply)

    def write(self, ctl: SimController, k: int, data: bytes, multiply: int) -> None:
        ctl.numeric_registers[self.n + k] = _unscalar(data, multiply)


@dataclass(frozen=True)
class DpmOffset(Variable):
    channel: int  # 1..6

    def read(self, ctl: SimController, k: int, multiply: int) -> bytes:
        c = self.channel - 1 + k
        return _scalar(float(ctl.dpm.pending[c] * TO_MM_DEG[c]), multiply)

    def write(self, ctl: SimController, k: int, data: bytes, multiply: int) -> None:
        c = self.channel - 1 + k
        ctl.dpm.set_channel(c, _unscalar(data, multiply) / TO_MM_DEG[c])


@dataclass(frozen=True)
class GenOverride(Variable):
    multiply = 1

    def read(self, ctl: SimController, k: int, multiply: int) -> bytes:
        return _scalar(ctl.override, multiply or 1)

    def write(self, ctl: SimController, k: int, data: bytes, multiply: int) -> None:
        value = _unscalar(data, multiply or 1)
        if value != int(value) or not 1 <= value <= 100:
            raise AsgError(f"$MCR.$GENOVERRIDE {value}; allowed integers 1..100")
        ctl.override = int(value)


@dataclass(frozen=True)
class Signal(Variable):
    kind: str  # DI, DO
    n: int
    words = 1

    def _table(self, ctl: SimController) -> dict[int, bool]:
        return ctl.do if self.kind == "DO" else ctl.di

    def read(self, ctl: SimController, k: int, multiply: int) -> bytes:
        table = self._table(ctl)
        if multiply:
            return struct.pack("<H", int(table.get(self.n + k, False)))
        bits = sum(1 << b for b in range(16) if table.get(self.n + 16 * k + b, False))
        return struct.pack("<H", bits)

    def write(self, ctl: SimController, k: int, data: bytes, multiply: int) -> None:
        if self.kind == "DO":
            raise AsgError(f"{self.kind}[{self.n}] is an output of the robot: read only")
        (word,) = struct.unpack("<H", data)
        table = self._table(ctl)
        if multiply:
            table[self.n + k] = bool(word)
        else:
            for b in range(16):
                table[self.n + 16 * k + b] = bool(word >> b & 1)


@dataclass(frozen=True)
class Position(Variable):
    """PR[n] (``register``) or the current position in user frame ``uframe`` (POS)."""

    register: int | None
    uframe: int = 0
    words = POSITION_WORDS

    def read(self, ctl: SimController, k: int, multiply: int) -> bytes:
        if self.register is None:
            uf = ctl.uframe if self.uframe == CURRENT_FRAME else self.uframe
            T_B_T = ctl.uframes[ctl.uframe] @ ctl.current_pose()
            T_U_T = np.linalg.inv(ctl.uframes.get(uf, np.eye(4))) @ T_B_T
            return _position(T_U_T, ctl.joints_fanuc(), uf, ctl.utool, multiply)
        pr = ctl.registers.get(self.register + k)
        if pr is None:
            return bytes(2 * POSITION_WORDS)
        if isinstance(pr, JointRegister):
            T = ctl.pose_at_joints(pr.joints)
            return _position(T, pr.joints, ctl.uframe, ctl.utool, multiply)
        return _position(pr.T_U_T, None, pr.uframe, pr.utool, multiply)

    def write(self, ctl: SimController, k: int, data: bytes, multiply: int) -> None:
        if self.register is None:
            raise AsgError("POS[] is the current position: read only")
        values = [_unscalar(data[4 * i : 4 * i + 4], multiply) for i in range(6)]
        uf, ut = struct.unpack_from("<hh", data, 90)
        uf = ctl.uframe if uf == CURRENT_FRAME else uf
        ut = ctl.utool if ut == CURRENT_FRAME else ut
        try:
            T = pose_from_xyzwpr_mmdeg([rmi_protocol.as_real(v) for v in values])
            ctl.write_register(self.register + k, T, uf, ut)
        except Exception as exc:
            raise AsgError(f"PR[{self.register + k}]: {exc}") from None


def _position(
    T: NDArray[np.float64], joints: NDArray[np.float64] | None, uf: int, ut: int, multiply: int
) -> bytes:
    """The 50-word position structure: X..E3, the configuration, J1..J9, UF, UT."""
    out = bytearray(2 * POSITION_WORDS)
    xyzwpr = xyzwpr_mmdeg_from_pose(T).tolist() + [0.0] * 3
    out[0:36] = b"".join(_scalar(v, multiply) for v in xyzwpr)
    # FLIP, LEFT, UP, FRONT, TURN4-6 (the simulator's one branch: N, R, U, T, 0 0 0).
    struct.pack_into("<hhhhhhh", out, 36, 0, 0, 1, 1, 0, 0, 0)
    struct.pack_into("<H", out, 50, 0x0101)  # VALIDC: fanuc_ucl reads its high byte
    if joints is not None:
        deg = np.degrees(joints).tolist() + [0.0] * 3
        out[52:88] = b"".join(_scalar(v, multiply) for v in deg)
        struct.pack_into("<H", out, 88, 0x0101)  # VALIDJ
    struct.pack_into("<hh", out, 90, uf, ut)
    return bytes(out)


_PATTERNS: list[tuple[re.Pattern[str], Callable[[re.Match[str]], Variable]]] = [
    (re.compile(r"R\[(\d+)\]"), lambda m: NumericRegister(int(m[1]))),
    (re.compile(r"PR\[(?:G1:)?(\d+)\]"), lambda m: Position(int(m[1]))),
    (re.compile(r"POS\[(?:G1:)?(\d+)\]"), lambda m: Position(None, int(m[1]))),
    (
        re.compile(r"\$DPM_SCH\[1\]\.\$GRP\[1\]\.\$OFS\[([1-6])\]\.\$INI_OFS"),
        lambda m: DpmOffset(int(m[1])),
    ),
    (re.compile(r"\$MCR\.\$GENOVERRIDE"), lambda m: GenOverride()),
    (re.compile(r"(DI|DO)\[S?(\d+)\]"), lambda m: Signal(m[1], int(m[2]))),
]


def variable(name: str) -> tuple[Variable, tuple[int, int] | None]:
    """The variable a ``SETASG`` names and its ``@a.b`` slice (None: whole elements).

    Raises:
        AsgError: One this controller does not have.
    """
    base, _, cut = name.partition("@")
    sliced = None
    if cut:
        m = re.fullmatch(r"(\d+)\.(\d+)", cut)
        if m is None:
            raise AsgError(f"{name!r}: a slice is @first.count")
        sliced = (int(m[1]), int(m[2]))
    for pattern, make in _PATTERNS:
        m = pattern.fullmatch(base.upper())
        if m is not None:
            var = make(m)
            if sliced is not None and not (
                1 <= sliced[0] and sliced[1] >= 1 and sliced[0] + sliced[1] - 1 <= var.words
            ):
                raise AsgError(f"{name!r}: slice beyond the {var.words} words of one element")
            return var, sliced
    raise AsgError(f"{name!r} is not a variable of this controller")


@dataclass(frozen=True)
class Slot:
    address: int  # 1-based %R
    size: int  # words
    var: Variable
    multiply: int
    sliced: tuple[int, int] | None

    @property
    def element_words(self) -> int:
        return self.var.words if self.sliced is None else self.sliced[1]

    def covers(self, address: int) -> bool:
        return self.address <= address < self.address + self.size


class AsgTable:
    """One connection's assignment table (SETASG fills the first free slot)."""

    def __init__(self) -> None:
        # The factory default: %R1..%R10000 are R[1..10000] as 16-bit integers.
        self.slots: list[Slot] = [Slot(1, 10000, NumericRegister(1), 1, (1, 1))]

    def clear(self) -> None:
        self.slots = []

    def assign(self, address: int, size: int, name: str, multiply: int) -> None:
        if len(self.slots) >= SLOTS:
            raise AsgError(f"all {SLOTS} slots are used: CLRASG first")
        if not 1 <= address <= MAX_ADDRESS or not 1 <= size <= MAX_ADDRESS - address + 1:
            raise AsgError(f"address {address} size {size}; allowed within %R1..%R{MAX_ADDRESS}")
        var, sliced = variable(name)
        if isinstance(var, Position) and var.register is None and size > var.words:
            raise AsgError("POS[] cannot be assigned consecutively")
        self.slots.append(Slot(address, size, var, multiply, sliced))

    def _slot(self, address: int) -> Slot | None:
        return next((s for s in self.slots if s.covers(address)), None)

    def _element(self, ctl: SimController, slot: Slot, k: int) -> bytes:
        whole = slot.var.read(ctl, k, slot.multiply)
        if slot.sliced is None:
            return whole
        first, count = slot.sliced
        return whole[2 * (first - 1) : 2 * (first - 1 + count)]

    def read(self, ctl: SimController, index: int, count: int) -> bytes:
        """%R words ``index``..``index + count - 1`` (0-based) as bytes."""
        out = bytearray()
        cache: dict[tuple[int, int], bytes] = {}
        for address in range(index + 1, index + count + 1):
            slot = self._slot(address)
            if slot is None:
                out += b"\x00\x00"
                continue
            offset = address - slot.address
            k, j = divmod(offset, slot.element_words)
            key = (id(slot), k)
            if key not in cache:
                cache[key] = self._element(ctl, slot, k)
            out += cache[key][2 * j : 2 * j + 2]
        return bytes(out)

    def write(self, ctl: SimController, index: int, data: bytes) -> None:
        """Write %R words from ``index`` (0-based); each element it touches is read, the words
        written over it, and the element written back whole."""
        touched: dict[tuple[int, int], tuple[Slot, dict[int, bytes]]] = {}
        for w in range(len(data) // 2):
            slot = self._slot(index + 1 + w)
            if slot is None:
                continue  # unassigned: dropped
            k, j = divmod(index + w + 1 - slot.address, slot.element_words)
            touched.setdefault((id(slot), k), (slot, {}))[1][j] = data[2 * w : 2 * w + 2]
        for (_, k), (slot, words) in touched.items():
            element = bytearray(slot.var.read(ctl, k, slot.multiply))
            first = 0 if slot.sliced is None else slot.sliced[0] - 1
            for j, word in words.items():
                element[2 * (first + j) : 2 * (first + j) + 2] = word
            slot.var.write(ctl, k, bytes(element), slot.multiply)
