# SPDX-License-Identifier: MIT
"""Integer sensing math shared by the board's control step and the host's calibration fitting.

Path from ADC counts to the two per-finger measurements (thesis chapter 3.2):

1. Divider (wiring in board/softhand_fw/profiles.py): the sensor R_S sits between V_I and the ADC node, the
   divider resistor R_E (``divider_ohm``) from the node to GND, so V_O = V_I R_E / (R_S + R_E). The thesis
   prints eq. 3.1 with R_S + R_S and eq. 3.2 as R_E V_I / (V_O - 1); the corrected inverse is
   R_S = R_E (V_I / V_O - 1) = R_E (65535 - c) / c for a ``read_u16`` count c.      -> ``resistance_ohm``
2. Bend angle by the two-point map of eq. 3.3 (printed with R_S on the left; meant: theta):
   theta = (R_S - R_0) / (R_90 - R_0) * 90 deg.                                     -> ``angle_cdeg``
3. FSR conductance G = 1 / R_S (an FSR's force is roughly proportional to its conductance; Interlink
   integration guide, Adafruit fit F[N] ~ G[uS] / 80).                              -> ``conductance_nS``
4. Measured force F_m = max(0, (G_uS - offset_uS) * mN_per_uS_q8 / 2**8) (the calibration's ``fsr`` section,
   DESIGN "Calibration file").                                                      -> ``force_mN``

Every function is integer only, allocation-free (safe inside ``micropython.heap_lock()`` and the 200 Hz
control step) and keeps every intermediate strictly within +-2**30 (the small-int range of a 32-bit port) for
every count 0..65535 and every parameter within the documented ranges below; tests/test_fw_ranges.py checks
this by instrumenting every arithmetic operation. Results saturate instead of overflowing:

- resistance: 0 .. R_MAX_OHM (2**28 ohm = 268 MOhm, "open"); count 0 -> R_MAX_OHM, 65535 -> 0.
- conductance: 0 .. G_MAX_NS (10**9 nS = 1 S, "short"); R = 0 -> G_MAX_NS.
- angle: ANGLE_MIN_CDEG .. ANGLE_MAX_CDEG (-180.00 .. +360.00 degrees).
- force: 0 .. FORCE_MAX_MN (100 N, far above anything the hand makes).

Parameter ranges (calib.validate enforces narrower ones): divider_ohm 1 .. 2**24; r0_ohm, r90_ohm
0 .. R_MAX_OHM with r0 != r90; mN_per_uS_q8 0 .. 2**20; offset_uS -10**4 .. 10**4.

``finger_values`` is a host convenience (it returns a tuple, which allocates): the firmware calls the
single-value functions. Runs unchanged on MicroPython and CPython.
"""
from . import const

COUNTS_MAX = const(65535)
R_MAX_OHM = const(1 << 28)
G_MAX_NS = const(1000000000)
ANGLE_MIN_CDEG = const(-18000)
ANGLE_MAX_CDEG = const(36000)
FORCE_MAX_MN = const(100000)
_SAT = const(0x3FFFFFFF)  # 2**30 - 1: the largest small int of a 32-bit port (1 << 30 itself is a big int)

# Nominal sensor parameters used when no valid calibration exists (the thesis's sweep runs before any
# model does): flex sensor 30 kOhm flat / 70 kOhm at 90 degrees (thesis fig. 3.2), FSR F[N] ~ G[uS] / 80
# (Adafruit FSR guide) = 12.5 mN/uS = 3200 in q8, no offset; 47 kOhm divider (thesis 5.1.1).
NOMINAL_DIVIDER_OHM = const(47000)
NOMINAL_R0_OHM = const(30000)
NOMINAL_R90_OHM = const(70000)
NOMINAL_MN_PER_US_Q8 = const(3200)
NOMINAL_OFFSET_US = const(0)


