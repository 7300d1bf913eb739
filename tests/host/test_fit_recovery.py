# SPDX-License-Identifier: MIT
"""softhand.fit on data generated from known curves (thesis 3.3.2 / 5.3): recovery, BIC, plausibility, fixed point.

The sweeps imitate the thesis's calibration (4.3): angle going 0 -> 130 deg and back, repeated, with the
FSR noise the thesis measured (about 0.15 N std, plant-parameters.md). Budget: a few seconds.
"""

import math
import zlib

import numpy as np
import pytest

from softhand import fit
from softhand_shared import fixedpoint

NOISE_N = 0.15


def sweep_angles(amax=130.0, n=3600, cycles=2):
    """Angles (deg) of `cycles` up/down sweeps 0..amax, slow at the turning points like a ramped finger."""
    t = np.linspace(0.0, 2.0 * cycles, n)
    return amax * (0.5 - 0.5 * np.cos(np.pi * t))


# Internal-force shapes (N vs deg): monotone rising as the thesis's Figure 3.5 / 5.9, but different per finger.
CURVES = {
    "quadratic": (lambda a: 2.0e-4 * a**2, 2),
    "cubic": (lambda a: 1.0e-6 * a**3 + 0.01 * a, 3),
    "exponential": (lambda a: 0.2 * (np.exp(a / 50.0) - 1.0), None),
    "saturating": (lambda a: 4.0 * (1.0 - np.exp(-a / 40.0)), None),
    "tanh_plus_linear": (lambda a: 2.0 * np.tanh(a / 30.0) + 0.01 * a, None),
    "sigmoid": (lambda a: 3.0 / (1.0 + np.exp(-(a - 70.0) / 15.0)), None),
}


# Rising everywhere (derivative > 0), but with a bump that tempts high degrees: BIC's favourite, degree 10,
# turns down right after the measured range, like the thesis's degree 5 "after 120 degrees" (5.3).
def bump_curve(a):
    return 0.02 * a + 0.5 * np.exp(-(((a - 60.0) / 10.0) ** 2))


def noisy(curve, seed, amax=130.0):
    a = sweep_angles(amax)
    rng = np.random.default_rng(seed)
    return a, curve(a) + rng.normal(0.0, NOISE_N, a.size)


@pytest.mark.parametrize("name", sorted(CURVES))
def test_recovers_known_curve_within_noise(name):
    curve, true_degree = CURVES[name]
    a, y = noisy(curve, seed=zlib.crc32(name.encode()) % 1000)
    r = fit.fit_internal_force(a, y)
    assert len(r.candidates) == 10 and [c.degree for c in r.candidates] == list(range(1, 11))
    assert r.picked.plausible and r.degree not in r.rejected
    g = np.linspace(0.0, 130.0, 521)
    err_in = np.abs(r.predict_n(g) - curve(g))
    # predictions agree with the generating curve within the noise over the measured range
    assert err_in.max() < NOISE_N, (name, r.degree, err_in.max())
    # and stay close in the margin the board still evaluates (extrapolation: looser)
    lo, hi = (r.center_cdeg - r.half_cdeg) / 100.0, (r.center_cdeg + r.half_cdeg) / 100.0
    assert lo < 0.0 and hi > 130.0
    gm = np.linspace(130.0, hi, 50)
    assert np.abs(r.predict_n(gm) - curve(gm)).max() < 2 * NOISE_N
    if true_degree is not None:
        # a polynomial truth: BIC (eq. 3.12) finds its degree, give or take the noise's whim
        assert true_degree <= r.degree <= true_degree + 2
    # R^2 as the thesis reports it (0.976..0.995 there): high, and not a perfect (overfit) 1
    assert 0.9 < r.r2 < 0.999
    assert r.residual_min_n < 0 < r.residual_max_n


def test_bic_table_matches_eq_3_12_with_an_independent_solver():
    a, y = noisy(CURVES["cubic"][0], seed=7)
    r = fit.fit_internal_force(a, y)
    n = a.size
    assert r.n == n
    for c in r.candidates[:6]:  # np.polyfit on raw degrees is well conditioned enough up to here
        p = np.polyfit(a, y, c.degree)
        rss = float(np.sum((y - np.polyval(p, a)) ** 2))
        bic = n * math.log(rss / n) + (c.degree + 1) * math.log(n)
        assert c.rss == pytest.approx(rss, rel=1e-6)
        assert c.bic == pytest.approx(bic, abs=1e-3)
    # more parameters never fit worse: RSS falls (weakly) with degree
    rss = [c.rss for c in r.candidates]
    assert all(rss[i + 1] <= rss[i] * (1 + 1e-9) for i in range(9))
    assert r.bic_degree == min(r.candidates, key=lambda c: c.bic).degree


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lowest_bic_degree_that_turns_down_beyond_the_data_is_rejected(seed):
    a, y = noisy(bump_curve, seed)
    r = fit.fit_internal_force(a, y)
    bad = r.candidates[r.bic_degree - 1]
    # the premise: the lowest-BIC fit really misbehaves just above 130 deg against the (rising) truth
    hi = (r.center_cdeg + r.half_cdeg) / 100.0
    gm = np.linspace(130.0, hi, 60)
    bad_pred = r.predict_n(gm, degree=r.bic_degree)
    assert bad_pred.min() < bump_curve(130.0) - 0.5
    # ... so it is refused automatically, with the reason, and a lower-BIC-rank plausible degree is picked
    assert not bad.plausible and r.bic_degree in r.rejected
    assert "turns down" in r.rejected[r.bic_degree] and "130 deg" in r.rejected[r.bic_degree]
    assert r.degree != r.bic_degree
    ok_bics = [c.bic for c in r.candidates if c.plausible]
    assert r.picked.bic == min(ok_bics)
    pick_pred = r.predict_n(gm)
    assert np.abs(pick_pred - bump_curve(gm)).max() < 0.4
    assert r.to_dict()["rejected"][str(r.bic_degree)] == r.rejected[r.bic_degree]


