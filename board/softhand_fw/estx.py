# SPDX-License-Identifier: MIT
"""Issue 14, loaded only with a calibration that has the "est" block (estimation.FingerModel.apply).

- ``correct``: the FSR's creep and unloading hysteresis removed from the filtered F_m
  (softhand_shared.fsrmodel.fsr_correct) before F_i is subtracted (thesis eq. 3.13), F_i being the one fitted
  on the equally corrected calibration sweep; while the finger HOLDS (status HOLDING: at its target for
  a while) F_c through one more first-order low-pass (alpha 1/8 per step, ~37 ms at 200 Hz): the FSR's
  noise (~0.15 N, correlated over ~20 ms) would otherwise put ~0.14 N rms on the held estimate. Not while
  the force moves: in the loop its lag let a stiff rig's PI overshoot a 4 N target into the 5 N ceiling.
  est 2 adds the pressure channel (``fuse_py``): in HOLDING F_c = learnt stiffness x (free-space angle at
  this pressure - measured angle) + the hold's running mean of the FSR's F_c minus that.
  Param est (1; 0 = the thesis's F_m - F_i, 2 = est 1 + pressure fusion).
- ``bands``: contact detection with the threshold of the angle band the finger is in (from the corrected
  fit's residuals; thesis fig. 5.9 took one per finger) plus a one-sided CUSUM on the base-relative F_c.
  Param det (1; 0 = the thesis threshold).
- ``select``: swaps the thesis and the corrected F_i into the arrays the step's kernel reads.

Everything lives in ONE array('i') per finger, FingerModel.ext (a 128 KB heap: no new attributes), filled by
estx_load.apply at boot or `calib commit`: _X_* below (private: no global per name in the heap;
estx_load.X_* is the same layout, public, tests/board/vm/check_estx_load.py proves them equal). Allocation-free.
"""
from softhand_shared import const, fixedpoint

try:
    from . import _native_est as _k      # the kernels: correct and bands in machine code
    from ._native import KEEP_REFERENCES
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _k = None              # no native emitter (CircuitPython, CPython): the references run
    KEEP_REFERENCES = True
IMPL = "python" if _k is None else "viper"
if KEEP_REFERENCES:
    from softhand_shared import fsrmodel  # correct_py's (not loaded beside the kernels: 128 KB heap)

# FingerModel.ext layout: [0:9] fsrmodel.fsr_correct's coefficients and state, then
_X_FCQ = const(9)        # F_c through the hold low-pass, mN q4
_X_SEL = const(10)       # which F_i is in par/coefs_q6: 0 thesis, 1 corrected
_X_NBANDS = const(11)    # angle bands (0 = none: det 1 falls back to the thesis threshold)
_X_CUSUM_K = const(12)   # CUSUM drift allowance k, mN
_X_CUSUM_H = const(13)   # CUSUM decision level h, mN s
_X_CUSUM = const(14)     # CUSUM sum, mN ms
_X_FIRED = const(15)     # protocol.DETECTOR_NAMES index of the detector that fired
_X_FMC = const(16)       # corrected F_m, mN
_X_POLY = const(17)      # the F_i model NOT in use: degree, center, half, 11 coefficients
_X_EDGES = const(31)     # band upper edges, cdeg (8)
_X_TH = const(39)        # band thresholds, mN (8)
# est 2: the pressure channel (fuse_py)
_X_FSTEP = const(47)     # free-space angle table: knot spacing, Pa (0 = no table: est 2 = est 1)
_X_FN = const(48)        # knots (2..8), at 0, step, 2 step, ... Pa
_X_FREE = const(49)      # free-space angle at each knot, cdeg (8)
_X_DLQ = const(57)       # dl = free angle at this pressure - measured angle, low-passed, cdeg q4
_X_PST = const(58)       # the finger status at the previous step + 1 (0: dl's low-pass starts again)
_X_DLC = const(59)       # dl at the touch, cdeg
_X_FCC = const(60)       # F_c at the touch, mN
_X_A = const(61)         # finger stiffness learnt at the hold's start, mN per cdeg q8 (0: touch seen, not yet; -1 none)
_X_NH = const(62)        # samples in the hold's running mean (capped)
_X_CQ = const(63)        # running mean of F_c - stiffness * dl over the hold, mN q4
_X_N = const(64)
_P_DEGREE = const(6)    # estimation._P_DEGREE .. _P_HALF
_HOLD_SHIFT = const(3)  # HOLDING: F_c low-pass alpha 1/8 per step (~37 ms at 200 Hz)
_CUSUM_CAP = const(1 << 28)  # mN ms
_ST_MOVING = const(1)        # protocol.STATUS_MOVING, _CONTACT, _HOLDING
_ST_CONTACT = const(2)
_ST_HOLDING = const(3)
_FUSE_MIN_PA = const(2000)   # below this at the touch: no pressure sensor (or none worth it): FSR only
_FUSE_MIN_DL = const(200)    # the stiffness needs dl to have grown this much (cdeg) from touch to hold
_FUSE_A_MIN = const(26)      # stiffness range accepted, mN/cdeg q8 (10 .. 1000 mN/deg)
_FUSE_A_MAX = const(2560)
_FUSE_NH_MAX = const(4096)   # the running mean turns into a ~20 s moving average


