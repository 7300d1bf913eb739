# SPDX-License-Identifier: MIT
"""Internal-force model fitting (thesis 3.3.2 and 5.3): pure NumPy, no board, no I/O.

The FSR of a soft finger reads a force when the finger merely bends in free space: the internal force
F_i = h(theta) (eq. 3.10). This module learns h from a free-space sweep (angle in degrees, F_m in newtons):

1. least squares for every polynomial degree 1..10 in the scaled domain
   x = (angle_cdeg - center_cdeg) / half_cdeg in [-1, 1]; NumPy's Polynomial.fit (lstsq with column scaling),
   never the explicit (X^T X)^-1 printed after eq. 3.9, which squares the condition number;
2. the BIC of each degree (eq. 3.12): n ln(RSS/n) + k ln(n), k = degree + 1;
3. a plausibility check of each fit over the whole domain the board will ever evaluate (the measured range
   plus a margin; beyond it the board holds the edge value). The thesis (5.3) had to overrule BIC's degree 5
   by hand because it "does not provide logical force after 120 degrees"; here that is automatic: the pick is
   the lowest-BIC degree that passes, and every rejected degree carries its reason. With tol = max(3 sigma
   of the data's noise, 5 % of its span) a fit is refused when it
   a. reaches beyond the data's span by more than 25 % of the span + tol anywhere in the domain;
   b. changes direction (by more than tol, hysteresis counting) more often inside the measured range than
      the data's binned medians do;
   c. in the margins, strays from the continuation of the data's edge slope (0.5x..1.5x of it, +- a tighter
      allowance for a smooth curve): turning down where the data rises, running away, wiggling;
   d. cannot be represented in the board's fixed point (range, or error above 1 mN);
4. a contact threshold from the residuals (thesis fig. 5.9 set one per finger from the error plot);
5. quantisation to the board's Q6 millinewton coefficients with the shared fixed-point code
   (softhand_shared.fixedpoint) and the worst quantisation error over the calibrated range, computed with the
   board's own evaluator eval_poly_mN against float64 at every integer centidegree of the domain.

Units: angles in degrees (float) at the API, centidegrees (int) for the board's domain; forces in newtons
(float) at the API, millinewtons (int) on the board.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from softhand_shared import fixedpoint

DEGREES = tuple(range(1, 11))  # thesis fig. 5.7 compares degrees 1..10
MIN_POINTS = 40  # below this the BIC of a degree-10 fit (k = 11) means little
MIN_SPAN_DEG = 10.0  # a sweep that barely bends the finger cannot calibrate it
MAX_QUANT_ERROR_MN = 1  # issue 4: the board's fixed point may differ from float64 by <= 1 mN
THRESHOLD_FLOOR_N = 0.3  # never below the FSR's turn-on region (~0.2 N, Interlink datasheet)
THRESHOLD_SIGMAS = 4.0
THRESHOLD_PERCENTILE = 99.5
THRESHOLD_BANDS = 8  # sigma is taken in the noisiest of this many equal bend-angle bands ...
THRESHOLD_BAND_MIN = 30  # ... that hold at least this many samples
THRESHOLD_RULE = (
    "threshold = max(0.3 N, 4 * standard deviation of the residuals in the noisiest of 8 "
    "bend-angle bands, 99.5th percentile of |residual|), rounded up to 10 mN"
)


class FitError(ValueError):
    """The data cannot give a calibration (too few points, no bend, no plausible degree, ...)."""


@dataclass
class Candidate:
    """One least-squares fit of one degree. coefs_n: monomial coefficients in x (newtons), index 0 constant."""

    degree: int
    coefs_n: np.ndarray
    rss: float
    bic: float
    r2: float
    plausible: bool = True
    reason: str = ""

    def predict_n(self, x):
        return np.polynomial.polynomial.polyval(x, self.coefs_n)


@dataclass
class FingerFit:
    """Everything `calibrate fit` reports for one finger, plus the board's fixed-point internal section."""

    n: int
    angle_min_deg: float
    angle_max_deg: float
    center_cdeg: int
    half_cdeg: int
    candidates: list  # Candidate per degree, in DEGREES order
    degree: int  # the pick: lowest BIC among the plausible degrees
    bic_degree: int  # lowest BIC regardless of plausibility (the thesis's first answer)
    r2: float
    residual_min_n: float
    residual_max_n: float
    residual_sigma_n: float  # robust (1.4826 * MAD)
    threshold_n: float
    coef_q6: list
    max_quantization_error_n: float
    noise_n: float  # data noise estimate used by the plausibility tolerances
    tolerance_n: float
    threshold_rule: str = THRESHOLD_RULE
    residuals_n: np.ndarray = field(default=None, repr=False)

    @property
    def picked(self):
        return self.candidates[self.degree - DEGREES[0]]

    @property
    def rejected(self):
        """{degree: reason} for every degree the plausibility check refused."""
        return {c.degree: c.reason for c in self.candidates if not c.plausible}

    def x_of_deg(self, angle_deg):
        """Scaled domain coordinate of an angle in degrees (float), clamped like the board does."""
        x = (np.asarray(angle_deg, dtype=float) * 100.0 - self.center_cdeg) / self.half_cdeg
        return np.clip(x, -1.0, 1.0)

    def predict_n(self, angle_deg, degree=None):
        """Float64 internal force in N of the picked (or given) degree at angles in degrees."""
        cand = self.candidates[(degree or self.degree) - DEGREES[0]]
        return cand.predict_n(self.x_of_deg(angle_deg))

    def internal_section(self):
        """The calibration file's per-finger "internal" object (integers only)."""
        return {
            "degree": self.degree,
            "center_cdeg": self.center_cdeg,
            "half_cdeg": self.half_cdeg,
            "coef_q6": list(self.coef_q6),
        }

    def threshold_mN(self):
        return int(round(self.threshold_n * 1000))

    def to_dict(self):
        """JSON-ready summary (what `calibrate fit --json` prints per finger)."""
        return {
            "degree": self.degree,
            "bic_degree": self.bic_degree,
            "degrees": [c.degree for c in self.candidates],
            "bic": [round(c.bic, 3) for c in self.candidates],
            "rss": [round(c.rss, 6) for c in self.candidates],
            "r2_by_degree": [round(c.r2, 6) for c in self.candidates],
            "rejected": {str(d): r for d, r in self.rejected.items()},
            "r2": round(self.r2, 6),
            "residual_min_n": round(self.residual_min_n, 4),
            "residual_max_n": round(self.residual_max_n, 4),
            "residual_sigma_n": round(self.residual_sigma_n, 4),
            "threshold_n": round(self.threshold_n, 3),
            "threshold_rule": self.threshold_rule,
            "max_quantization_error_n": self.max_quantization_error_n,
            "n": self.n,
            "angle_min_deg": round(self.angle_min_deg, 2),
            "angle_max_deg": round(self.angle_max_deg, 2),
            "internal": self.internal_section(),
        }


