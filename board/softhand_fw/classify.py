# SPDX-License-Identifier: MIT
"""Object classification for the `auto` grasp (issue 16): what is in the hand, from the first ~400 ms of contact.

``decide(contact_cdeg, slope_cdeg_per_N, bend_nominal) -> CLS_*`` is the decision rule (pure, integer,
allocation-free); ``update(o, fingers, no_object) -> CLS_PENDING or a class`` feeds it from the fingers during
an `auto` grasp (``o = new()`` or hand.py's ``obj``: one array('i'), O_CLASS, O_SLOPE (cdeg/N), O_CONTACT
(cdeg), O_RISE (mN), O_BEND (1 = bend map not captured); O_CLASS = CLS_PENDING before each grasp), and
``targets(cls, ceiling_mN, out, contact_cdeg, bend_nominal)`` fills the class's targets for an object of that
size (mN, F1 = F2 = F3 / 2; ``class_f3`` the F3).
Classes (index into protocol.OBJECT_CLASS_NAMES): 0 none, 1 unknown, 2 rigid, 3 soft, 4 crushable; -1 = not
decided. The module costs ~2 KB of heap on the 64-bit VM: hand.py has it loaded (by the main loop, outside
the step) only while an auto grasp is being classified, and dropped after (the 128 KB budget,
tests/test_fw_heap.py).

The cues (both measured by the board during the probe grasp at the lowest level, 0.4/0.4/0.8 N):

- contact angle: the mean finger angle at contact (finger.c_angle, thesis 5.5: the can is touched late, at
  ~40 % duty, the plastic cup lets the finger reach only ~30 deg). A proxy for the object's size, and the
  cue that tells the two cups apart (the paper cup's stiffer wall is touched ~3 deg earlier; their slopes
  overlap).
- stiffness cue (thesis 5.6): finger 3's angle change per N of contact force over _WINDOW_MS after its
  contact. Finger 3 is used because it pushes twice the force of fingers 1/2 (F1 + F2 = F3), so its F_c
  keeps rising after contact (by ~0.4 N at the probe level) while fingers 1/2 often touch at or above
  their 0.5 N target and their F_c does not rise at all. Measured at a fixed time after contact rather
  than at the first 0.3 N of rise (finger.py's early cue): the bend lags the force by the finger's
  inflation time constant, and the early cue read a paper cup as rigid.
  The force's rise per % duty was looked at and is not used: during the window the PI is already
  backing the duty off while F_c still rises (inflation lag), so its sign is not the object's.

A hand whose bend map was never captured (the calibration, or the lack of one, leaves the firmware's
nominal 30 kOhm / 70 kOhm flex constants, softhand_shared.sensors.NOMINAL_R0_OHM/R90_OHM, on a finger; a
real two-point capture never lands on both exactly): the contact angle is then off by several degrees
(flex parts spread +-8 % in R0 and R90: ~5 deg of offset and up to ~20 % of gain at 25 deg), too much for
the 23.65 / 25.5 deg splits between the cups and the egg (a plastic cup read 22.0 deg there and got the paper
cup's 1.8 N: crushed). ``bend_nominal(fingers)`` detects it and the rule falls back: the 40 deg split
(narrow vs wide, a ~25 deg gap) and the slope are still used (the slope is a ratio, only the gain error
scales it), but every WIDE object gets the gentlest level, the probe's 0.8 N, whatever its class: nothing
is crushed, a paper cup is mostly dropped. O_BEND, `status` and the EV object line say so
(``"bend": "nominal"``) so the user knows to capture the bend (`softhand calibrate`).

What fails without it (issue 16 report, 8 workflow-calibrated hands, lift 30 cm, rotate +-90 deg): at
0.5/0.5/1 N the paper cup slips out at the rotation (grip mu * 2 N ~0.6 N < load ~0.8 N); the can is
classified right (24/24) but is dropped at the rotation at ANY target the 5 N guard allows (the plant's can
needs F3 ~8.1 N, 16 N in total, through the rotation: tools/bench_auto.py section 6b computes it from the
plant's load formula; with the guard raised to 10 N and F3 8.5 N the board's NOISE diagnostic trips on
finger 3's FSR, whose 47 kOhm divider is near the rail there: the "what if" row of section 6); held when
only lifted (F3 ~3.9 N needed). The paper cup: no fixed level keeps more than ~83 % of the simulated cups
intact even under ideal force control (section 6b), because friction, lever and crush force are drawn
independently of everything the board measures. The simulator gives no signal before a slip (simvm_plant:
the slip state is read by nothing but the drop; the fingers' angle and force do not change until the
object is gone) nor before a yield (the wall is linear up to its crush force), so no grip boost.
"""
from array import array

