# SPDX-License-Identifier: MIT
"""estimation.py: median-of-3 + IIR, F_i = h(theta) and F_c = F_m - F_i (thesis 3.3, eq. 3.10, 3.13)."""

from softhand_fw.estimation import Estimator, FingerModel, med3

P_VALID = 5  # estimation's _P_VALID slot of FingerModel.par (a const, folded on the board)


def check_med3():
    for a, b, c in ((1, 2, 3), (3, 2, 1), (2, 3, 1), (2, 1, 3), (5, 5, 1), (-4, 9, 0)):
        assert med3(a, b, c) == sorted((a, b, c))[1]


def _settle(e, angle, fm, n=100):
    for _ in range(n):
        e.update(angle, fm)


def check_without_a_model_fc_is_fm():
    m = FingerModel()
    assert not m.par[P_VALID]
    e = Estimator(m)
    _settle(e, 4500, 800)
    assert e.fi_mN == 0 and abs(e.fm_mN - 800) <= 1 and e.fc_mN == e.fm_mN
    assert abs(e.angle_cdeg - 4500) <= 1


def check_one_wild_sample_is_removed():
    e = Estimator(FingerModel())
    _settle(e, 3000, 200)
    e.update(3000, 60000)  # a connector glitch
    assert e.fc_mN < 300, e.fc_mN
    e.update(3000, 200)
    assert e.fc_mN < 300


def check_iir_follows_a_step_within_tens_of_ms():
    e = Estimator(FingerModel())
    _settle(e, 0, 0)
    out = []
    for _ in range(10):  # 50 ms at 200 Hz
        e.update(0, 1000)
        out.append(e.fm_mN)
    assert out[0] < 500  # not a jump (median + alpha 1/4)
    assert out == sorted(out)  # monotone
    assert out[-1] > 900  # ~17 ms time constant


def check_internal_force_model_is_subtracted():
    m = FingerModel()
    fc = {
        "bend": {"r0_ohm": 30000, "r90_ohm": 70000},
        "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
        "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [64000, 64000]},
        "threshold_mN": 300,
    }
    m.apply(fc, 47000)
    assert m.par[P_VALID]
    e = Estimator(m)
    _settle(e, 6000, 3000)  # at the centre, F_i = c0 = 64000 / 64 = 1000 mN
    assert abs(e.fi_mN - 1000) <= 2, e.fi_mN
    assert abs(e.fc_mN - 2000) <= 3, e.fc_mN
    _settle(e, 13000, 3000)  # at centre + half, F_i = c0 + c1 = 2000 mN
    assert abs(e.fi_mN - 2000) <= 2, e.fi_mN


# ---- issue 14: the FSR's creep and unloading hysteresis, inverted before F_i (calibration version 2)
_FC = {
    "bend": {"r0_ohm": 30000, "r90_ohm": 70000},
    "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
    "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [64000, 64000]},
    "threshold_mN": 300,
}


def _est_finger(creep=0.03, hyst=0.1, tau_ms=3000):
    import json

    fc = json.loads(json.dumps(_FC))
    fc["est"] = {
        "creep_q16": int(creep * 65536),
        "hyst_q12": int(hyst * 4096),
        "hyst_tau_ms": tau_ms,
        "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [32000, 32000]},
    }
    return fc


def _plant_reading(history, creep, hyst, tau_s, dt_s=0.005):
    """The datasheet-shaped FSR (the simulator's model, simvm_plant.sense): envelope of the load decaying with
    tau, reading = load + h (env - load), times 1 + creep log10(1 + time under load). Yields (load, reading)."""
    import math

    env = 0.0
    t_load = 0.0
    for load, seconds in history:
        for _ in range(int(seconds / dt_s)):
            env = max(env * math.exp(-dt_s / tau_s), load)
            r = load + hyst * (env - load)
            if load > 0.2:
                t_load += dt_s
                r *= 1.0 + creep * math.log10(1.0 + t_load)
            else:
                t_load = 0.0
            yield load, r


def check_version_1_model_runs_the_thesis_estimate():
    m = FingerModel()
    m.apply(_FC, 47000)
    assert m.x is None and m.ext is None
    e = Estimator(m)
    _settle(e, 6000, 3000)
    assert abs(e.fc_mN - 2000) <= 3, e.fc_mN


def check_identity_coefficients_change_nothing():
    import json

    fc = json.loads(json.dumps(_FC))
    fc["est"] = {"creep_q16": 0, "hyst_q12": 0, "hyst_tau_ms": 3000}
    m = FingerModel()
    m.apply(fc, 47000)
    e = Estimator(m)
    m.x.select(m, 1)
    for _ in range(400):
        e.update(6000, 3000)
        m.x.correct(e, 5, 0, 0)
    assert m.ext[16] == e.fm_mN and abs(e.fc_mN - 2000) <= 3, (m.ext[16], e.fm_mN, e.fc_mN)  # estx.X_FMC


def check_select_swaps_the_internal_force_model():
    m = FingerModel()
    m.apply(_est_finger(), 47000)
    e = Estimator(m)
    assert m.ext[10] == 0  # estx.X_SEL: the thesis F_i in use
    _settle(e, 6000, 3000)
    assert abs(e.fi_mN - 1000) <= 2, e.fi_mN  # thesis F_i: c0 = 1000 mN
    m.x.select(m, 1)
    _settle(e, 6000, 3000)
    assert abs(e.fi_mN - 500) <= 2, e.fi_mN  # the corrected sweep's F_i: c0 = 500 mN
    m.x.select(m, 0)
    _settle(e, 6000, 3000)
    assert abs(e.fi_mN - 1000) <= 2, e.fi_mN


def check_creep_and_hysteresis_are_inverted():
    creep, hyst, tau = 0.03, 0.1, 3.0
    m = FingerModel()
    m.apply(_est_finger(creep, hyst, int(tau * 1000)), 47000)
    m.x.select(m, 1)
    e = Estimator(m)
    hist = ((0.0, 1.0), (4.0, 20.0), (2.0, 4.0))  # rest, 4 N for 20 s, then 2 N (unloading)
    worst_raw = worst_fix = 0.0
    n = 0
    for load, reading in _plant_reading(hist, creep, hyst, tau):
        e.update(6000, int(reading * 1000))
        m.x.correct(e, 5, 0, 0)
        n += 1
        if n * 5 > 3000 and abs(load - 4.0) < 1e-9 or n * 5 > 21500 + 1500:  # settled parts of both holds
            worst_raw = max(worst_raw, abs(e.fm_mN - load * 1000))
            worst_fix = max(worst_fix, abs(m.ext[16] - load * 1000))
    assert worst_raw > 100, worst_raw  # the effect is there ...
    assert worst_fix < 25, (worst_fix, worst_raw)  # ... and removed to within 25 mN
