# SPDX-License-Identifier: MIT
"""softhand.fit's FSR history (issue 14): the timed-hold fit recovers gain, creep and hysteresis from data made
by the simulator's FSR model (datasheet shapes), the sweep correction is the board's own integer code, and the
per-band thresholds follow the residuals. Budget: a few seconds."""

import math
import random

import numpy as np
import pytest

from softhand import fit
from softhand_shared import calib, fsrmodel

pytestmark = pytest.mark.timeout(60)


def _hold(
    creep, hyst, tau, gain_us_per_n=80.0, noise_n=0.0, seed=1, dt=0.02, w1=1.06, w2=4.24, phases=(1.0, 20.0, 8.0)
):
    """(t_s, load_n, G_uS) of the capture's history w1 -> w2 -> w1, through the simulator's FSR shape
    (simvm_plant.sense: envelope with memory tau, reading = load + h (env - load), creep 1 + c log10(1 + t))."""
    rng = random.Random(seed)
    rows, t, env, noise = [], 0.0, 0.0, 0.0
    sub = 0.005
    nxt = 0.0
    for load, dur in zip((w1, w2, w1), phases):
        end = t + dur
        while t < end - 1e-9:
            t += sub
            env = max(env * math.exp(-sub / tau), load)
            r = (load + hyst * (env - load)) * (1.0 + creep * math.log10(1.0 + t))
            en = math.exp(-sub / 0.02)
            noise = noise * en + math.sqrt(1.0 - en * en) * rng.gauss(0.0, 1.0)
            if t >= nxt:
                rows.append((t, load, gain_us_per_n * (r + noise_n * noise)))
                nxt = t + dt
    return [np.array(c) for c in zip(*rows)]


def test_noise_free_history_is_recovered():
    t, w, g = _hold(0.02, 0.12, 3.0)
    h = fit.fit_fsr_history(t, w, g, 0.0)
    print(h)
    assert h["uS_per_N"] == pytest.approx(80.0, rel=2e-3)
    assert h["creep_per_decade"] == pytest.approx(0.02, abs=1e-3)
    assert h["hyst"] == pytest.approx(0.12, abs=0.01)
    assert h["tau_s"] == 3.0
    est = fit.est_section(h)
    assert est == {
        "creep_q16": round(h["creep_per_decade"] * 65536),
        "hyst_q12": round(h["hyst"] * 4096),
        "hyst_tau_ms": 3000,
    }


def test_noisy_history_predicts_the_held_reading():
    """With the FSR's noise (0.15 N, 20 ms) what matters is the reading predicted ~15 s under load (a held
    grasp): within 1 % on every seed, where the thesis's gain-only line (no creep) is off by the creep."""
    worst = 0.0
    for seed in range(6):
        creep = random.Random(seed).uniform(0.009, 0.03)
        t, w, g = _hold(creep, 0.11, 3.0, noise_n=0.15, seed=seed)
        h = fit.fit_fsr_history(t, w, g, 0.0)
        pred = h["uS_per_N"] * (1.0 + h["creep_per_decade"] * math.log10(1.0 + 15.0))
        true = 80.0 * (1.0 + creep * math.log10(16.0))
        worst = max(worst, abs(pred / true - 1.0))
    print("worst relative error of the predicted held reading: %.4f" % worst)
    assert worst < 0.01


def test_rising_conductance_required():
    t, w, g = _hold(0.0, 0.0, 3.0)
    with pytest.raises(fit.FitError, match="did not rise"):
        fit.fit_fsr_history(t, w, -g, 0.0)


