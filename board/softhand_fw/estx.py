# SPDX-License-Identifier: MIT
"""Issue 14, loaded only with a calibration that has the "est" block (estimation.FingerModel.apply).

- ``correct``: the FSR's creep and unloading hysteresis removed from the filtered F_m
  (softhand_shared.fsrmodel.fsr_correct) before F_i is subtracted (thesis eq. 3.13), F_i being the one fitted
  on the equally corrected calibration sweep; while the finger HOLDS (status HOLDING: at its target for
  a while) F_c through one more first-order low-pass (alpha 1/8 per step, ~37 ms at 200 Hz): the FSR's
  noise (~0.15 N, correlated over ~20 ms) would otherwise put ~0.14 N rms on the held estimate. Not while
  the force moves: in the loop its lag let a stiff rig's PI overshoot a 4 N target into the 5 N ceiling.
  Param est (1; 0 = the thesis's F_m - F_i).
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
_X_N = const(47)
_P_DEGREE = const(6)    # estimation._P_DEGREE .. _P_HALF
_HOLD_SHIFT = const(3)  # HOLDING: F_c low-pass alpha 1/8 per step (~37 ms at 200 Hz)
_CUSUM_CAP = const(1 << 28)  # mN ms


def select(m, est):
    """Put the thesis (est 0) or the corrected (est 1) F_i where the step's kernel reads it (a swap)."""
    x = m.ext
    if x[_X_SEL] == est:
        return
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


def correct_py(e, dt_ms, hold):
    """After Estimator.update(): F_m corrected (ext[_X_FMC]), F_c = corrected F_m - F_i, low-passed if ``hold``.
    The reference: ``correct`` is softhand_fw._native_est.correct, its machine-code twin, where the port has
    viper, else this."""
    x = e.model.ext
    fmc = fsrmodel.fsr_correct(x, e.fm_mN, dt_ms)
    x[_X_FMC] = fmc
    fc = fmc - e.fi_mN
    if hold:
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
    del correct_py, bands_py   # the kernels run instead: free the references' bytecode (as estimation.py)


def reset(m):
    """A new approach: the CUSUM and the detector report start again."""
    x = m.ext
    x[_X_CUSUM] = 0
    x[_X_FIRED] = 0