def select(m, est):
    """Put the thesis (est 0) or the corrected (est 1, 2) F_i where the step's kernel reads it (a swap);
    ext[_X_SEL] = est (correct reads it: est 2 fuses the pressure channel)."""
    x = m.ext
    if x[_X_SEL] == est:
        return
    if (x[_X_SEL] == 0) != (est == 0):
        p = m.par
        c = m.coefs_q6
        for i in range(3):
            v = p[_P_DEGREE + i]
            p[_P_DEGREE + i] = x[_X_POLY + i]
            x[_X_POLY + i] = v
        for i in range(fixedpoint.MAX_DEGREE + 1):
            v = c[i]
            c[i] = x[_X_POLY + 3 + i]
            x[_X_POLY + 3 + i] = v
    x[_X_SEL] = est


def fuse_py(x, fc_mN, angle_cdeg, status, press_Pa):
    """est 2 (issue 14 point 2), every step with the FSR's F_c: -> F_c to use. The chamber pressure gives the
    angle the finger would have in free space (the calibration sweep's table, ext[_X_FREE]); the finger held
    short of it by dl pushes with stiffness * dl (thesis 5.6: the bend stops while the force rises), an
    estimate with no FSR in it: its noise is the pressure ADC's (white, it averages out) and it does not
    creep. The stiffness is learnt per grasp from the FSR between the touch and the hold's start (two points:
    F_c and dl at each). While HOLDING, F_c = stiffness * dl + the running mean over the hold of
    (FSR F_c - stiffness * dl): the pressure channel carries every change, the FSR only the level, so the
    FSR's noise and its creep during the hold mostly drop out. Not learnt (no pressure sensor, dl did not
    grow, stiffness out of range) or not holding: the FSR's F_c unchanged."""
    st = x[_X_FSTEP]
    n = x[_X_FN]
    p = press_Pa if press_Pa > 0 else 0
    k = p // st
    if k > n - 2:
        k = n - 2
    f = p - k * st
    if f > 2 * st:
        f = 2 * st
    dl = x[_X_FREE + k] + ((x[_X_FREE + k + 1] - x[_X_FREE + k]) * f) // st - angle_cdeg
    pst = x[_X_PST]
    q = dl << 4
    if pst:
        q = x[_X_DLQ]
        q += ((dl << 4) - q) >> 2
    x[_X_DLQ] = q
    d = q >> 4
    x[_X_PST] = status + 1
    if status == _ST_CONTACT:
        if pst == _ST_MOVING + 1:            # the touch: the first point of the stiffness
            x[_X_DLC] = d
            x[_X_FCC] = fc_mN
            x[_X_A] = 0 if p > _FUSE_MIN_PA else -1
        return fc_mN
    if status != _ST_HOLDING:
        return fc_mN
    if pst != _ST_HOLDING + 1:
        x[_X_NH] = 0
        if x[_X_A] == 0:                     # the hold's start: the second point
            a = -1
            dd = d - x[_X_DLC]
            if dd >= _FUSE_MIN_DL:
                a = ((fc_mN - x[_X_FCC]) << 8) // dd
                if a < _FUSE_A_MIN or a > _FUSE_A_MAX:
                    a = -1
            x[_X_A] = a
    a = x[_X_A]
    if a <= 0:
        return fc_mN
    fp = (a * d) >> 8
    nh = x[_X_NH]
    if nh < _FUSE_NH_MAX:
        nh += 1
        x[_X_NH] = nh
    c = (fc_mN - fp) << 4
    if nh > 1:
        c = x[_X_CQ] + (c - x[_X_CQ]) // nh
    x[_X_CQ] = c
    return fp + (c >> 4)