def test_correct_fm_is_the_board_code_and_removes_the_history():
    creep, hyst, tau = 0.03, 0.1, 3.0
    t, w, g = _hold(creep, hyst, tau, dt=0.01)
    est = {"creep_q16": round(creep * 65536), "hyst_q12": round(hyst * 4096), "hyst_tau_ms": 3000}
    fm = g / 80.0
    got = fit.correct_fm(t * 1000.0, fm, est)
    # the same integer function by hand
    from array import array

    st = array("i", [est["creep_q16"], est["hyst_q12"], est["hyst_tau_ms"]] + [0] * (fsrmodel.N - 3))
    last = None
    for i in range(len(t)):
        dt = 5 if last is None else int(min(50, max(1, round(t[i] * 1000.0 - last))))
        last = t[i] * 1000.0
        assert got[i] * 1000.0 == fsrmodel.fsr_correct(st, int(round(fm[i] * 1000.0)), dt)
    settled = (t > 3.0) & (np.abs(w - 4.24) < 1e-9) | (t > 25.0)
    assert np.max(np.abs(fm[settled] - w[settled])) > 0.1  # the history is there ...
    assert np.max(np.abs(got[settled] - w[settled])) < 0.02  # ... and removed


def test_band_thresholds_follow_the_residuals():
    rng = np.random.default_rng(3)
    a = np.concatenate([np.linspace(0, 130, 2000), np.linspace(130, 0, 2000)])
    sigma = np.where(a < 60, 0.03, 0.12)  # quiet small bends, noisy near closure
    y = 1.5 * (a / 120.0) ** 2 + rng.normal(0.0, 1.0, a.size) * sigma
    ff = fit.fit_internal_force(a, y)
    edges, th = fit.band_thresholds(ff, a)
    assert edges == [2000, 4000, 6000, 8000, 10000] and len(th) == 6
    floor = round(fit.BAND_MARGIN * fit.THRESHOLD_FLOOR_N * 1000)
    assert th[0] == th[1] == floor  # the floor where the sensor is quiet
    assert all(t > 1.3 * 400 for t in th[3:]), th  # ~4 sigma where it is not
    k, h = fit.cusum_constants(ff)
    assert k == round(fit.CUSUM_K_FRACTION * fit.BAND_MARGIN * ff.threshold_n * 1000) and h == round(k * fit.CUSUM_H_S)
    est = {
        "creep_q16": 0,
        "hyst_q12": 0,
        "hyst_tau_ms": 1000,
        "band_cdeg": edges,
        "band_mN": th,
        "cusum_k_mN": k,
        "cusum_h_mNs": h,
    }
    obj = calib.example_calibration()
    obj["fingers"][0]["est"] = est
    assert calib.validate(calib.seal(obj)) is None


def test_free_angle_table_from_a_sweep():
    # est 2's table: the median angle at 0, step, 2 step, ... Pa of a sweep up and down with the finger lagging
    # its free angle (angle = 2.5 deg per kPa above 6 kPa): the lags of the two ramps cancel; no pressure: None
    rng = np.random.default_rng(2)
    p = np.concatenate([np.linspace(0, 60000, 3000), np.linspace(60000, 0, 3000)])
    free = np.maximum(0.0, (p - 6000.0) * 2.5e-3)
    lag = np.concatenate([-np.ones(3000), np.ones(3000)]) * 1.5
    a = np.maximum(0.0, free + lag * (free > 0)) + rng.normal(0.0, 0.3, p.size)
    step, tab = fit.free_angle_table(p + rng.normal(0.0, 600.0, p.size), a)
    assert step == 9000 and len(tab) == fit.FREE_KNOTS
    want = [max(0.0, (k * step - 6000.0) * 0.25) for k in range(fit.FREE_KNOTS)]
    assert all(abs(t - w) < 120 for t, w in zip(tab[1:], want[1:])), (tab, want)
    assert fit.free_angle_table(np.full(p.size, -(10.0**6)), a) is None  # press_raw -1: no sensor
    est = {"creep_q16": 0, "hyst_q12": 0, "hyst_tau_ms": 1000, "free_step_Pa": step, "free_cdeg": tab}
    obj = calib.example_calibration()
    obj["fingers"][0]["est"] = est
    assert calib.validate(calib.seal(obj)) is None