# ---------------------------------------------------------------------------------------------- helpers


def choose_domain(angle_min_deg, angle_max_deg):
    """(center_cdeg, half_cdeg) covering the measured range plus a margin on each side.

    Above: max(5 deg, 5 % of the span), below: max(2 deg, 2 % of the span). The board holds F_i at the edge
    value beyond the domain, so the margin is only the stretch where the polynomial extrapolates: angles a
    little past the sweep's extremes (sensor noise, hysteresis, a finger pushed open below 0 deg). The
    plausibility check covers the whole domain, so a short margin keeps it about "just beyond the data"
    (thesis 5.3: degree 5 turned down past the measured angles) rather than about far extrapolation.
    """
    span = angle_max_deg - angle_min_deg
    lo_cdeg = int(math.floor((angle_min_deg - max(2.0, 0.02 * span)) * 100.0))
    hi_cdeg = int(math.ceil((angle_max_deg + max(5.0, 0.05 * span)) * 100.0))
    center = (lo_cdeg + hi_cdeg) // 2
    half = max(hi_cdeg - center, center - lo_cdeg)
    return center, half


def count_reversals(values, tol):
    """Direction changes of a sequence that move more than ``tol`` against the running extreme.

    A hysteresis counter: wiggles smaller than ``tol`` (noise) are ignored, so a noisy monotone curve
    counts 0 and a rise-then-fall counts 1. Used for both the fit and the data's binned medians.
    """
    it = iter(values)
    try:
        first = float(next(it))
    except StopIteration:
        return 0
    hi = lo = first
    direction = 0  # +1 rising, -1 falling, 0 not decided yet
    reversals = 0
    for v in it:
        v = float(v)
        if direction >= 0:
            if v > hi:
                hi = v
            if hi - v > tol:  # fell by more than tol from the top
                if direction > 0:
                    reversals += 1
                direction, lo = -1, v
                continue
        if direction <= 0:
            if v < lo:
                lo = v
            if v - lo > tol:
                if direction < 0:
                    reversals += 1
                direction, hi = 1, v
    return reversals


