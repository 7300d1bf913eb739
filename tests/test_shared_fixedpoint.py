# SPDX-License-Identifier: MIT
"""softhand_shared.fixedpoint on CPython: accuracy of the integer F_i polynomial, the +-2**30 range proof,
integer helpers. (The same code under heap_lock on the MicroPython VM: test_shared_vm.py.)"""

import random
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.polynomial import Polynomial

from softhand_shared import calib, fixedpoint as fp

LIMIT = fp.SMALL_INT_LIMIT


# ------------------------------------------------------------------------------------ integer helpers
def _round_half_away(fr):
    q = abs(fr)
    n = int(q)  # floor of a non-negative Fraction
    if q - n >= Fraction(1, 2):
        n += 1
    return n if fr >= 0 else -n


@settings(max_examples=600, deadline=None, database=None)
@given(st.integers(-(1 << 30) + 1, (1 << 30) - 1), st.integers(-(1 << 30) + 1, (1 << 30) - 1).filter(bool))
def test_div_round_is_round_half_away(a, b):
    assert fp.div_round(a, b) == _round_half_away(Fraction(a, b))


def test_div_round_ties_and_zero():
    assert [fp.div_round(a, 2) for a in (-3, -1, 1, 3)] == [-2, -1, 1, 2]
    assert fp.div_round(5, -2) == -3 and fp.div_round(-5, -2) == 3
    with pytest.raises(ZeroDivisionError):
        fp.div_round(1, 0)


def test_clamp():
    assert [fp.clamp(v, -5, 7) for v in (-9, -5, 0, 7, 8)] == [-5, -5, 0, 7, 7]


def test_angle_to_x_q14():
    c, h = 6000, 7000
    assert fp.angle_to_x_q14(c, c, h) == 0
    assert fp.angle_to_x_q14(c + h, c, h) == 1 << 14 and fp.angle_to_x_q14(c - h, c, h) == -(1 << 14)
    assert fp.angle_to_x_q14(1 << 29, c, h) == 1 << 14 and fp.angle_to_x_q14(-(1 << 29), c, h) == -(1 << 14)
    prev = None
    for a in range(c - h - 50, c + h + 50, 3):
        x = fp.angle_to_x_q14(a, c, h)
        want = _round_half_away(Fraction(max(-h, min(h, a - c)) << 14, h))
        assert x == want
        assert prev is None or x >= prev
        prev = x


# ------------------------------------------------------------------------------------- accuracy
def _exact_q6(q, d, half):
    """Exact rational value (in q6) of sum q_k (d/half)^k."""
    return sum(Fraction(c) * Fraction(d, half) ** k for k, c in enumerate(q))


def _smooth_curves(rng, n):
    """Realistic internal-force curves F(x) on [-1, 1] in mN, 0..10 N: thesis-like rising curves (F_i grows
    non-linearly with the bend angle, thesis 5.3) and random smooth shapes (sums of sigmoids and a slow sine),
    with FSR noise of 0.15 N std (thesis 5.1.3)."""
    t = np.linspace(-1.0, 1.0, 300)
    for i in range(n):
        if i % 2 == 0:
            y = (t + 1.0) ** rng.uniform(1.2, 3.0)
        else:
            y = np.zeros_like(t)
            for _ in range(3):
                y += rng.uniform(-1, 1) * np.tanh(rng.uniform(1, 4) * (t - rng.uniform(-1, 1)))
            y += 0.3 * np.sin(rng.uniform(0.5, 3) * np.pi * t + rng.uniform(0, 6))
        y = (y - y.min()) / (np.ptp(y) + 1e-12) * rng.uniform(1000.0, 10000.0)
        yield t, y + rng.normal(0.0, 150.0, t.size)


