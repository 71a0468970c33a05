"""The physical range of every number of a cell file, in the file's units, with its source.

A value outside its range is one no robot cell can have (or one that would stall or break
the simulation: a latency of zero never advances the clock). The bounds are generous:
they refuse the impossible, not the unusual. Errors, noise and rigidity terms may be 0,
which turns that term off in the simulation.
"""

from __future__ import annotations

from engine.cell.fields import Range
from engine.control.pid import KD_MAX, KI_MAX, KP_MAX

# --- Places and directions -------------------------------------------------------------------
# A point of the cell in B or in W: the largest FANUC arms reach 4.7 m and the tracker stands
# within its 4 m measuring range of them; 10 m from the robot is outside any cell.
CELL_POSITION = Range(-10_000.0, 10_000.0, "mm")
# A point on the tool in F or T (the TCP, the targets, the payload's centre of mass): the
# largest end effectors of the heaviest arms are about 2 m across.
TOOL_POSITION = Range(-2_000.0, 2_000.0, "mm")
# W, P, R of a pose: a pendant shows them in ±180°; a turn either way is accepted.
POSE_ANGLE = Range(-360.0, 360.0, "deg")
# A joint angle: no FANUC joint strokes two turns either way (the widest wrists ±450°); the
# URDF's own limits are checked after.
JOINT_ANGLE = Range(-720.0, 720.0, "deg")
# A component of a target's normal, a direction normalised on load (a unit vector's are in ±1).
DIRECTION = Range(-1.0, 1.0)

# --- The robot --------------------------------------------------------------------------------
# ISO 9283 pose repeatability: datasheets give ±0.01 mm (the smallest arms) to ±0.5 mm (the
# largest palletisers).
REPEATABILITY = Range(0.001, 1.0, "mm")
# The tool carried (it has mass: pin, targets, adapter); 2.3 t is the largest rated payload of
# a FANUC arm (M-2000iA/2300).
PAYLOAD = Range(0.0, 2_300.0, "kg", lo_open=True)
# Standard deviations of an arm's geometric errors and of its taught frames: machining,
# assembly and teaching leave tens to hundreds of micrometres and hundredths of a degree;
# 10 mm or 5° is an arm or a frame gone wrong, not an uncalibrated one.
ERROR_LENGTH = Range(0.0, 10.0, "mm")
ERROR_ANGLE = Range(0.0, 5.0, "deg")
# Joint compliance: 0 for a rigid joint; a size-14 strain-wave gear, the softest of a robot's
# reducers, is about 3e3 N·m/rad stiff (3e-4 rad/(N·m)) at low torque.
COMPLIANCE = Range(0.0, 1e-3, "rad/(N·m)")
# Peak-to-peak transmission error of a reducer: catalogues give 1–1.5 arcmin for strain-wave
# gears; 10 arcmin is beyond a robot reducer's.
TRANSMISSION_ERROR = Range(0.0, 10.0, "arcmin")

# --- The controller --------------------------------------------------------------------------
# A FANUC controller's interpolation period (ITP): 1 to 32 ms, 8 ms the common setting.
ITP = Range(0.001, 0.032, "s")
# The fastest TCP speed of a serial arm's linear move is about 4 m/s (2 m/s on both arms
# here); acceleration a few g for a serial arm (10 g bound).
LINEAR_SPEED = Range(0.0, 10_000.0, "mm/s", lo_open=True)
LINEAR_ACCEL = Range(0.0, 100_000.0, "mm/s²", lo_open=True)
# The fastest wrists turn about 1000–2000 °/s.
ROTATION_SPEED = Range(0.0, 3_600.0, "deg/s", lo_open=True)
ROTATION_ACCEL = Range(0.0, 100_000.0, "deg/s²", lo_open=True)
# A position loop's time constant, 1/Kp: position gains of 10–100 1/s give 10–100 ms. No axis
# follows its command instantly (and the cycles divide by it): at least 1 ms.
SERVO_TIME_CONSTANT = Range(0.001, 1.0, "s")
# FINE's in-position band: encoder counts, thousandths of a degree; 1° is no FINE stop.
INPOS_TOLERANCE = Range(0.0, 1.0, "deg", lo_open=True)
# The settling after FINE (0: none modelled); seconds would be a fault, not settling.
SETTLE_TIME = Range(0.0, 5.0, "s")
# One PC ⇄ controller call over Ethernet: at least 0.1 ms (two network stacks and a switch)
# and never zero, or a wait on the link never advances the simulated clock; a reply later
# than 2 s comes from a dead link.
PC_LATENCY = Range(1e-4, 2.0, "s")
# The TP program's watchdog on the PC's heartbeat (a WAIT ... TIMEOUT): longer than an ITP
# and than a PC's call, short enough that a dead PC's DPM tracking ends before anyone reaches
# the cell; a minute is the longest a cell would leave tracking on unattended.
HEARTBEAT_TIMEOUT = Range(0.1, 60.0, "s")
# Of the URDF's joint velocity limits: above 0 (the arm moves) and at most all of them.
JOINT_SPEED_FRACTION = Range(0.0, 1.0, lo_open=True)
# DPM (R739) limits, the integrator's safety settings: above 0 (a channel of limit 0 cannot
# correct) and finite. Per path: DPM corrects sensor-sized deviations (tens of mm, degrees);
# 500 mm or 90° is a move, not a correction. Per interpolation period: 10 mm or 5° in one ITP
# is a correction faster than the arm's own motion; each is also at most its per-path limit.
DPM_PER_PATH_LENGTH = Range(0.0, 500.0, "mm", lo_open=True)
DPM_PER_PATH_ANGLE = Range(0.0, 90.0, "deg", lo_open=True)
DPM_PER_ITP_LENGTH = Range(0.0, 10.0, "mm", lo_open=True)
DPM_PER_ITP_ANGLE = Range(0.0, 5.0, "deg", lo_open=True)
# FANUC numbers digital signals DI[n] and DO[n] from 1; 1024 bounds the standard I/O this
# product's handshake may use (an assumption: a cell with more configured I/O raises it).
SIGNAL_MIN, SIGNAL_MAX = 1, 1024