def test_wild_candidates_are_rejected_with_reasons():
    # a rise then a genuine plateau: high degrees overshoot; every rejection says why
    a, y = noisy(CURVES["sigmoid"][0], seed=5, amax=120.0)
    r = fit.fit_internal_force(a, y)
    for d, why in r.rejected.items():
        assert isinstance(why, str) and len(why) > 10


def test_rejects_a_wiggle_the_data_does_not_show():
    # direct check of the inside-range rule on a constructed candidate: a fit that rises, falls and rises
    a, y = noisy(CURVES["quadratic"][0], seed=3)
    r = fit.fit_internal_force(a, y)
    assert fit.count_reversals(r.predict_n(np.linspace(0, 130, 400)), r.tolerance_n) == 0
    wiggle = np.linspace(0, 130, 400)
    vals = 2.0e-4 * wiggle**2 + 1.5 * np.sin(wiggle / 8.0)
    assert fit.count_reversals(vals, r.tolerance_n) >= 2


def test_count_reversals_ignores_noise_and_counts_turns():
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1, 500)
    assert fit.count_reversals(x + rng.normal(0, 0.01, x.size), 0.05) == 0
    assert fit.count_reversals(np.sin(np.pi * x), 0.1) == 1  # up then down
    assert fit.count_reversals(np.sin(2 * np.pi * x), 0.1) == 2  # up, down, up
    assert fit.count_reversals(np.sin(4 * np.pi * x), 0.1) == 4
    assert fit.count_reversals(0.05 * np.sin(4 * np.pi * x), 0.1) == 0  # smaller than the tolerance
    assert fit.count_reversals([], 0.1) == 0


def test_threshold_rule_from_residuals():
    a, y = noisy(CURVES["exponential"][0], seed=11)
    r = fit.fit_internal_force(a, y)
    res = y - r.predict_n(a)
    # max(0.3 N, 4 sigma, 99.5th percentile of |r|), rounded up to 10 mN
    assert r.threshold_n >= 0.3 and r.threshold_n >= 4 * 0.9 * NOISE_N
    assert np.mean(np.abs(res) > r.threshold_n) <= 0.005
    assert abs(r.threshold_n * 100 - round(r.threshold_n * 100)) < 1e-9
    assert r.threshold_mN() == round(r.threshold_n * 1000)
    # quiet data: the 0.3 N floor (FSR turn-on) applies
    a2 = sweep_angles()
    y2 = 0.01 * a2 + np.random.default_rng(1).normal(0, 0.02, a2.size)
    assert fit.fit_internal_force(a2, y2).threshold_n == pytest.approx(0.3)


def test_quantisation_error_reported_and_checked_against_the_board_evaluator():
    a, y = noisy(CURVES["saturating"][0], seed=4)
    r = fit.fit_internal_force(a, y)
    assert 0 < r.max_quantization_error_n <= 0.001
    it = r.internal_section()
    assert it["coef_q6"] == r.coef_q6 and len(r.coef_q6) == r.degree + 1
    assert all(type(c) is int for c in r.coef_q6)
    assert fixedpoint.poly_range_ok(r.coef_q6, r.degree)
    # independent spot check over the domain and beyond it (the board clamps: edge value held)
    rng = np.random.default_rng(0)
    lo, hi = r.center_cdeg - r.half_cdeg, r.center_cdeg + r.half_cdeg
    worst = 0.0
    for acd in list(rng.integers(lo, hi + 1, 300)) + [lo, hi]:
        board = fixedpoint.eval_poly_mN(r.coef_q6, r.degree, int(acd), r.center_cdeg, r.half_cdeg)
        worst = max(worst, abs(board - 1000.0 * float(r.predict_n(acd / 100.0))))
    assert worst <= 1000.0 * r.max_quantization_error_n + 1e-9
    beyond = fixedpoint.eval_poly_mN(r.coef_q6, r.degree, hi + 5000, r.center_cdeg, r.half_cdeg)
    assert beyond == fixedpoint.eval_poly_mN(r.coef_q6, r.degree, hi, r.center_cdeg, r.half_cdeg)