def binned_medians(angle_deg, force_n, n_bins=24, min_count=3):
    """Bin centres (deg) and median force (N) of the data in equal-width angle bins with enough points."""
    lo, hi = float(angle_deg.min()), float(angle_deg.max())
    edges = np.linspace(lo, hi, n_bins + 1)
    idx = np.clip(np.searchsorted(edges, angle_deg, side="right") - 1, 0, n_bins - 1)
    centres, meds = [], []
    for b in range(n_bins):
        sel = force_n[idx == b]
        if sel.size >= min_count:
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            meds.append(float(np.median(sel)))
    return np.array(centres), np.array(meds)


def _edge_slope(angle_deg, force_n, upper):
    """The data's slope in N/deg over its last (upper) or first 20 % of the angle range (least squares)."""
    lo, hi = float(angle_deg.min()), float(angle_deg.max())
    w = 0.2 * (hi - lo)
    sel = angle_deg >= hi - w if upper else angle_deg <= lo + w
    a, f = angle_deg[sel], force_n[sel]
    if a.size < 5 or np.ptp(a) <= 0:
        return 0.0
    return float(np.polyfit(a, f, 1)[0])


def _robust_sigma(r):
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _band_sigma(x, res, bands=THRESHOLD_BANDS, min_n=THRESHOLD_BAND_MIN):
    """Largest standard deviation of the residuals over equal bands of x (bands with < min_n samples skipped).

    Why not one sigma over all samples: an FSR's noise grows with its reading (thesis 5.1.3: ~15 % of the
    load), and in free space the reading is F_i(angle), so the residuals are quiet at small bends and several
    times noisier near full closure. A single sigma is dominated by the quiet samples; a threshold from it
    sits inside the noise at the top of every approach (make bench counted 67 false contacts in 100
    free-space approaches with it). The detector must hold everywhere in the range, so the noisiest band
    sets it. Within a band the plain standard deviation, not the MAD-based one: a band's residuals mix
    loading and unloading (hysteresis) and the fit's local misfit, a flat-topped spread whose MAD overstates
    its tails (in the simulator it set one finger's threshold 0.1-0.2 N above the others)."""
    lo, hi = float(np.min(x)), float(np.max(x))
    if hi <= lo:
        return float(np.std(res))
    edges = np.linspace(lo, hi, bands + 1)
    k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bands - 1)
    best = 0.0
    for b in range(bands):
        r = res[k == b]
        if len(r) >= min_n:
            best = max(best, float(np.std(r)))
    return best if best > 0.0 else float(np.std(res))