from softhand_shared import const, sensors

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
_PAR_R0 = const(1)             # estimation.FingerModel.par indices (estimation._P_R0 / _P_R90)
_PAR_R90 = const(2)

# Decision thresholds (issue 16 report: the cues of 24 auto grasps per kind on 8 workflow-calibrated hands,
# probe 0.4/0.4/0.8 N: can slope 8-254 cdeg/N, contact 53-56 deg; hat 503-4775, 52-58 deg; egg 4-250,
# 26.8-29.6 deg; plastic cup 156-1930, 24.2-27 deg; paper cup 277-993, 20.9-23.6 deg)
_BIG_CONTACT_CDEG = const(4000)   # contact above 40 deg: a narrow object (can, hat); cups and eggs touch < 30
_STIFF_BIG_CDEG_PER_N = const(400)    # narrow objects: rigid below (can < 260, hat > 500)
_STIFF_SMALL_CDEG_PER_N = const(300)  # wide objects: rigid below (egg < 260; one plastic cup instance ~156)
_THIN_CUP_CDEG = const(2365)      # a wide object touched below 23.65 deg: the paper cup's stiffer thin wall is
                                  # touched earliest. After the issue 14 estimator (80 grasps each, 8 workflow
                                  # hands, bench seed 1): paper cups 20.2-23.5 deg (mean 22.0, sd 0.6), plastic
                                  # 23.8-26.6 (25.3, sd 0.6); 24.0 gave 2 plastic cups the paper level (both
                                  # crushed). 23.65 is the equal-error point of the two (~0.3 % each, normal
                                  # fit); the slope is not used (the paper cup's overlaps the egg's)
_EGG_MIN_CDEG = const(2550)       # a wide rigid object is egg-sized: eggs touch at 26.8-29.6 deg (26.1 on a hand
                                  # calibrated on nominal constants); a plastic cup read stiff (slope 233, rise
                                  # only 0.2 N) touched at 24.8 deg

# Targets per class: F3 in mN (F1 = F2 = F3 / 2, thesis 5.8's two-side rule), which is also the class's
# crush guard (no finger of that class is asked for more). The hand's own guard (params ceiling_mN, the
# FORCE_CEILING fault, default 5 N) caps F3 at 90 % of it.
# - unknown: the probe's, 0.4/0.4/0.8 N: the lowest level (a plastic cup held 21/21 with lift and rotation)
# - rigid, narrow (can, bottle) 2/2/4 N: a 300 g can (mu 0.45) lifted loads ~3.2 N: 8 N in total gives 3.6 N
#   of grip (held 7/7 lifted); about the most the simulated hand makes on a can (4.5 N on finger 3 saturates
#   the valve: LEAK fault). Rotated by 90 deg the simulated can needs F3 ~8.1 N, beyond the 5 N guard:
#   dropped at 2.25/2.25/4.5 N too (bench section 6b / its "what if" row)
# - rigid, wide (egg) 0.6/0.6/1.2 N: an egg never breaks (thesis 5.8) and a 6 g one holds at any level; kept
#   low because a plastic cup read as rigid (one instance in 24) must survive it
# - soft 1/1/2 N: an 80 g hat, mu 0.9: 4 N in total holds it with a wide margin
# - crushable, plastic-cup-like 0.4/0.4/0.8 N: the probe level (0.5/0.5/1 N deformed 3 plastic cups in 21)
# - crushable, thin (paper-cup-like) 0.9/0.9/1.8 N: the fewest drops + crushes over the simulated paper cup's
#   spread (friction 0.30 +- 0.04, crush 2.45 +- 0.4 N, lever 6.5 +- 1.2); 0.5/0.5/1 N dropped 17 of 21, and
#   no level keeps more than ~80 % intact (1.6 N 11/16, 1.8 N 11/16, 2.0 N 12/16 on 4 hands)
CLASS_F3_MN = (0, 800, 4000, 2000, 1800)
_RIGID_WIDE_F3_MN = const(1200)
_PLASTIC_F3_MN = const(800)
PROBE_MN = (400, 400, 800)