def test_eval_matches_float64_within_1mN_all_degrees(capsys):
    """Fixed point vs float64 of the same quantised polynomial at the exact x, every degree 1..10."""
    rng = np.random.default_rng(2019)
    worst = {}
    for t, y in _smooth_curves(rng, 16):
        center = int(rng.integers(-2000, 9000))
        half = int(rng.integers(1500, calib.HALF_CDEG_MAX + 1))
        angles = np.arange(center - half - 300, center + half + 301, 11)
        x = np.clip((angles - center) / half, -1.0, 1.0)
        for deg in range(1, fp.MAX_DEGREE + 1):
            q = fp.quantize_coefs(Polynomial.fit(t, y, deg, domain=[-1, 1]).convert().coef)
            assert fp.poly_range_ok(q, deg), (deg, q)
            ref = np.polynomial.polynomial.polyval(x, np.array(q, float) / 64.0)
            got = np.array([fp.eval_poly_mN(q, deg, int(a), center, half) for a in angles], float)
            worst[deg] = max(worst.get(deg, 0.0), float(np.max(np.abs(got - ref))))
    with capsys.disabled():
        print(
            "\nworst |eval_poly_mN - float64| in mN by degree:",
            " ".join("%d:%.3f" % (d, worst[d]) for d in sorted(worst)),
        )
    assert max(worst.values()) <= 1.0
    # the bound the docstring states: 0.5 (final rounding) + degree/128 (Horner rounding)
    for d, e in worst.items():
        assert e <= 0.5 + d / 128.0 + 1e-6


@settings(max_examples=300, deadline=None, database=None)
@given(
    st.integers(1, fp.MAX_DEGREE).flatmap(
        lambda deg: st.tuples(
            st.just(deg), st.lists(st.integers(-(1 << 24), 1 << 24), min_size=deg + 1, max_size=deg + 1)
        )
    ),
    st.integers(calib.HALF_CDEG_MIN, calib.HALF_CDEG_MAX),
    st.integers(-20000, 20000),
    st.integers(-40000, 60000),
)
def test_eval_exact_rational_bound(dq, half, center, angle):
    """Against the exact rational value (no float at all): error <= 0.5 + degree/128 mN, any coefficients."""
    deg, q = dq
    d = max(-half, min(half, angle - center))
    exact = _exact_q6(q, d, half) / 64
    got = fp.eval_poly_mN(q, deg, angle, center, half)
    assert abs(got - exact) <= Fraction(1, 2) + Fraction(deg, 128)


def test_eval_holds_edge_value_outside_domain():
    q = fp.quantize_coefs([1000, 2000, -300, 50])
    c, h = 5000, 6000
    top, bot = fp.eval_poly_mN(q, 3, c + h, c, h), fp.eval_poly_mN(q, 3, c - h, c, h)
    for a in (c + h + 1, c + 3 * h, 1 << 29, (1 << 30) - 1):
        assert fp.eval_poly_mN(q, 3, a, c, h) == top
    for a in (c - h - 1, -(1 << 29), -(1 << 30) + 1):
        assert fp.eval_poly_mN(q, 3, a, c, h) == bot
    assert top == round(1000 + 2000 - 300 + 50) and bot == round(1000 - 2000 - 300 - 50)


def test_eval_accepts_array_and_longer_buffer():
    from array import array

    q = fp.quantize_coefs([700, -400, 90])
    buf = array("i", q + [12345] * (fp.MAX_DEGREE + 1 - len(q)))  # firmware keeps an 11-slot array
    for a in range(-5000, 12000, 97):
        assert fp.eval_poly_mN(buf, 2, a, 3000, 8000) == fp.eval_poly_mN(q, 2, a, 3000, 8000)


def test_quantize_coefs():
    assert fp.quantize_coefs([1.0, -2.5, 1000.0078125]) == [64, -160, 64000 + 0]
    assert fp.quantize_coefs(np.array([0.0078125 * 3])) == [2]  # 1.5 q6 -> round half to even
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="not finite"):
            fp.quantize_coefs([1.0, bad])