def _plausibility(cand, ctx):
    """'' if the candidate's float fit behaves like the data over the board's whole domain, else why not."""
    g_deg, gx = ctx["grid_deg"], ctx["grid_x"]
    p = cand.predict_n(gx)
    tol = ctx["tol"]
    ymin, ymax = ctx["ymin"], ctx["ymax"]
    amin, amax = ctx["amin"], ctx["amax"]
    # 1. values far outside the data's span anywhere in the domain (runaway extrapolation or a spike)
    room = 0.25 * (ymax - ymin) + tol
    j = int(np.argmax(np.maximum(p - (ymax + room), (ymin - room) - p)))
    if p[j] > ymax + room or p[j] < ymin - room:
        return "reaches %.2f N at %.1f deg, far outside the data's span %.2f..%.2f N" % (p[j], g_deg[j], ymin, ymax)
    # 2. direction changes inside the measured range that the data (binned medians) does not show
    inside = (g_deg >= amin) & (g_deg <= amax)
    n_fit = count_reversals(p[inside], tol)
    if n_fit > ctx["data_reversals"]:
        return "slope changes sign %d time(s) inside %.0f..%.0f deg (by more than %.2f N); the data shows %d" % (
            n_fit,
            amin,
            amax,
            tol,
            ctx["data_reversals"],
        )
    # 3. beyond the data (the margin the board still evaluates): continue the data's edge trend. Moving
    #    away from the data by d deg, the change must lie within [0.5, 1.5] x the linear continuation
    #    (edge slope x d), widened by margin_tol: a fit may flatten or steepen a little, not turn around
    #    (thesis 5.3: degree 5 "does not provide logical force after 120 degrees") or run away.
    for upper, sel in ((True, g_deg >= amax), (False, g_deg <= amin)):
        seg_deg, seg = g_deg[sel], p[sel]
        if seg.size < 2:
            continue
        edge_deg, edge = (seg_deg[0], seg[0]) if upper else (seg_deg[-1], seg[-1])
        away = seg - edge
        slope = ctx["slope_hi"] if upper else ctx["slope_lo"]
        expect = slope * (seg_deg - edge_deg)  # linear continuation (negative d below amin)
        # the fitted curve is smooth, so its allowance here is tighter than the data-noise tolerance
        mtol = ctx["margin_tol"]
        lo_b = np.minimum(0.5 * expect, 1.5 * expect) - mtol
        hi_b = np.maximum(0.5 * expect, 1.5 * expect) + mtol
        where = "above %.0f deg" % amax if upper else "below %.0f deg" % amin
        k = int(np.argmax(np.maximum(lo_b - away, away - hi_b)))
        if away[k] < lo_b[k] or away[k] > hi_b[k]:
            rising_away = slope > 0 if upper else slope < 0  # the data's values grow moving away
            if away[k] < lo_b[k] and rising_away and upper:
                if away[k] < 0:
                    return "turns down by %.2f N at %.1f deg (%s) where the data keeps rising" % (
                        -away[k],
                        seg_deg[k],
                        where,
                    )
                return "flattens: rises only %+.2f N by %.1f deg (%s) where the data keeps rising at %.3f N/deg" % (
                    away[k],
                    seg_deg[k],
                    where,
                    slope,
                )
            return (
                "moves %+.2f N from the data's edge to %.1f deg (%s); the data's edge slope %.3f N/deg "
                "allows %+.2f..%+.2f N" % (away[k], seg_deg[k], where, slope, lo_b[k], hi_b[k])
            )
        if count_reversals(seg, tol) > 0:
            return "changes direction %s, beyond the measured data" % where
    return ""


def quantize_candidate(coefs_n, degree, center_cdeg, half_cdeg, lo_cdeg=None, hi_cdeg=None, step_cdeg=1):
    """(coef_q6, worst |eval_poly_mN - float64| in mN) over the domain, or (coef_q6, None) if out of range.

    The float64 reference is the unquantised polynomial at the same integer centidegree with the same
    clamping; eval_poly_mN is the board's own fixed-point evaluator (softhand_shared.fixedpoint).
    """
    coefs_mN = [float(c) * 1000.0 for c in coefs_n]
    q6 = [int(v) for v in fixedpoint.quantize_coefs(coefs_mN)]
    if not fixedpoint.poly_range_ok(q6, degree):
        return q6, None
    if lo_cdeg is None:
        lo_cdeg, hi_cdeg = center_cdeg - half_cdeg, center_cdeg + half_cdeg
    angles = np.arange(lo_cdeg, hi_cdeg + 1, step_cdeg, dtype=np.int64)
    x = np.clip((angles - center_cdeg) / float(half_cdeg), -1.0, 1.0)
    ref_mN = np.polynomial.polynomial.polyval(x, np.asarray(coefs_mN))
    ev = fixedpoint.eval_poly_mN
    board_mN = np.fromiter(
        (ev(q6, degree, int(a), center_cdeg, half_cdeg) for a in angles), dtype=np.float64, count=angles.size
    )
    return q6, float(np.max(np.abs(board_mN - ref_mN)))


