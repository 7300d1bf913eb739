# SPDX-License-Identifier: MIT
"""Installs a calibration's "est" block for softhand_fw.estx (issue 14): imported by estimation.FingerModel.apply
at boot or `calib commit` and dropped again right after (128 KB heap). Layout of FingerModel.ext: estx.X_*."""
from softhand_shared import fixedpoint

from . import config, estx as X


def apply(m, est):
    """Install a validated "est" block into FingerModel ``m`` (its thesis F_i already in par/coefs_q6)."""
    m.ext = x = config.int_array(X.X_N)
    x[0] = est["creep_q16"]
    x[1] = est["hyst_q12"]
    x[2] = est["hyst_tau_ms"]
    p = m.par
    for i in range(3):
        x[X.X_POLY + i] = p[6 + i]           # estimation._P_DEGREE, _P_CENTER, _P_HALF
    for i in range(fixedpoint.MAX_DEGREE + 1):
        x[X.X_POLY + 3 + i] = m.coefs_q6[i]
    q = est.get("internal")
    if q:
        x[X.X_POLY] = q["degree"]
        x[X.X_POLY + 1] = q["center_cdeg"]
        x[X.X_POLY + 2] = q["half_cdeg"]
        c = q["coef_q6"]
        for i in range(fixedpoint.MAX_DEGREE + 1):
            x[X.X_POLY + 3 + i] = c[i] if i < len(c) else 0
    e = est.get("band_cdeg", ())
    t = est.get("band_mN", ())
    for i in range(len(t)):
        x[X.X_EDGES + i] = e[i] if i < len(e) else 0x3FFFFFFF
        x[X.X_TH + i] = t[i]
    x[X.X_NBANDS] = len(t)
    if not t:                                 # no bands: det 1 uses the finger's single threshold
        x[X.X_TH] = m.threshold_mN
        x[X.X_NBANDS] = 1
    x[X.X_CUSUM_K] = est.get("cusum_k_mN", 0)
    x[X.X_CUSUM_H] = est.get("cusum_h_mNs", 1 << 20)   # none given: a level the capped sum never reaches
