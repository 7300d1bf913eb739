# SPDX-License-Identifier: MIT
"""Integer fixed point shared by the board's control step and the host.

The internal-force model F_i = h(theta) (thesis section 3.3, eq. 3.10; fitted in section 5.3) is a monomial
polynomial in a scaled angle ``x = (angle_cdeg - center_cdeg) / half_cdeg`` clamped to [-1, 1], the domain
scaling numpy's ``Polynomial.fit`` uses. On the board it is evaluated in integers only:

- ``coef_q6`` = coefficient in mN * 2**COEF_FRAC, index 0 = constant term;
- x itself is never rounded: Horner's rule works on the exact ratio d / half_cdeg with a split multiply
  (floor division by half_cdeg), so no product or sum ever leaves +-2**30 (the small-int range of a 32-bit
  MicroPython port; a bigger value would silently become a heap-allocated big int);
- ``x_q14`` = x * 2**X_FRAC (angle_to_x_q14) is the Q14 form of the same coordinate for telemetry, plots
  and other integer code that wants it.

``eval_poly_mN`` is THE one implementation: the firmware, ``softhand calibrate predict`` and the host's
quantisation check all call it, so board and host agree to the millinewton.

Runs unchanged on MicroPython and CPython; the evaluation path allocates nothing (checked under
``micropython.heap_lock()``).
"""
from . import const

X_FRAC = const(14)
COEF_FRAC = const(6)
MAX_DEGREE = const(10)
SMALL_INT_LIMIT = const(1 << 30)
X_ONE = const(1 << 14)  # x = 1.0 in Q14
# Largest |coef_q6| a calibration may hold: 2**29 q6 = 8,388,608 mN per coefficient. A single coefficient
# alone is then always safe; whether a whole set is safe is decided by poly_range_ok's sum bound (steep but
# legitimate degree-9/10 fits have cancelling monomial coefficients near 1e6 mN, so a per-coefficient limit
# small enough to make every 11-coefficient set safe, 2**30 / 11, would refuse them).
COEF_LIMIT = const(1 << 29)
# Largest half-width of the calibrated domain eval_poly_mN accepts (r * d < HALF_LIMIT**2 < 2**30).
HALF_LIMIT = const(32767)

_HALF6 = const(1 << 5)


def clamp(v, lo, hi):
    """Return int ``v`` limited to [lo, hi] (lo <= hi). Allocation-free."""
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


def div_round(a, b):
    """Integer a / b rounded to nearest, ties away from zero (b != 0; ZeroDivisionError otherwise).

    Works on magnitudes so it never forms 2*a or a + b (both could leave the small-int range when |a| is
    near 2**30); allocation-free for small ints.
    """
    if b == 0:
        raise ZeroDivisionError("div_round by zero")
    neg = (a < 0) != (b < 0)
    if a < 0:
        a = -a
    if b < 0:
        b = -b
    q = a // b
    r = a - q * b
    if r >= b - r:  # r >= b/2 without computing 2*r
        q += 1
    return -q if neg else q


def angle_to_x_q14(angle_cdeg, center_cdeg, half_cdeg):
    """Scaled domain coordinate of an angle, Q14, clamped to [-16384, 16384].

    angle_cdeg: any int angle (centidegrees); center_cdeg, half_cdeg: the calibrated domain (half_cdeg > 0,
    at most HALF_LIMIT so d * 2**14 < 2**30). Outside [center - half, center + half] the edge value is returned:
    the model is held there, never extrapolated (DESIGN "Internal-force polynomial"). Rounded to nearest.
    """
    # Compare before subtracting: angle - center could leave the small-int range for a wild angle.
    if angle_cdeg >= center_cdeg + half_cdeg:
        return X_ONE
    if angle_cdeg <= center_cdeg - half_cdeg:
        return -X_ONE
    return div_round((angle_cdeg - center_cdeg) << X_FRAC, half_cdeg)


def horner_q6(coefs_q6, degree, d, half):
    """Polynomial value in q6 (mN * 64) at the exact rational x = d / half, by Horner's rule.

    d: int with |d| <= half; half: 1..HALF_LIMIT. Each step forms round(acc * d / half) with a split
    multiply (the DESIGN's "split multiply", done on the divisor instead of on 2**14 so x is never
    rounded): acc = q * half + r with q = acc // half, 0 <= r < half (floor division, exact), hence
    acc * d / half = q * d + r * d / half, where |q * d| <= |acc| + half and |r * d| < half**2 < 2**30.
    The result is exact up to 1/2 q6 LSB per step. Allocation-free.
    """
    hh = half >> 1
    acc = coefs_q6[degree]
    k = degree - 1
    while k >= 0:
        q = acc // half
        # (r*d + half/2) // half = round(r*d/half), ties up; r = acc - q*half
        acc = q * d + ((acc - q * half) * d + hh) // half + coefs_q6[k]
        k -= 1
    return acc