def quasi_static_mask(t_ms, angle_deg, min_limit_deg_s=40.0, factor=3.0, half_window=2):
    """Boolean mask of the samples taken while the finger bent slowly enough for F_i = h(theta) to hold.

    F_i(theta) is a quasi-static relation (thesis 3.3.1): the thesis swept slowly (+2 % duty every 200 ms) so
    the FSR and the flex sensor see the same shape. A finger that is vented at the top of a sweep collapses in
    a few hundred ms, and there the FSR's reading leads the bend angle (residuals of -0.2 N on average, up to
    -0.9 N, on the simulated hand). Samples whose bending speed |d theta / dt| (a central difference over
    +-``half_window`` samples, time order as given) exceeds max(``min_limit_deg_s``, ``factor`` x the median
    speed of the moving samples) are masked out. t_ms: sample times in ms (non-decreasing per finger);
    angle_deg: angles in degrees. Returns (mask, limit_deg_s).
    """
    t = np.asarray(t_ms, dtype=float) / 1000.0
    a = np.asarray(angle_deg, dtype=float)
    n = a.size
    if n < 2 * half_window + 2:
        return np.ones(n, dtype=bool), float("inf")
    lo = np.clip(np.arange(n) - half_window, 0, n - 1)
    hi = np.clip(np.arange(n) + half_window, 0, n - 1)
    dt = t[hi] - t[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.abs(np.where(dt > 0, (a[hi] - a[lo]) / dt, 0.0))
    moving = v[v > 1.0]
    limit = max(min_limit_deg_s, factor * float(np.median(moving))) if moving.size else min_limit_deg_s
    return v <= limit, limit


# ---------------------------------------------------------------------------------------------- main entry


def fit_internal_force(angle_deg, force_n, degrees=DEGREES):
    """Fit F_i(theta) for one finger from a free-space sweep; return a FingerFit (see module docstring).

    angle_deg: bend angles in degrees (finite floats, span >= 10 deg); force_n: F_m in newtons, same length,
    at least MIN_POINTS samples. Raises FitError with a one-line reason when no calibration can be made.
    """
    a = np.asarray(angle_deg, dtype=float).ravel()
    y = np.asarray(force_n, dtype=float).ravel()
    degrees = tuple(int(d) for d in degrees)
    if not degrees or min(degrees) < 1 or max(degrees) > fixedpoint.MAX_DEGREE:
        raise FitError("degrees must lie in 1..%d" % fixedpoint.MAX_DEGREE)
    if a.size != y.size:
        raise FitError("angle and force have different lengths (%d vs %d)" % (a.size, y.size))
    if a.size < max(MIN_POINTS, 3 * (max(degrees) + 1)):
        raise FitError("only %d samples; need at least %d" % (a.size, max(MIN_POINTS, 3 * (max(degrees) + 1))))
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(y))):
        raise FitError("non-finite angle or force values")
    amin, amax = float(a.min()), float(a.max())
    if amax - amin < MIN_SPAN_DEG:
        raise FitError(
            "the finger bent only %.1f deg (%.1f..%.1f); need at least %.0f deg"
            % (amax - amin, amin, amax, MIN_SPAN_DEG)
        )
    center, half = choose_domain(amin, amax)
    x = (a * 100.0 - center) / half
    n = a.size
    tss = float(np.sum((y - y.mean()) ** 2))

    cands = []
    for d in degrees:
        # Polynomial.fit solves by lstsq on a column-scaled Vandermonde; domain == window keeps x as is
        poly = np.polynomial.Polynomial.fit(x, y, d, domain=[-1, 1], window=[-1, 1])
        coefs = np.zeros(d + 1)
        coefs[: poly.coef.size] = poly.coef
        r = y - np.polynomial.polynomial.polyval(x, coefs)
        rss = float(np.dot(r, r))
        bic = n * math.log(max(rss, 1e-300) / n) + (d + 1) * math.log(n)  # eq. 3.12
        r2 = 1.0 - rss / tss if tss > 0 else 0.0
        cands.append(Candidate(d, coefs, rss, bic, r2))

    # data noise: robust sigma of the most flexible fit's residuals (independent of the candidate judged)
    flex = cands[-1]
    noise = _robust_sigma(y - flex.predict_n(x))
    ymin, ymax = float(np.percentile(y, 0.5)), float(np.percentile(y, 99.5))
    tol = max(3.0 * noise, 0.05 * (ymax - ymin), 0.05)
    centres, meds = binned_medians(a, y)
    grid_cdeg = np.linspace(center - half, center + half, 801)
    ctx = {
        "grid_deg": grid_cdeg / 100.0,
        "grid_x": (grid_cdeg - center) / half,
        "tol": tol,
        "margin_tol": max(noise, 0.03 * (ymax - ymin), 0.02),
        "ymin": ymin,
        "ymax": ymax,
        "amin": amin,
        "amax": amax,
        "data_reversals": count_reversals(meds, tol),
        "slope_hi": _edge_slope(a, y, True),
        "slope_lo": _edge_slope(a, y, False),
    }
    for c in cands:
        why = _plausibility(c, ctx)
        if not why:
            # coarse quantisation screen (every 0.25 deg); the pick gets the full check below
            q6, err = quantize_candidate(c.coefs_n, c.degree, center, half, step_cdeg=25)
            if err is None:
                why = "coefficients do not fit the board's fixed-point range"
            elif err > MAX_QUANT_ERROR_MN:
                why = "fixed-point error %.2f mN exceeds %d mN" % (err, MAX_QUANT_ERROR_MN)
        if why:
            c.plausible, c.reason = False, why

    bic_degree = min(cands, key=lambda c: c.bic).degree
    ok = [c for c in cands if c.plausible]
    if not ok:
        raise FitError("no plausible degree: " + "; ".join("%d: %s" % (c.degree, c.reason) for c in cands))
    pick = min(ok, key=lambda c: c.bic)
    q6, qerr = quantize_candidate(pick.coefs_n, pick.degree, center, half)
    if qerr is None or qerr > MAX_QUANT_ERROR_MN:
        raise FitError("degree %d: fixed-point error %s mN over the domain" % (pick.degree, qerr))

    res = y - pick.predict_n(x)
    sig = _robust_sigma(res)
    thr = max(
        THRESHOLD_FLOOR_N,
        THRESHOLD_SIGMAS * _band_sigma(x, res),
        float(np.percentile(np.abs(res), THRESHOLD_PERCENTILE)),
    )
    thr = math.ceil(thr * 100.0 - 1e-9) / 100.0  # round up to 10 mN
    return FingerFit(
        n=n,
        angle_min_deg=amin,
        angle_max_deg=amax,
        center_cdeg=center,
        half_cdeg=half,
        candidates=cands,
        degree=pick.degree,
        bic_degree=bic_degree,
        r2=pick.r2,
        residual_min_n=float(res.min()),
        residual_max_n=float(res.max()),
        residual_sigma_n=sig,
        threshold_n=thr,
        coef_q6=q6,
        max_quantization_error_n=round(qerr / 1000.0, 6),
        noise_n=noise,
        tolerance_n=tol,
        residuals_n=res,
    )