def test_domain_covers_the_data_with_margins():
    c, h = fit.choose_domain(0.0, 130.0)
    assert c - h <= -200 and c + h >= 13500
    assert c - h >= -300 and c + h <= 13800  # short margins: "just beyond" the data
    c, h = fit.choose_domain(20.0, 40.0)
    assert c - h <= 1800 and c + h >= 4500


@pytest.mark.parametrize(
    "angles,forces,msg",
    [
        (np.linspace(0, 90, 20), np.zeros(20), "samples"),
        (np.linspace(0, 5, 500), np.zeros(500), "bent only"),
        (np.r_[np.linspace(0, 90, 499), np.nan], np.zeros(500), "non-finite"),
        (np.linspace(0, 90, 500), np.zeros(499), "different lengths"),
    ],
)
def test_bad_input_raises_fit_error(angles, forces, msg):
    with pytest.raises(fit.FitError, match=msg):
        fit.fit_internal_force(angles, forces)


def test_degrees_argument_limits_candidates():
    a, y = noisy(CURVES["cubic"][0], seed=2)
    r = fit.fit_internal_force(a, y, degrees=range(1, 5))
    assert [c.degree for c in r.candidates] == [1, 2, 3, 4]
    with pytest.raises(fit.FitError):
        fit.fit_internal_force(a, y, degrees=[11])


def vented_sweep(curve, seed=0, cycles=3, amax=120.0):
    """Like the firmware's sweep: a slow ramp up (8 s), then venting collapses the finger in ~0.3 s, then a
    rest. During the collapse the FSR's reading leads the angle (here: the force of 60 ms later)."""
    rng = np.random.default_rng(seed)
    t, a = [], []
    t0 = 0.0
    for _ in range(cycles):
        tu = np.arange(0.0, 8.0, 0.01)
        t += list(t0 + tu)
        a += list(amax * (tu / 8.0) ** 1.3)
        td = np.arange(0.0, 2.0, 0.01)
        t += list(t0 + 8.0 + td)
        a += list(amax * np.exp(-td / 0.08))
        t0 += 10.0
    t, a = np.array(t), np.array(a)
    falling = np.r_[np.diff(a) < 0, False]
    seen = np.where(falling, np.interp(t + 0.06, t, a), a)  # what the FSR "sees"
    y = curve(seen) + rng.normal(0, NOISE_N, a.size)
    return t * 1000.0, a, y


def test_quasi_static_mask_drops_the_vent_collapse_only():
    t_ms, a, y = vented_sweep(CURVES["exponential"][0])
    keep, limit = fit.quasi_static_mask(t_ms, a)
    assert limit >= 40.0
    v = np.abs(np.gradient(a, t_ms / 1000.0))
    assert np.mean(keep[v < 0.5 * limit]) > 0.99  # the slow samples are kept (but the edge of a collapse) ...
    assert not np.any(keep[v > 2 * limit])  # ... every fast one dropped
    assert 0.01 < np.mean(~keep) < 0.1  # the collapse is a small part of a sweep
    assert fit.quasi_static_mask([0, 10], [0, 1])[0].all()  # too short to judge: keep all


def test_vent_collapse_would_bias_the_fit_and_the_mask_prevents_it():
    curve = CURVES["exponential"][0]
    t_ms, a, y = vented_sweep(curve)
    g = np.linspace(0, 120, 241)
    raw = fit.fit_internal_force(a, y)
    keep, _ = fit.quasi_static_mask(t_ms, a)
    clean = fit.fit_internal_force(a[keep], y[keep])
    assert np.abs(clean.predict_n(g) - curve(g)).max() < NOISE_N
    assert clean.residual_min_n > -5 * NOISE_N  # no collapse outliers left
    assert raw.residual_min_n < clean.residual_min_n - 0.3  # the premise: they were there


def test_threshold_follows_the_noisiest_bend_band():
    """FSR noise grows with its reading (thesis 5.1.3: ~15 % of the load), so in free space it grows with the
    bend. The threshold must clear the noise where the finger is most bent, not the all-sample sigma that
    the quiet small-bend samples dominate: here sigma rises from 0.02 N at 0 deg to 0.12 N at 130 deg."""
    a = sweep_angles()
    sig = 0.02 + 0.10 * a / 130.0
    rng = np.random.default_rng(5)
    y = CURVES["exponential"][0](a) + rng.normal(0.0, 1.0, a.size) * sig
    r = fit.fit_internal_force(a, y)
    res = y - r.predict_n(a)
    top = a > 113.75  # the top eighth of the angle range
    glob = fit._robust_sigma(res)
    print(
        "\nall-sample robust sigma %.3f N (4 sigma %.2f N); top-band sigma %.3f N; threshold %.2f N"
        % (glob, 4 * glob, fit._robust_sigma(res[top]), r.threshold_n)
    )
    assert 4 * glob < 0.9 * r.threshold_n  # the old rule would have sat lower ...
    assert r.threshold_n >= 4 * 0.9 * 0.11  # ... this one clears ~4 sigma of the top band
    assert np.mean(res[top] > r.threshold_n) < 0.001
    assert r.threshold_n < 0.7  # and not more than that