def correct_py(e, dt_ms, status, press_Pa):
    """After Estimator.update(): F_m corrected (ext[_X_FMC]), F_c = corrected F_m - F_i, with est 2 (ext[_X_SEL])
    and a free-angle table the pressure channel fused in (fuse_py), low-passed while ``status`` is HOLDING.
    The reference: ``correct`` is softhand_fw._native_est.correct, its machine-code twin, where the port has
    viper, else this."""
    x = e.model.ext
    fmc = fsrmodel.fsr_correct(x, e.fm_mN, dt_ms)
    x[_X_FMC] = fmc
    fc = fmc - e.fi_mN
    if x[_X_SEL] > 1 and x[_X_FSTEP] > 0:
        fc = fuse_py(x, fc, e.angle_cdeg, status, press_Pa)
    if status == _ST_HOLDING:
        q = x[_X_FCQ]
        q += ((fc << 4) - q) >> _HOLD_SHIFT
    else:
        q = fc << 4
    x[_X_FCQ] = q
    e.fc_mN = q >> 4


correct = _k.correct if _k is not None else correct_py


def bands_py(d, fc_mN, angle_cdeg, m, target_mN, dt_ms):
    """det 1, before contact, for contact.ContactDetector ``d``: (1) d.update() with the threshold of the
    angle band the finger is in; (2) a one-sided CUSUM S = max(0, S + (x - k) dt) above h on the same
    base-relative F_c x (from the calibration: k 3/4 of the finger's threshold, h = k * 60 ms): it fires on
    a sustained rise below the threshold. Returns 1 once contact is established (ext[_X_FIRED] says which: 2 band, 3 CUSUM).
    The reference: ``bands`` is softhand_fw._native_est.bands, its machine-code twin, where the port has viper."""
    b = m.ext
    n = b[_X_NBANDS] + _X_EDGES - 1
    i = _X_EDGES
    while i < n and angle_cdeg >= b[i]:
        i += 1
    if d.update(fc_mN, b[i + 8], target_mN, dt_ms):
        b[_X_FIRED] = 2
        return 1
    base = d.base_mN
    s = b[_X_CUSUM] + ((fc_mN - base if base > 0 else fc_mN) - b[_X_CUSUM_K]) * dt_ms
    if s < 0:
        s = 0
    elif s > _CUSUM_CAP:
        s = _CUSUM_CAP
    b[_X_CUSUM] = s
    if s > b[_X_CUSUM_H] * 1000:
        b[_X_FIRED] = 3
        d.contact = 1
        d.low_ms = 0
        return 1
    return 0


bands = _k.bands if _k is not None else bands_py
if not KEEP_REFERENCES:
    del correct_py, bands_py, fuse_py   # the kernels run instead: free the references' bytecode (as estimation.py)


def reset(m):
    """A new approach: the CUSUM, est 2's learning and the detector report start again."""
    x = m.ext
    x[_X_CUSUM] = 0
    x[_X_FIRED] = 0
    x[_X_A] = -1            # est 2 learns its stiffness only from a touch it saw (not e.g. after `set est 2`)
    x[_X_PST] = 0