# ------------------------------------------------------------------ FSR history: gain, creep, hysteresis (issue 14)
HYST_TAUS_S = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 9.0)  # grid of the unloading hysteresis' memory


def fsr_history_regressors(t_s, load_n, tau_s):
    """Per sample the plant-shaped model's three regressors for G - G0 = k (W + c W log10(1 + t) + h (E - W)):
    W the known load, t the time under load (from its first sample), E the load envelope (max of the loads so
    far, each decaying with tau_s). Returns an (n, 3) array."""
    t = np.asarray(t_s, dtype=float)
    w = np.asarray(load_n, dtype=float)
    lam = np.log10(1.0 + (t - t[0]))
    env = np.empty_like(w)
    e = 0.0
    for i in range(len(w)):
        if i:
            e *= math.exp(-(t[i] - t[i - 1]) / tau_s)
        e = max(e, w[i])
        env[i] = e
    return np.column_stack([w, w * lam, env - w])


def fit_fsr_history(t_s, load_n, g_us, g0_us, taus_s=HYST_TAUS_S):
    """Fit the FSR's conductance G (uS) under a known load history (t_s seconds, load_n newtons; the load on
    from the first sample): G - G0 = k W (1 + c log10(1 + t)) + k h (E - W), least squares in (k, k c, k h)
    for every tau on the grid; the best tau wins. Returns {"uS_per_N", "creep_per_decade", "hyst", "tau_s",
    "rms_uS"}. Creep and hysteresis are clipped at 0 (a negative one is noise). FitError if G does not rise."""
    g = np.asarray(g_us, dtype=float) - g0_us
    best = None
    for tau in taus_s:
        x = fsr_history_regressors(t_s, load_n, tau)
        sol, *_ = np.linalg.lstsq(x, g, rcond=None)
        r = g - x @ sol
        rss = float(r @ r)
        if best is None or rss < best[0]:
            best = (rss, tau, sol)
    rss, tau, (k, kc, kh) = best
    if not k > 0.0:
        raise FitError("the FSR's conductance did not rise under load (gain %.3g uS/N)" % k)
    return {
        "uS_per_N": float(k),
        "creep_per_decade": max(0.0, float(kc / k)),
        "hyst": max(0.0, float(kh / k)),
        "tau_s": float(tau),
        "rms_uS": math.sqrt(rss / max(1, len(g))),
    }


