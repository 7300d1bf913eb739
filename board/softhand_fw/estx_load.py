# SPDX-License-Identifier: MIT
"""Installs a calibration's "est" block for softhand_fw.estx (issue 14): imported by estimation.FingerModel.apply
at boot or `calib commit` and dropped again right after (128 KB heap). Layout of FingerModel.ext: X_* here
(public, for tests and tools: this module is not resident), estx._X_* the same numbers (private in the
resident module: no global per name), proved equal by tests/board/vm/check_estx_load.py."""
from softhand_shared import const, fixedpoint

from . import config

X_FCQ = const(9)
X_SEL = const(10)
X_NBANDS = const(11)
X_CUSUM_K = const(12)
X_CUSUM_H = const(13)
X_CUSUM = const(14)
X_FIRED = const(15)
X_FMC = const(16)
X_POLY = const(17)
X_EDGES = const(31)
X_TH = const(39)
X_FSTEP = const(47)
X_FN = const(48)
X_FREE = const(49)
X_DLQ = const(57)
X_PST = const(58)
X_DLC = const(59)
X_FCC = const(60)
X_A = const(61)
X_NH = const(62)
X_CQ = const(63)
X_N = const(64)


def apply(m, est):
    """Install a validated "est" block into FingerModel ``m`` (its thesis F_i already in par/coefs_q6)."""
    m.ext = x = config.int_array(X_N)
    x[0] = est["creep_q16"]
    x[1] = est["hyst_q12"]
    x[2] = est["hyst_tau_ms"]
    p = m.par
    for i in range(3):
        x[X_POLY + i] = p[6 + i]           # estimation._P_DEGREE, _P_CENTER, _P_HALF
    for i in range(fixedpoint.MAX_DEGREE + 1):
        x[X_POLY + 3 + i] = m.coefs_q6[i]
    q = est.get("internal")
    if q:
        x[X_POLY] = q["degree"]
        x[X_POLY + 1] = q["center_cdeg"]
        x[X_POLY + 2] = q["half_cdeg"]
        c = q["coef_q6"]
        for i in range(fixedpoint.MAX_DEGREE + 1):
            x[X_POLY + 3 + i] = c[i] if i < len(c) else 0
    e = est.get("band_cdeg", ())
    t = est.get("band_mN", ())
    for i in range(len(t)):
        x[X_EDGES + i] = e[i] if i < len(e) else 0x3FFFFFFF
        x[X_TH + i] = t[i]
    x[X_NBANDS] = len(t)
    if not t:                                 # no bands: det 1 uses the finger's single threshold
        x[X_TH] = m.threshold_mN
        x[X_NBANDS] = 1
    x[X_CUSUM_K] = est.get("cusum_k_mN", 0)
    x[X_CUSUM_H] = est.get("cusum_h_mNs", 1 << 20)   # none given: a level the capped sum never reaches
    x[X_A] = -1                                       # est 2: no touch seen yet
    fa = est.get("free_cdeg", ())
    if len(fa) >= 2:                              # est 2's free-space angle table (none: est 2 = est 1)
        x[X_FSTEP] = est["free_step_Pa"]
        x[X_FN] = len(fa)
        for i in range(len(fa)):
            x[X_FREE + i] = fa[i]