# --- The tool and the workpiece ---------------------------------------------------------------
# A pin or a fastener a robot inserts: millimetres to a few tens of millimetres across; 200 mm
# bounds it, and its length 1 m.
PIN_DIAMETER = Range(0.0, 200.0, "mm", lo_open=True)
PIN_LENGTH = Range(0.0, 1_000.0, "mm", lo_open=True)
# The cube's edge and its hole: above 0; the workpiece fits in the cell (the hole's fit in
# the cube is checked across the fields).
WORKPIECE_SIZE = Range(0.0, 5_000.0, "mm", lo_open=True)
HOLE_DIAMETER = Range(0.0, 200.0, "mm", lo_open=True)
HOLE_DEPTH = Range(0.0, 5_000.0, "mm", lo_open=True)

# --- The tracker ------------------------------------------------------------------------------
# Frame rate: the C-Track 780 measures at up to 29 Hz here; optical CMMs run at 1 Hz to about
# 1 kHz.
TRACKER_RATE = Range(1.0, 1_000.0, "Hz")
# Exposure to delivery: at least an exposure and a transfer (1 ms), never zero (a frame is
# delivered after it is taken); 2 s is a stalled pipeline.
TRACKER_LATENCY = Range(1e-3, 2.0, "s")
# A stereo camera bar: 900 mm on the C-Track 780; 5 m bounds any bar.
CAMERA_BASELINE = Range(0.0, 5_000.0, "mm", lo_open=True)
# Distances along C's axis (the measuring range, the noise's reference distance): a camera
# focuses from a decimetre or so; camera-based CMMs measure to about 10 m.
TRACKER_DISTANCE = Range(100.0, 20_000.0, "mm")
# Half the field of view, across and along the bar: a lens sees less than a half-space.
HALF_ANGLE = Range(0.0, 89.0, "deg", lo_open=True)
# Retro-reflective targets return light up to about 60° off their normal; 90° is grazing.
MAX_INCIDENCE = Range(0.0, 90.0, "deg", lo_open=True)
# Noise σ and the systematic field's amplitude: the C-Track's are hundredths of a millimetre;
# a millimetre is no CMM (0 turns the term off).
TRACKER_NOISE = Range(0.0, 1.0, "mm")
# The drift's correlation time: from turbulence (milliseconds) to thermal drift (an hour);
# never zero (it divides the time step).
DRIFT_TIME_CONSTANT = Range(1e-3, 3_600.0, "s")
# The systematic field's wavelength: above 0 (it divides); 100 m is a constant offset.
SYSTEMATIC_WAVELENGTH = Range(0.0, 100_000.0, "mm", lo_open=True)

# --- Random draws and correction-cycle presets ------------------------------------------------
# A seed of numpy's generators: a non-negative integer (2³² − 1 keeps it within any of them).
SEED_MIN, SEED_MAX = 0, 2**32 - 1
# Frames per estimate: 1000 frames is 34 s at 29 Hz.
FILTER_LENGTH_MIN, FILTER_LENGTH_MAX = 1, 1000
# The PID's gains, bounded where the control law bounds them (engine.control.pid).
KP = Range(0.0, KP_MAX)
KI = Range(0.0, KI_MAX, "1/s")
KD = Range(0.0, KD_MAX, "s")
# Waits of a cycle: the dwell inside tolerance and the settling after a PR move (0: none).
CYCLE_WAIT = Range(0.0, 10.0, "s")
# A corrective PR move's speed: from a crawl of 0.1 mm/s to an arm's approach speed near a
# part (the bounds of engine.dpc.settings.DpcSettings.pr_speed).
PR_SPEED = Range(0.1, 2_000.0, "mm/s")
# The tracker's noise of one frame's error at the TCP: above 0 (no tracker is noiseless; the
# stepwise cycle divides by it) and below a millimetre or a degree.
FRAME_SIGMA_LENGTH = Range(1e-6, 1.0, "mm")
FRAME_SIGMA_ANGLE = Range(1e-6, 1.0, "deg")
# The lever of a rotation's servo lag at the TCP, bounded by the arm's reach (4.7 m at most).
LEVER = Range(0.0, 5_000.0, "mm", lo_open=True)