def eval_poly_mN(coefs_q6, degree, angle_cdeg, center_cdeg, half_cdeg):
    """Internal force F_i (thesis eq. 3.10) in mN, rounded to nearest (ties up), at ``angle_cdeg``.

    coefs_q6: array('i') or list of degree + 1 ints (mN * 2**6, index 0 = constant) accepted by
    poly_range_ok; degree 1..MAX_DEGREE; center_cdeg: any calibrated centre; half_cdeg: 1..HALF_LIMIT.
    x = (angle_cdeg - center_cdeg) / half_cdeg is clamped to [-1, 1] (held at the edge value outside the
    calibrated domain, never extrapolated) and used exactly, not rounded to Q14: for a steep degree-10 fit
    the Q14 rounding alone would cost several mN. Worst error against float64 of the same q6 polynomial:
    0.5 mN (final rounding) + degree/128 mN (Horner rounding) < 0.6 mN.
    Allocation-free: safe inside micropython.heap_lock() and in the 200 Hz control step.
    """
    # Compare before subtracting: angle - center could leave the small-int range for a wild angle.
    if angle_cdeg >= center_cdeg + half_cdeg:
        d = half_cdeg
    elif angle_cdeg <= center_cdeg - half_cdeg:
        d = -half_cdeg
    else:
        d = angle_cdeg - center_cdeg
    return (horner_q6(coefs_q6, degree, d, half_cdeg) + _HALF6) >> COEF_FRAC


def quantize_coefs(coefs_mN):
    """Host side: float coefficients in mN (index 0 = constant, scaled domain) -> list of coef_q6 ints.

    round(c * 2**COEF_FRAC), Python's round (ties to even). A NaN or infinite coefficient raises
    ValueError; range checking is poly_range_ok's / calib.validate's job.
    """
    out = []
    for c in coefs_mN:
        v = float(c) * (1 << COEF_FRAC)
        if v != v or v in (float("inf"), float("-inf")):
            raise ValueError("coefficient %r mN is not finite" % (c,))
        out.append(int(round(v)))
    return out


def poly_bound_q6(coefs_q6, degree):
    """Conservative bound of every Horner intermediate of horner_q6 for all |d| <= half <= HALF_LIMIT.

    With B_degree = |c_degree| and B_k = B_(k+1) + 1 + |c_k| (|round(acc * d / half)| <= |acc| + 1 since
    |d| <= half), every accumulator is bounded by B_0. Inside a step: |acc // half| * |d| <= |acc| + half,
    |r * d + half/2| < half**2 (< 2**30 by HALF_LIMIT), the partial sum q*d + round(r*d/half) is
    round(acc*d/half) again. So every intermediate is below B_0 + HALF_LIMIT + 1 = the value returned.
    (Triangle inequality, tight at x = +-1 when the signs line up, so it is the worst case an adversarial
    calibration can reach.) Runs on big ints if it must, so it is exact for any input; not for the
    control step.
    """
    b = 0
    k = degree
    while k >= 0:
        c = coefs_q6[k]
        b += (c if c >= 0 else -c) + (1 if k < degree else 0)
        k -= 1
    return b + HALF_LIMIT + 1


def poly_range_ok(coefs_q6, degree):
    """True when every Horner intermediate of eval_poly_mN provably stays strictly within +-2**30.

    coefs_q6: sequence of exactly degree + 1 ints; degree in 1..MAX_DEGREE; each |c| <= COEF_LIMIT.
    Also covers the final rounding (acc + 32) >> 6. Cheap (O(degree)); the board runs it at boot.
    """
    if type(degree) is not int or degree < 1 or degree > MAX_DEGREE:
        return False
    try:
        if len(coefs_q6) != degree + 1:
            return False
    except TypeError:
        return False
    for c in coefs_q6:
        if type(c) is not int or c > COEF_LIMIT or c < -COEF_LIMIT:
            return False
    return poly_bound_q6(coefs_q6, degree) + _HALF6 < SMALL_INT_LIMIT