# ----------------------------------------------------------------------------- small-int range proof
class _Tracked(int):
    """An int whose arithmetic records the largest |result|: runs the REAL eval_poly_mN instrumented."""

    peak = 0


def _tracked_op(name):
    op = getattr(int, name)

    def f(a, *b):
        r = op(int(a), *[int(v) for v in b])
        if r is NotImplemented:
            return r
        _Tracked.peak = max(_Tracked.peak, abs(r))
        return _Tracked(r)

    return f


for _n in (
    "__add__",
    "__radd__",
    "__sub__",
    "__rsub__",
    "__mul__",
    "__rmul__",
    "__floordiv__",
    "__rfloordiv__",
    "__mod__",
    "__rshift__",
    "__lshift__",
    "__and__",
    "__neg__",
    "__abs__",
):
    setattr(_Tracked, _n, _tracked_op(_n))


def _peak_numpy(q, half, center=0):
    """Vectorised mirror of eval_poly_mN over EVERY integer angle of [center-half-2, center+half+2]:
    returns (results, max |intermediate|). int64 so nothing wraps (|values| < 2**62)."""
    angles = np.arange(center - half - 2, center + half + 3, dtype=np.int64)
    peak = max(abs(center + half), abs(center - half))
    d = np.clip(angles - center, -half, half)
    peak = max(peak, int(np.abs(angles - center).max()))
    hh = half >> 1
    acc = np.full(d.shape, q[-1], dtype=np.int64)

    def tr(v):
        nonlocal peak
        peak = max(peak, int(np.abs(v).max()))
        return v

    for c in reversed(q[:-1]):
        qq = tr(acc // half)
        qd = tr(qq * d)
        qh = tr(qq * half)
        r = tr(acc - qh)
        rd = tr(r * d)
        rdh = tr(rd + hh)
        t = tr(rdh // half)
        s = tr(qd + t)
        acc = tr(s + c)
    out = tr(tr(acc + 32) >> 6)
    return angles, out, peak


def _boundary_sets():
    """Adversarial coefficient sets right at the edge of what poly_range_ok (hence validate) accepts."""
    sets = []
    lim = fp.COEF_LIMIT
    for deg in (1, 4, 10):
        for signs in ("same", "alternating", "random"):
            rnd = random.Random(deg * 7 + len(signs))
            sg = (
                [1] * (deg + 1)
                if signs == "same"
                else [(-1) ** k for k in range(deg + 1)]
                if signs == "alternating"
                else [rnd.choice((-1, 1)) for _ in range(deg + 1)]
            )
            # largest common magnitude m accepted (binary search on poly_range_ok itself)
            lo, hi = 0, lim
            while lo < hi:
                m = (lo + hi + 1) // 2
                if fp.poly_range_ok([s * m for s in sg], deg):
                    lo = m
                else:
                    hi = m - 1
            sets.append((deg, [s * lo for s in sg], [s * (lo + 1) for s in sg]))
    # one huge leading coefficient, the rest zero; and the largest constant term with a big slope
    sets.append((10, [0] * 10 + [lim], None))
    sets.append((1, [-lim, -(SMALL := (1 << 30) - lim - fp.HALF_LIMIT - 40)], None))
    assert SMALL > 0
    return sets


@pytest.mark.parametrize("half", [calib.HALF_CDEG_MAX, fp.HALF_LIMIT])
def test_small_int_range_proof_adversarial(half, capsys):
    """Every intermediate of eval_poly_mN, for every integer angle across the whole domain, for the worst
    coefficient sets the validator accepts, stays strictly inside +-2**30 and below poly_bound_q6."""
    worst = 0
    for deg, q, q_over in _boundary_sets():
        assert fp.poly_range_ok(q, deg)
        assert calib.COEF_Q6_LIMIT == fp.COEF_LIMIT
        angles, out, peak = _peak_numpy(q, half)
        # the mirror computes exactly what the real function computes, at every angle
        real = [fp.eval_poly_mN(q, deg, int(a), 0, half) for a in angles]
        assert real == out.tolist()
        assert peak < LIMIT, (deg, q, peak)
        # accumulators are bounded by poly_bound_q6, the remainder product r * d by half**2 (< 2**30)
        assert peak <= max(fp.poly_bound_q6(q, deg) + 32, half * half + half // 2)
        worst = max(worst, peak)
        # instrument the real function itself on a subset of angles
        _Tracked.peak = 0
        tq = [_Tracked(c) for c in q]
        for a in range(-half - 1, half + 2, 97):
            fp.eval_poly_mN(tq, _Tracked(deg), _Tracked(a), _Tracked(0), _Tracked(half))
        assert _Tracked.peak < LIMIT
        if q_over is not None:
            assert not fp.poly_range_ok(q_over, deg)
    with capsys.disabled():
        print(
            "\nhalf=%d: max |intermediate| over adversarial accepted sets = %d = 2**30 - %d"
            % (half, worst, LIMIT - worst)
        )
    # the proof is not vacuous: the accepted worst case comes close to the limit
    assert worst > LIMIT * 0.99


def test_range_proof_catches_real_overflow():
    """Just beyond the bound, the real evaluation does leave +-2**30 (so the bound is what matters)."""
    deg = 10
    m = (LIMIT // 11) + 1000
    q = [m] * (deg + 1)
    assert not fp.poly_range_ok(q, deg)
    _, _, peak = _peak_numpy(q, 1000)
    assert peak >= LIMIT


def test_poly_range_ok_rejects_malformed():
    ok = fp.quantize_coefs([100, 200, 300])
    assert fp.poly_range_ok(ok, 2)
    assert not fp.poly_range_ok(ok, 3)  # length mismatch
    assert not fp.poly_range_ok(ok + [0] * 9, 11)  # degree above MAX_DEGREE
    assert not fp.poly_range_ok([5], 0)  # degree below 1
    assert not fp.poly_range_ok([1, 2.0, 3], 2)  # float
    assert not fp.poly_range_ok([1, True, 3], 2)  # bool is not an int here
    assert not fp.poly_range_ok([1, fp.COEF_LIMIT + 1], 1)
    assert not fp.poly_range_ok(None, 2)
    assert not fp.poly_range_ok(ok, True)
    assert fp.poly_range_ok([fp.COEF_LIMIT, 0], 1) and fp.poly_range_ok([-fp.COEF_LIMIT, 0], 1)


@settings(max_examples=150, deadline=None, database=None)
@given(
    st.integers(1, fp.MAX_DEGREE).flatmap(
        lambda deg: st.lists(st.integers(-(1 << 20), 1 << 20), min_size=deg + 1, max_size=deg + 1)
    ),
    st.integers(calib.HALF_CDEG_MIN, calib.HALF_CDEG_MAX),
    st.floats(0.5, 1.0),
)
def test_small_int_range_random_accepted_sets(shape, half, fill):
    """Random coefficient shapes scaled to a fraction `fill` of what poly_range_ok still accepts: every
    intermediate over every integer angle of the domain stays inside +-2**30."""
    deg = len(shape) - 1
    if not any(shape):
        shape = shape[:-1] + [1]
    # scale so the sum bound sits at `fill` of the limit, then trim until accepted
    s = sum(abs(c) for c in shape)
    k = int((fp.SMALL_INT_LIMIT - fp.HALF_LIMIT - 64 - deg) * fill) // s
    q = [max(-fp.COEF_LIMIT, min(fp.COEF_LIMIT, c * k)) for c in shape]
    while not fp.poly_range_ok(q, deg):
        q = [c * 15 // 16 for c in q]
    angles, out, peak = _peak_numpy(q, half)
    assert peak < LIMIT
    sample = list(range(0, len(angles), max(1, len(angles) // 64)))
    assert [fp.eval_poly_mN(q, deg, int(angles[i]), 0, half) for i in sample] == [int(out[i]) for i in sample]