def mul_div_frac(r, k, d):
    """floor(r * k / d) for 0 <= r < d < 2**24 and 0 <= k < 2**16, never forming r * k.

    Long multiplication in base 16 over k's four nibbles, most significant first, carrying the remainder:
    every intermediate stays below 31 * d < 2**29. Allocation-free.
    """
    q = 0
    rem = 0
    s = 12
    while s >= 0:
        q = q << 4
        rem = (rem << 4) + r * ((k >> s) & 15)
        q += rem // d
        rem = rem % d
        s -= 4
    return q


def mul_div(a, k, d):
    """floor(a * k / d) for 0 <= a < 2**30, 0 <= k < 2**16, 1 <= d < 2**24, saturating at _SAT = 2**30 - 1.

    Splits a = q d + r so that a * k / d = q k + r k / d; the q k product is range-checked first.
    """
    if k <= 0:
        return 0
    q = a // d
    r = a - q * d
    if q > 0 and q > (_SAT - k) // k:
        return _SAT
    return q * k + mul_div_frac(r, k, d)


def resistance_ohm(counts, divider_ohm):
    """Sensor resistance in ohm from a read_u16 count (corrected thesis eq. 3.2).

    R_S = R_E (65535 - c) / c; counts clamped to 0..65535; divider_ohm 1..2**24.
    Returns 0..R_MAX_OHM (count 0 = open circuit -> R_MAX_OHM; 65535 = short -> 0). Floor, error < 1 ohm.
    """
    if counts <= 0:
        return R_MAX_OHM
    if counts >= COUNTS_MAX:
        return 0
    n = COUNTS_MAX - counts
    # R_E * n / c with R_E = q c + r: q n + r n / c; r < c < 2**16 and n < 2**16 suit mul_div_frac.
    q = divider_ohm // counts
    r = divider_ohm - q * counts
    if q > R_MAX_OHM // n:
        return R_MAX_OHM
    v = q * n + mul_div_frac(r, n, counts)
    return v if v < R_MAX_OHM else R_MAX_OHM


def angle_cdeg(r_ohm, r0_ohm, r90_ohm):
    """Bend angle in centidegrees from the flex sensor's resistance: two-point map, thesis eq. 3.3.

    theta = (R - R0) / (R90 - R0) * 9000 cdeg, truncated toward zero, clamped to
    ANGLE_MIN_CDEG..ANGLE_MAX_CDEG. r_ohm, r0_ohm, r90_ohm in 0..R_MAX_OHM, r90 != r0 (r90 < r0 is allowed:
    a sensor whose resistance falls with bending maps the same way). r90 == r0 returns 0.
    """
    span = r90_ohm - r0_ohm
    d = r_ohm - r0_ohm
    if span < 0:
        span = -span
        d = -d
    if span == 0:
        return 0
    neg = d < 0
    if neg:
        d = -d
    # Scale both down until span < 2**24 for mul_div (loses < 2**-20 relative precision only for huge spans).
    while span >= (1 << 24):
        span = span >> 1
        d = d >> 1
    if span == 0:
        return 0
    lim = ANGLE_MAX_CDEG if not neg else -ANGLE_MIN_CDEG
    # d / span > lim / 9000 -> saturate before multiplying (d can be 2**28, span 1).
    if d // span >= lim // 9000:
        return lim if not neg else -lim
    a = mul_div(d, 9000, span)
    if a > lim:
        a = lim
    return -a if neg else a


def conductance_nS(counts, divider_ohm):
    """Sensor conductance in nanosiemens from a read_u16 count: G = 1 / R_S (R_S from resistance_ohm).

    Returns 0..G_MAX_NS; count 0 (open) -> 3 nS or less, 65535 (short) -> G_MAX_NS. Floor.
    """
    r = resistance_ohm(counts, divider_ohm)
    if r <= 1:
        return G_MAX_NS
    return G_MAX_NS // r


