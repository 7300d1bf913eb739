# SPDX-License-Identifier: MIT
"""Fixed-point accuracy against float64 (tools/bench.py section 3).

For a calibration fitted from a simulated free-space sweep (bench_sim.SimBench.calibrate), the sweep CSV
is re-fitted here with softhand.fit.fit_internal_force (the same deterministic fit `calibrate fit` runs)
to get the float64 polynomial before quantisation. Then, per finger:

- F_i at every centidegree of the calibrated range: the board's softhand_shared.fixedpoint.eval_poly_mN
  (integer Horner on coef_q6, thesis eq. 3.10) against float64 of the unquantised fit (all errors: the q6
  coefficient rounding and the integer arithmetic) and against float64 of the q6 coefficients themselves
  (the arithmetic alone).
- F_c = F_m - F_i (eq. 3.13) from raw counts: every bend count whose angle lies in the calibrated range and
  every FSR count whose force lies in 0..FC_MAX_N, the board's integer path (softhand_shared.sensors, corrected
  eq. 3.2, eq. 3.3, conductance -> F_m) against float64 of the same formulas. e_c = e_m(fsr) - e_i(bend) over
  the full cross product, so its worst case is max(max e_m - min e_i, max e_i - min e_m), exactly.

The integer code is the shared package, identical on CPython and the board's MicroPython (the shared VM
tests check eval_poly_mN's VM/CPython identity), so this runs on CPython.
"""

import numpy as np

from softhand import calibrate, fit as fitlib
from softhand_shared import fixedpoint, sensors

FC_MAX_N = 5.0  # the firmware's contact-force ceiling (config.FORCE_CEILING_MN)


def _r_float(c, re):
    c = np.asarray(c, dtype=float)
    return re * (65535.0 - c) / c  # corrected thesis eq. 3.2


def finger_accuracy(fc, divider_ohm, fitted):
    p = fc["internal"]
    coefs, deg, cen, half = p["coef_q6"], p["degree"], p["center_cdeg"], p["half_cdeg"]
    lo = int(np.floor(fitted.angle_min_deg * 100))
    hi = int(np.ceil(fitted.angle_max_deg * 100))
    cd = np.arange(lo, hi + 1)
    fixed = np.array([fixedpoint.eval_poly_mN(coefs, deg, int(a), cen, half) for a in cd], dtype=float)
    x = np.clip((cd - cen) / half, -1.0, 1.0)
    f64_fit = fitted.candidates[deg - fitlib.DEGREES[0]].predict_n(x) * 1000.0
    f64_q6 = np.polynomial.polynomial.polyval(x, np.array(coefs, dtype=float) / 64.0)
    e_fi = fixed - f64_fit
    # raw-count path
    r0, r90 = fc["bend"]["r0_ohm"], fc["bend"]["r90_ohm"]
    gain, off = fc["fsr"]["mN_per_uS_q8"], fc["fsr"]["offset_uS"]
    bc = np.arange(1, 65535)
    ang_f = (_r_float(bc, divider_ohm) - r0) / (r90 - r0) * 9000.0
    sel = bc[(ang_f >= lo) & (ang_f <= hi)]
    e_i = []
    for c in sel:
        a_fix = sensors.bend_angle_cdeg(int(c), divider_ohm, r0, r90)
        fi_fix = fixedpoint.eval_poly_mN(coefs, deg, a_fix, cen, half)
        a_f = (divider_ohm * (65535.0 - c) / c - r0) / (r90 - r0) * 9000.0
        xf = min(1.0, max(-1.0, (a_f - cen) / half))
        fi_f = float(fitted.candidates[deg - fitlib.DEGREES[0]].predict_n(xf)) * 1000.0
        e_i.append(fi_fix - fi_f)
    e_i = np.array(e_i) if e_i else np.zeros(1)
    fcnt = np.arange(1, 65535)
    g_uS = 1e6 / _r_float(fcnt, divider_ohm)
    fm_f = np.maximum(0.0, (g_uS - off) * gain / 256.0)
    selm = fcnt[fm_f <= FC_MAX_N * 1000.0]
    fm_fix = np.array([sensors.force_mN(int(c), divider_ohm, gain, off) for c in selm], dtype=float)
    e_m = fm_fix - fm_f[fm_f <= FC_MAX_N * 1000.0]
    worst_c = max(e_m.max() - e_i.min(), e_i.max() - e_m.min())
    return {
        "degree": deg,
        "range_deg": (lo / 100.0, hi / 100.0),
        "n_cdeg": len(cd),
        "fi_worst_mN": float(np.abs(e_fi).max()),
        "fi_arith_worst_mN": float(np.abs(fixed - f64_q6).max()),
        "bend_counts": int(len(sel)),
        "fsr_counts": int(len(selm)),
        "fi_counts_worst_mN": float(np.abs(e_i).max()),
        "fm_worst_mN": float(np.abs(e_m).max()),
        "fm_worst_at_mN": float(fm_f[fm_f <= FC_MAX_N * 1000.0][int(np.abs(e_m).argmax())]),
        "fc_worst_mN": float(worst_c),
    }


def calibration_accuracy(cal, sweep_csv):
    """Per finger accuracy dicts for one calibration and the sweep CSV it was fitted from.

    The float64 fits are captured from softhand.calibrate.fit_file itself (wrapping fit_internal_force for
    the duration of the call), so they are exactly the ones the calibration was quantised from; the
    coefficients are checked against the calibration's."""
    captured = []
    orig = fitlib.fit_internal_force

    def capture(*a, **k):
        r = orig(*a, **k)
        captured.append(r)
        return r

    calibrate.fitlib.fit_internal_force = capture
    try:
        summary = calibrate.fit_file(str(sweep_csv))
    finally:
        calibrate.fitlib.fit_internal_force = orig
    out = []
    for i, fc in enumerate(cal["fingers"]):
        fitted = captured[i]
        if list(fitted.coef_q6) != list(fc["internal"]["coef_q6"]):
            raise RuntimeError("re-fit of finger %d does not reproduce the calibration's coefficients" % (i + 1))
        out.append(dict(finger_accuracy(fc, cal["divider_ohm"], fitted), finger=i + 1))
    del summary
    return out