def est_section(hist):
    """The calibration's per-finger "est" block (integers, calib.py ranges) from fit_fsr_history's result."""
    from softhand_shared import calib as calibmod

    return {
        "creep_q16": int(min(calibmod.CREEP_Q16_MAX, round(hist["creep_per_decade"] * 65536))),
        "hyst_q12": int(min(calibmod.HYST_Q12_MAX, round(hist["hyst"] * 4096))),
        "hyst_tau_ms": int(min(calibmod.HYST_TAU_MS_MAX, max(calibmod.HYST_TAU_MS_MIN, round(hist["tau_s"] * 1000)))),
    }


def correct_fm(t_ms, fm_n, est):
    """The board's FSR creep/hysteresis inverse (softhand_shared.fsrmodel.fsr_correct, the same integer code)
    run over a recorded F_m series (t_ms, newtons); returns the corrected series in newtons."""
    from array import array
    from softhand_shared import fsrmodel

    st = array("i", [est["creep_q16"], est["hyst_q12"], est["hyst_tau_ms"]] + [0] * (fsrmodel.N - 3))
    out = np.empty(len(fm_n))
    last = None
    for i, (t, f) in enumerate(zip(np.asarray(t_ms, dtype=float), np.asarray(fm_n, dtype=float))):
        dt = 5 if last is None else int(min(50, max(1, round(t - last))))
        last = t
        fm = int(min(100000, max(0, round(f * 1000.0))))
        out[i] = fsrmodel.fsr_correct(st, fm, dt) / 1000.0
    return out


BAND_EDGES_DEG = (20.0, 40.0, 60.0, 80.0, 100.0)  # per-angle-band thresholds: these band edges (6 bands)
BAND_SIGMAS = 4.0
# The sweep ramps straight back down; an approach holds at full closure for 1 s and re-grasps 0.5-2 s after
# venting, and there F_c wandered 0.4-0.56 N (12 false detections in 102 free-space approaches with the plain
# rule; the thesis's single threshold had 5): every band threshold and the CUSUM get this margin.
BAND_MARGIN = 1.3


def band_thresholds(ff, angle_deg, edges_deg=BAND_EDGES_DEG, sigmas=BAND_SIGMAS, min_n=THRESHOLD_BAND_MIN):
    """Per-angle-band contact thresholds from a FingerFit's residuals (thesis fig. 5.9 chose one per finger
    from them): max(THRESHOLD_FLOOR_N, sigmas * std, 99.5th percentile of |residual|) in every band of
    ``edges_deg`` (a floor of half that let 8 false detections through in 102 free-space approaches); a
    band with fewer than min_n samples takes the finger's single threshold. Returns (edges_cdeg, thresholds_mN)."""
    a = np.asarray(angle_deg, dtype=float)
    res = ff.residuals_n
    k = np.searchsorted(np.asarray(edges_deg), a, side="right")
    out = []
    for b in range(len(edges_deg) + 1):
        r = res[k == b]
        if len(r) < min_n:
            out.append(math.ceil(BAND_MARGIN * ff.threshold_n * 100.0 - 1e-9) / 100.0)
            continue
        thr = BAND_MARGIN * max(
            THRESHOLD_FLOOR_N, sigmas * float(np.std(r)), float(np.percentile(np.abs(r), THRESHOLD_PERCENTILE))
        )
        out.append(math.ceil(thr * 100.0 - 1e-9) / 100.0)
    return [int(round(e * 100)) for e in edges_deg], [int(round(t * 1000)) for t in out]