def force_from_nS(g_nS, mN_per_uS_q8, offset_uS):
    """Measured force F_m in mN from an FSR conductance: max(0, (G_uS - offset_uS) * gain_q8 / 256).

    g_nS 0..G_MAX_NS; mN_per_uS_q8 0..2**20 (mN per uS in Q8); offset_uS -10**4..10**4 (so d < 2**30). Clamped to
    0..FORCE_MAX_MN. Floor. G is kept in nS (1/1000 uS) through the multiply for resolution.
    """
    d = g_nS - offset_uS * 1000
    if d <= 0 or mN_per_uS_q8 <= 0:
        return 0
    # F = d * gain / 256000; saturate when d / 256000 * gain would exceed FORCE_MAX_MN.
    if d // 256000 >= FORCE_MAX_MN // mN_per_uS_q8 + 1:
        return FORCE_MAX_MN
    # d = hi * 2**10 + lo; F = (hi * gain + (lo * gain) >> 10) / 250, each product < 2**30 given the check.
    hi = d >> 10
    lo = d & 1023
    f = (hi * mN_per_uS_q8 + ((lo * mN_per_uS_q8) >> 10)) // 250
    return f if f < FORCE_MAX_MN else FORCE_MAX_MN


def force_mN(counts, divider_ohm, mN_per_uS_q8, offset_uS):
    """Measured FSR force F_m in mN from a read_u16 count (steps 1, 3 and 4 of the module docstring)."""
    return force_from_nS(conductance_nS(counts, divider_ohm), mN_per_uS_q8, offset_uS)


def bend_angle_cdeg(counts, divider_ohm, r0_ohm, r90_ohm):
    """Bend angle in cdeg straight from a read_u16 count (steps 1 and 2)."""
    return angle_cdeg(resistance_ohm(counts, divider_ohm), r0_ohm, r90_ohm)


def pressure_Pa(counts, pmax_Pa):
    """Gauge pressure in Pa from a ratiometric ASDX-type sensor read by read_u16 (same supply as the ADC).

    Honeywell transfer function Vout = 0.8 Vs P / Pmax + 0.1 Vs, so P = (c - 6554) * Pmax / 52428.
    pmax_Pa 1..2**24 (100 psi = 689476 Pa). Below 10 % of the supply -> negative values (a sensor fault is
    the caller's decision), clamped to -pmax_Pa..2 pmax_Pa.
    """
    d = counts - 6554
    if d < 0:
        return -_scale_pa(-d, pmax_Pa)
    if d > 2 * 52428:
        d = 2 * 52428
    return _scale_pa(d, pmax_Pa)


def _scale_pa(d, pmax_Pa):
    # d * pmax / 52428 with d <= 104856 and pmax < 2**24: pmax = hi * 2**8 + lo.
    hi = pmax_Pa >> 8
    lo = pmax_Pa & 255
    return (mul_div(d, hi, 52428) << 8) + (d * lo) // 52428


def finger_values(bend_counts, force_counts, finger_calib, divider_ohm):
    """Host convenience: (angle_cdeg, fm_mN) for one finger from raw counts and a calibration finger dict.

    finger_calib: the ``fingers[i]`` dict of a calibration (keys ``bend.r0_ohm``, ``bend.r90_ohm``,
    ``fsr.mN_per_uS_q8``, ``fsr.offset_uS``), or None for the nominal defaults. Allocates the tuple and
    reads dicts: not for the control step (the firmware calls the single-value functions).
    """
    if finger_calib is None:
        r0, r90, g, off = NOMINAL_R0_OHM, NOMINAL_R90_OHM, NOMINAL_MN_PER_US_Q8, NOMINAL_OFFSET_US
    else:
        b = finger_calib["bend"]
        f = finger_calib["fsr"]
        r0, r90, g, off = b["r0_ohm"], b["r90_ohm"], f["mN_per_uS_q8"], f["offset_uS"]
    return (bend_angle_cdeg(bend_counts, divider_ohm, r0, r90),
            force_mN(force_counts, divider_ohm, g, off))

