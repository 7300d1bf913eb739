# SPDX-License-Identifier: MIT
"""Object classification for the `auto` grasp (issue 16): what is in the hand, from the first ~400 ms of contact.

``decide(contact_cdeg, slope_cdeg_per_N) -> CLS_*`` is the decision rule (pure, integer, allocation-free);
``update(o, fingers, no_object) -> CLS_PENDING or a class`` feeds it from the fingers during an `auto`
grasp (``o = new()`` or hand.py's ``obj``: one array('i'), O_CLASS, O_SLOPE (cdeg/N), O_CONTACT (cdeg),
O_RISE (mN); O_CLASS = CLS_PENDING before each grasp), and ``targets(cls, ceiling_mN, out)`` fills the
class's targets (mN, F1 = F2 = F3 / 2).
Classes (index into protocol.OBJECT_CLASS_NAMES): 0 none, 1 unknown, 2 rigid, 3 soft, 4 crushable; -1 = not
decided. The module costs ~2 KB of heap on the 64-bit VM: hand.py has it loaded (by the main loop, outside
the step) only while an auto grasp is being classified, and dropped after (the 128 KB budget,
tests/test_fw_heap.py).

The cues (both measured by the board during the probe grasp at the lowest cup level, 0.5/0.5/1 N):

- contact angle: the mean finger angle at contact (finger.c_angle, thesis 5.5: the can is touched late, at
  ~40 % duty, the plastic cup lets the finger reach only ~30 deg). A proxy for the object's size.
- stiffness cue (thesis 5.6): finger 3's angle change per N of contact force over _WINDOW_MS after its
  contact. Finger 3 is used because it pushes twice the force of fingers 1/2 (F1 + F2 = F3), so its F_c
  keeps rising after contact (by ~0.4 N at the probe level) while fingers 1/2 often touch at or above
  their 0.5 N target and their F_c does not rise at all. Measured at a fixed time after contact rather
  than at the first 0.3 N of rise (finger.py's early cue): the bend lags the force by the finger's
  inflation time constant, and the early cue read a paper cup as rigid.
  The force's rise per % duty was looked at and is not used: during the window the PI is already
  backing the duty off while F_c still rises (inflation lag), so its sign is not the object's.

Simulated hands (8 plant seeds, probe at 0.5/0.5/1 N, see the issue 16 report): contact angle rigid can
~50-58 deg, woolly hat ~50-58 deg, cups ~18-29 deg, egg ~22-31 deg; slope can / egg < 100 cdeg/N,
paper cup ~350-450, plastic cup ~700-850, hat > 1300.
"""
from array import array

from softhand_shared import const

CLS_PENDING = const(-1)
CLS_NONE = const(0)         # nothing in the hand (the approach reached max closure without contact)
_CLS_UNKNOWN = const(1)     # touched, but the cue could not be measured: keep the probe (lowest) targets
_CLS_RIGID = const(2)       # cans, bottles, eggs (thesis 5.8: eggs never broke at any force the hand makes)
_CLS_SOFT = const(3)        # fabric, sponge: compliant but not crushable
_CLS_CRUSHABLE = const(4)   # thin-walled cups

# Timing of the measurement
_WINDOW_MS = const(400)        # cue taken this long after finger 3's contact (bend time constant ~0.1-0.2 s)
_WAIT_MAX_MS = const(1500)     # no usable cue this long after finger 3's contact -> unknown
_MIN_RISE_MN = const(150)      # finger 3's F_c must have risen this much since contact for a slope
_FORCE = const(2)              # protocol.STATE_FORCE

# Decision thresholds
_BIG_CONTACT_CDEG = const(4000)   # contact above 40 deg: a narrow object (can, hat; cups/eggs touch < 32 deg)
_STIFF_CDEG_PER_N = const(200)    # slope below 2 deg/N = rigid: can / egg < 100, the stiffest cup ~350

# Targets per class: F3 in mN (F1 = F2 = F3 / 2, thesis 5.8's two-side rule), which is also the class's
# crush guard (no finger of that class is asked for more). The hand's own guard (params ceiling_mN, the
# FORCE_CEILING fault, default 5 N) caps F3 at 90 % of it.
# - unknown: the probe's, 0.5/0.5/1 N: the lowest level that held cups (thesis table 5.1)
# - rigid 2/2/4 N: a 300 g can (mu 0.45) lifted loads ~3.2 N: 8 N in total gives 3.6 N of grip; about the
#   most the simulated hand makes on a can (4.5 N on finger 3 saturates the valve: LEAK fault)
# - soft 1/1/2 N: an 80 g hat, mu 0.9: 4 N in total holds it with a wide margin
# - crushable 0.5/0.5/1 N: the plastic cup's best level (table 5.1, 9/10 intact); the cue does not tell
#   paper from plastic cups (their slopes overlap at 400 ms), and the paper cup's level crushes plastic
CLASS_F3_MN = (0, 1000, 4000, 2000, 1000)
PROBE_MN = (500, 500, 1000)


def decide(contact_cdeg, slope_cdeg_per_N):
    """The decision rule: mean contact angle (cdeg) and finger 3's slope (cdeg per N) -> class."""
    if slope_cdeg_per_N < _STIFF_CDEG_PER_N:
        return _CLS_RIGID
    if contact_cdeg > _BIG_CONTACT_CDEG:
        return _CLS_SOFT
    return _CLS_CRUSHABLE


def targets(cls, ceiling_mN, out):
    """Fill ``out`` (3 ints, mN) with the class's targets: F3 = CLASS_F3_MN[cls] capped at 90 % of the hand's
    force ceiling ``ceiling_mN``, F1 = F2 = F3 / 2 exactly."""
    f3 = CLASS_F3_MN[cls] if 0 <= cls < 5 else 0
    lim = ceiling_mN * 9 // 10
    f1 = (f3 if f3 < lim else lim) // 2
    out[0] = f1
    out[1] = f1
    out[2] = 2 * f1


O_CLASS = 0
O_SLOPE = 1
O_CONTACT = 2
O_RISE = 3


def new():
    o = array("i", [CLS_PENDING, 0, 0, 0])
    return o


def update(o, fingers, no_object):
    """One step of an `auto` grasp: ``fingers`` the hand's three finger.Finger, ``no_object`` the hand found
    nothing. -> CLS_PENDING until decided, then the class, once (CLS_PENDING again afterwards)."""
    if o[0] != CLS_PENDING:
        return CLS_PENDING
    if no_object:
        o[0] = CLS_NONE
        return CLS_NONE
    f3 = fingers[2]
    if f3.state != _FORCE or f3.t_ms < _WINDOW_MS:   # finger 3 not touched yet, or too recently
        return CLS_PENDING
    df = f3.est.fc_mN - f3.c_fc
    if df < _MIN_RISE_MN:
        if f3.t_ms < _WAIT_MAX_MS:
            return CLS_PENDING
        o[0] = _CLS_UNKNOWN
        return _CLS_UNKNOWN
    da = f3.est.angle_cdeg - f3.c_angle
    if da < 0:
        da = -da
    if da > 100000:          # keeps da * 1000 a small int on a 32-bit board (angles are < 360 deg)
        da = 100000
    n = 0
    s = 0
    for f in fingers:
        if f.state == _FORCE:
            s += f.c_angle
            n += 1
    o[2] = s // n
    o[3] = df
    o[1] = (da * 1000) // df
    o[0] = decide(o[2], o[1])
    return o[0]