CUSUM_K_FRACTION = 0.75  # CUSUM drift allowance k = this fraction of the finger's threshold ...
CUSUM_H_S = 0.06  # ... decision level h = k * this many seconds: x = 2 k held 60 ms fires
# (k = 0.5 threshold: with the band floor at 0.15 N, 8 false detections in 102 free-space approaches)


FREE_KNOTS = 8  # est 2's free-space angle table (calib.FREE_KNOTS_MAX)
FREE_MIN_SAMPLES = 5


def free_angle_table(press_Pa, angle_deg):
    """est 2's free-space angle table (estx.fuse_py) from the calibration sweep: knots at 0, step, 2 step, ...
    Pa (FREE_KNOTS of them, step the sweep's top pressure / (FREE_KNOTS - 1), rounded up to 1 kPa), each the
    median angle of the samples within half a step (the inflating and the venting ramp together: the
    finger's lag on one cancels the other's); a knot without samples, or beyond the top, is extrapolated
    linearly from its known neighbours. Clamped to calib.py's ranges. -> (step_Pa, [cdeg]) or None (no pressure, or no rise
    of the angle with it: no sensor fitted)."""
    from softhand_shared import calib as calibmod

    p = np.asarray(press_Pa, dtype=float)
    a = np.asarray(angle_deg, dtype=float)
    ok = p > -1000.0
    if ok.sum() < 50 or float(np.percentile(p[ok], 99)) < 10000.0:
        return None
    p, a = p[ok], a[ok]
    top = float(np.percentile(p, 99.5))
    step = int(
        min(
            calibmod.FREE_STEP_PA_MAX, max(calibmod.FREE_STEP_PA_MIN, math.ceil(top / (FREE_KNOTS - 1) / 1000.0) * 1000)
        )
    )
    vals = []
    for k in range(FREE_KNOTS):
        w = np.abs(p - k * step) <= step / 2.0
        # a knot beyond the sweep's top pressure would take the median of one side only: extrapolated instead
        vals.append(float(np.median(a[w])) * 100.0 if w.sum() >= FREE_MIN_SAMPLES and k * step <= top else None)
    known = [i for i, v in enumerate(vals) if v is not None]
    if len(known) < 2:
        return None
    for i in range(FREE_KNOTS):  # fill the gaps linearly from the known knots (extrapolating at the ends)
        if vals[i] is None:
            lo = [j for j in known if j < i]
            hi = [j for j in known if j > i]
            j0, j1 = (lo[-1], hi[0]) if lo and hi else ((known[0], known[1]) if not lo else (known[-2], known[-1]))
            vals[i] = vals[j0] + (vals[j1] - vals[j0]) * (i - j0) / (j1 - j0)
    out = []
    for v in vals:
        c = int(round(min(calibmod.FREE_CDEG_MAX, max(calibmod.FREE_CDEG_MIN, v))))
        if out:
            d = calibmod.FREE_DIFF_CDEG_MAX
            c = min(out[-1] + d, max(out[-1] - d, c))
        out.append(c)
    if out[-1] - out[0] < 1000:
        return None
    return step, out


def cusum_constants(ff):
    """(cusum_k_mN, cusum_h_mNs) for contact.py's CUSUM from a FingerFit: k = CUSUM_K_FRACTION of the finger's
    single (thesis-rule) threshold on the corrected residuals, h = k * CUSUM_H_S."""
    k = max(1, int(round(CUSUM_K_FRACTION * BAND_MARGIN * ff.threshold_n * 1000)))
    h = max(1, int(round(k * CUSUM_H_S)))
    return k, h