def decide(contact_cdeg, slope_cdeg_per_N, bend_nominal=0):
    """The decision rule: mean contact angle (cdeg) and finger 3's slope (cdeg per N) -> class.
    ``bend_nominal``: the angles come from the nominal flex constants (see the module doc): the contact angle
    only splits narrow from wide; a wide object is rigid or crushable by its slope alone."""
    if contact_cdeg > _BIG_CONTACT_CDEG:
        return _CLS_RIGID if slope_cdeg_per_N < _STIFF_BIG_CDEG_PER_N else _CLS_SOFT
    if contact_cdeg < _EGG_MIN_CDEG and not bend_nominal:  # below 23.65 deg the thin cup, then plastic cups
        return _CLS_CRUSHABLE
    return _CLS_RIGID if slope_cdeg_per_N < _STIFF_SMALL_CDEG_PER_N else _CLS_CRUSHABLE


def class_f3(cls, contact_cdeg, bend_nominal=0):
    """The class's F3 target (mN) for an object touched at ``contact_cdeg`` (its crush guard); on a hand whose
    bend was not captured (``bend_nominal``) every wide object gets the probe's (lowest) F3."""
    if cls < 0 or cls > 4:
        return 0
    if bend_nominal and cls != CLS_NONE and contact_cdeg <= _BIG_CONTACT_CDEG:
        return PROBE_MN[2]
    if cls == _CLS_RIGID and contact_cdeg <= _BIG_CONTACT_CDEG:
        return _RIGID_WIDE_F3_MN
    if cls == _CLS_CRUSHABLE and contact_cdeg >= _THIN_CUP_CDEG:   # not the thin cup
        return _PLASTIC_F3_MN
    return CLASS_F3_MN[cls]


def bend_nominal(fingers):
    """1 if any finger's bend map is the firmware's nominal one (never captured), else 0."""
    for f in fingers:
        p = f.est.model.par
        if p[_PAR_R0] == sensors.NOMINAL_R0_OHM and p[_PAR_R90] == sensors.NOMINAL_R90_OHM:
            return 1
    return 0


def targets(cls, ceiling_mN, out, contact_cdeg=0, bend_nominal=0):
    """Fill ``out`` (3 ints, mN) with the class's targets for an object touched at ``contact_cdeg``:
    F3 = class_f3 capped at 90 % of the hand's force ceiling ``ceiling_mN``, F1 = F2 = F3 / 2 exactly."""
    f3 = class_f3(cls, contact_cdeg, bend_nominal)
    lim = ceiling_mN * 9 // 10
    f1 = (f3 if f3 < lim else lim) // 2
    out[0] = f1
    out[1] = f1
    out[2] = 2 * f1


O_CLASS = 0
O_SLOPE = 1
O_CONTACT = 2
O_RISE = 3
O_BEND = 4


def new():
    o = array("i", [CLS_PENDING, 0, 0, 0, 0])
    return o


def update(o, fingers, no_object):
    """One step of an `auto` grasp: ``fingers`` the hand's three finger.Finger, ``no_object`` the hand found
    nothing. -> CLS_PENDING until decided, then the class, once (CLS_PENDING again afterwards)."""
    if o[0] != CLS_PENDING:
        return CLS_PENDING
    if no_object:
        o[4] = bend_nominal(fingers)
        o[0] = CLS_NONE
        return CLS_NONE
    f3 = fingers[2]
    if f3.state != _FORCE or f3.t_ms < _WINDOW_MS:   # finger 3 not touched yet, or too recently
        return CLS_PENDING
    df = f3.est.fc_mN - f3.c_fc
    if df < _MIN_RISE_MN:
        if f3.t_ms < _WAIT_MAX_MS:
            return CLS_PENDING
        o[4] = bend_nominal(fingers)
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
    o[4] = bend_nominal(fingers)      # once, at the decision (not every step: the Cortex-M0 step budget)
    o[0] = decide(o[2], o[1], o[4])
    return o[0]
