"""Estimation stage: internal force F_i = h(theta) and contact force F_c = F_m - F_i (thesis 3.3, eq. 3.13).

``FingerModel``: one finger's calibrated parameters, copied out of /calib.json at boot or commit into plain
int attributes and an array('i') of coefficients, so the step reads no dicts. Without a valid calibration
it holds the nominal sensor defaults (sensors.NOMINAL_*: R0 30 kOhm, R90 70 kOhm, F[N] ~ G[uS]/80) and no
internal-force model (``valid`` = 0, F_i = 0): enough for the open-loop sweep the calibration is fitted
from, and closed-loop actuation is refused elsewhere.

``Estimator(model)``.update(angle_cdeg, fm_mN): a median of the last 3 samples of F_m and of the angle (one wild sample,
e.g. a connector glitch, is removed outright instead of being smeared over many steps by the IIR, where it
could hold F_c above the contact threshold for several samples), then a light first-order IIR on angle and
F_m (alpha = 1/4 per 200 Hz step, time constant ~17 ms: it takes the edge off ADC noise and the 60 Hz valve
ripple; median + IIR add ~20 ms of delay, well under the thesis's ~400 ms detection delay), then F_i by the
shared fixed-point polynomial
(softhand_shared.fixedpoint.eval_poly_mN, eq. 3.10) at the filtered angle, then F_c. Outputs (ints):
angle_cdeg, fm_mN (filtered), fi_mN, fc_mN, all in +-100000 mN / -18000..36000 cdeg. The filters keep
4 fractional bits (q4) so a 1/4 step does not truncate small changes away. Allocation-free.
"""

from softhand_shared import const, fixedpoint, sensors

from . import config

# Constants of this stage only (named, with units; config.py holds the shared ones).
_IIR_SHIFT = const(2)  # first-order low-pass, alpha = 1/4 per step: time constant ~17 ms
_DEFAULT_THRESHOLD_MN = const(400)  # used only if a calibration gives none (thesis finger 2: 0.4 N)

F_LIMIT_MN = 100000  # F_i is clamped to +-100 N: a model asking for more is wrong, and F_c stays small-int


def med3(a, b, c):
    """Median of three ints without sorting (allocation-free)."""
    if a > b:
        if b >= c:
            return b
        return c if a > c else a
    if a >= c:
        return a
    return c if b > c else b


class FingerModel:
    def __init__(self):
        self.coefs_q6 = config.int_array(fixedpoint.MAX_DEGREE + 1)
        self.set_nominal()

    def set_nominal(self):
        self.valid = 0
        self.divider_ohm = sensors.NOMINAL_DIVIDER_OHM
        self.r0_ohm = sensors.NOMINAL_R0_OHM
        self.r90_ohm = sensors.NOMINAL_R90_OHM
        self.gain_q8 = sensors.NOMINAL_MN_PER_US_Q8
        self.offset_uS = sensors.NOMINAL_OFFSET_US
        self.degree = 1
        self.center_cdeg = 0
        self.half_cdeg = 9000
        for i in range(len(self.coefs_q6)):
            self.coefs_q6[i] = 0
        self.threshold_mN = _DEFAULT_THRESHOLD_MN

    def apply(self, fc, divider_ohm):
        """Copy one validated calibration finger dict (DESIGN "Calibration file") into the model."""
        b = fc["bend"]
        f = fc["fsr"]
        p = fc["internal"]
        self.divider_ohm = divider_ohm
        self.r0_ohm = b["r0_ohm"]
        self.r90_ohm = b["r90_ohm"]
        self.gain_q8 = f["mN_per_uS_q8"]
        self.offset_uS = f["offset_uS"]
        self.degree = p["degree"]
        self.center_cdeg = p["center_cdeg"]
        self.half_cdeg = p["half_cdeg"]
        for i in range(len(self.coefs_q6)):
            self.coefs_q6[i] = 0
        for i, c in enumerate(p["coef_q6"]):
            self.coefs_q6[i] = c
        self.threshold_mN = fc.get("threshold_mN", _DEFAULT_THRESHOLD_MN)
        self.valid = 1


class Estimator:
    def __init__(self, model):
        self.model = model
        self.angle_q4 = 0
        self.fm_q4 = 0
        self.fm_1 = 0      # the two previous F_m samples, for the median of 3
        self.fm_2 = 0
        self.an_1 = 0      # the same for the angle
        self.an_2 = 0
        self.primed = 0
        self.angle_cdeg = 0
        self.fm_mN = 0
        self.fi_mN = 0
        self.fc_mN = 0

    def reset(self):
        self.primed = 0

    def update(self, angle_cdeg, fm_mN):
        f1 = self.fm_1
        f2 = self.fm_2
        self.fm_2 = f1
        self.fm_1 = fm_mN
        g1 = self.an_1
        g2 = self.an_2
        self.an_2 = g1
        self.an_1 = angle_cdeg
        if not self.primed:  # start the filters at the first sample, not at zero
            self.angle_q4 = angle_cdeg << 4
            self.fm_q4 = fm_mN << 4
            self.fm_2 = fm_mN
            self.an_2 = angle_cdeg
            self.primed = 1
        else:
            fm_mN = med3(fm_mN, f1, f2)
            angle_cdeg = med3(angle_cdeg, g1, g2)
            self.angle_q4 += ((angle_cdeg << 4) - self.angle_q4) >> _IIR_SHIFT
            self.fm_q4 += ((fm_mN << 4) - self.fm_q4) >> _IIR_SHIFT
        a = self.angle_q4 >> 4
        fm = self.fm_q4 >> 4
        self.angle_cdeg = a
        self.fm_mN = fm
        m = self.model
        if m.valid:
            fi = fixedpoint.eval_poly_mN(m.coefs_q6, m.degree, a, m.center_cdeg, m.half_cdeg)
            if fi > F_LIMIT_MN:
                fi = F_LIMIT_MN
            elif fi < -F_LIMIT_MN:
                fi = -F_LIMIT_MN
        else:
            fi = 0
        self.fi_mN = fi
        self.fc_mN = fm - fi
