# SPDX-License-Identifier: MIT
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
_FST_PRIMED = const(8)  # softhand_shared.fsrmodel.PRIMED (not imported: it loads only with estx)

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


# FingerModel.par: the parameters the step reads, in one array('i') (a native kernel reads it in a few
# instructions).
_P_DIVIDER = const(0)
_P_R0 = const(1)
_P_R90 = const(2)
_P_GAIN = const(3)
_P_OFFSET = const(4)
_P_VALID = const(5)
_P_DEGREE = const(6)
_P_CENTER = const(7)
_P_HALF = const(8)
_P_N = const(9)

# Estimator.st: filter state, array('i')
_ST_ANGLE_Q4 = const(0)
_ST_FM_Q4 = const(1)
_ST_FM_1 = const(2)      # the two previous F_m samples, for the median of 3
_ST_FM_2 = const(3)
_ST_AN_1 = const(4)      # the same for the angle
_ST_AN_2 = const(5)
_ST_PRIMED = const(6)
_ST_N = const(7)


class FingerModel:
    """One finger's calibrated parameters: ``par`` (array('i'), _P_*: divider, bend r0/r90, FSR gain/offset,
    valid, degree, center, half), ``coefs_q6`` (array('i')) and ``threshold_mN``.

    Issue 14: with a calibration that has the "est" block (version 2) ``x`` is the module softhand_fw.estx
    (the FSR creep/hysteresis inverse, the corrected F_i, the angle-band + CUSUM detector) and ``ext`` its
    array (layout estx.X_*); without one both are None, nothing of it is loaded (RAM: a 128 KB heap) and
    the finger runs the thesis method whatever the params est/det say."""

    def __init__(self):
        self.coefs_q6 = config.int_array(fixedpoint.MAX_DEGREE + 1)
        self.par = config.int_array(_P_N)
        self.set_nominal()

    def set_nominal(self):
        p = self.par
        p[_P_VALID] = 0
        p[_P_DIVIDER] = sensors.NOMINAL_DIVIDER_OHM
        p[_P_R0] = sensors.NOMINAL_R0_OHM
        p[_P_R90] = sensors.NOMINAL_R90_OHM
        p[_P_GAIN] = sensors.NOMINAL_MN_PER_US_Q8
        p[_P_OFFSET] = sensors.NOMINAL_OFFSET_US
        p[_P_DEGREE] = 1
        p[_P_CENTER] = 0
        p[_P_HALF] = 9000
        for i in range(len(self.coefs_q6)):
            self.coefs_q6[i] = 0
        self.threshold_mN = _DEFAULT_THRESHOLD_MN
        self.x = self.ext = None

    def apply(self, fc, divider_ohm):
        """Copy one validated calibration finger dict (DESIGN "Calibration file") into the model."""
        b = fc["bend"]
        f = fc["fsr"]
        q = fc["internal"]
        p = self.par
        p[_P_DIVIDER] = divider_ohm
        p[_P_R0] = b["r0_ohm"]
        p[_P_R90] = b["r90_ohm"]
        p[_P_GAIN] = f["mN_per_uS_q8"]
        p[_P_OFFSET] = f["offset_uS"]
        p[_P_DEGREE] = q["degree"]
        p[_P_CENTER] = q["center_cdeg"]
        p[_P_HALF] = q["half_cdeg"]
        for i in range(len(self.coefs_q6)):
            self.coefs_q6[i] = 0
        for i, c in enumerate(q["coef_q6"]):
            self.coefs_q6[i] = c
        self.threshold_mN = fc.get("threshold_mN", _DEFAULT_THRESHOLD_MN)
        self.x = self.ext = None
        if fc.get("est"):
            from . import estx, estx_load, forget     # issue 14: only a calibration with "est" loads them
            estx_load.apply(self, fc["est"])
            forget("softhand_fw.estx_load")
            self.x = estx
        p[_P_VALID] = 1


try:
    from softhand_shared._native import estimate as _update
    IMPL = "viper"
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _update = None  # no native emitter (CircuitPython, CPython): Estimator.update_py
    IMPL = "python"


class Estimator:
    def __init__(self, model):
        self.model = model
        self.st = config.int_array(_ST_N)
        self.angle_cdeg = 0
        self.fm_mN = 0
        self.fi_mN = 0
        self.fc_mN = 0

    def reset(self):
        self.st[_ST_PRIMED] = 0
        x = getattr(self.model, "ext", None)   # (test doubles of the model may lack it)
        if x is not None:
            x[_FST_PRIMED] = 0     # estx: the FSR correction starts again too

    def update_py(self, angle_cdeg, fm_mN):
        """update() in Python: the reference (softhand_shared._native.estimate is its machine-code twin)."""
        st = self.st
        par = self.model.par
        coefs = self.model.coefs_q6
        f1 = st[_ST_FM_1]
        f2 = st[_ST_FM_2]
        st[_ST_FM_2] = f1
        st[_ST_FM_1] = fm_mN
        g1 = st[_ST_AN_1]
        g2 = st[_ST_AN_2]
        st[_ST_AN_2] = g1
        st[_ST_AN_1] = angle_cdeg
        if not st[_ST_PRIMED]:  # start the filters at the first sample, not at zero
            aq = angle_cdeg << 4
            fq = fm_mN << 4
            st[_ST_FM_2] = fm_mN
            st[_ST_AN_2] = angle_cdeg
            st[_ST_PRIMED] = 1
        else:
            aq = st[_ST_ANGLE_Q4]
            aq += ((med3(angle_cdeg, g1, g2) << 4) - aq) >> _IIR_SHIFT
            fq = st[_ST_FM_Q4]
            fq += ((med3(fm_mN, f1, f2) << 4) - fq) >> _IIR_SHIFT
        st[_ST_ANGLE_Q4] = aq
        st[_ST_FM_Q4] = fq
        a = aq >> 4
        fm = fq >> 4
        self.angle_cdeg = a
        self.fm_mN = fm
        if par[_P_VALID]:
            fi = fixedpoint.eval_poly_mN(coefs, par[_P_DEGREE], a, par[_P_CENTER], par[_P_HALF])
            if fi > F_LIMIT_MN:
                fi = F_LIMIT_MN
            elif fi < -F_LIMIT_MN:
                fi = -F_LIMIT_MN
        else:
            fi = 0
        self.fi_mN = fi
        self.fc_mN = fm - fi

    update = _update if _update is not None else update_py


if _update is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del Estimator.update_py               # the kernel runs instead: free the reference's bytecode
