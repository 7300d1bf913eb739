"""PI controller on the contact-force error (thesis eq. 3.15, gains of section 5.7).

Form (positional, sampled at the fixed control period T = config.CONTROL_PERIOD_US):

    e_k   = clamp(target_mN - fc_mN, +-ERR_MAX_MN)                     [mN]
    P_k   = kp_u16_per_N * e_k / 1000                                   [duty_u16]
    I_k   = I_(k-1) + ki_u16_per_Ns * e_k * T / 10**9                   [duty_u16, kept in Q10]
    u_k   = clamp(P_k + I_k, 0, u_max)                                  [duty_u16]

Units: kp_u16_per_N = duty_u16 per N of error (thesis Kp 10 %/N -> 6554), ki_u16_per_Ns = duty_u16 per N s
(thesis Ki 1.5 %/(N s) -> 983). Bumpless switch from the approach (thesis fig. 4.9: the PI takes over the
duty the ramp reached): reset(u0) sets I = u0, so the output is u0 + Kp e + Ki sum(e T): the PI adds to or
subtracts from the duty reached at contact, as the thesis describes (5.7). reset_bumpless(u0, target, fc)
(param ``pi_bumpless`` 1) sets I = u0 - P(e0) instead, so the first output is exactly u0: no proportional
kick at the switch, less overshoot, slower settling (the thesis gains' integral time Kp/Ki is 6.7 s).

Anti-windup by conditional integration: the integrator does not move further in the direction that
pushes a saturated output deeper into saturation, and I itself is clamped to [0, u_max].

Integer ranges: |e| <= 50000 and kp <= 20000 give |kp * e| <= 1e9 < 2**30; the per-step integral gain is
precomputed as ki_step_q16 = ki * T * 2**16 / 10**9 (983 -> 322, 0.04 % quantisation; bit-identical to the
Q18 form used before, 1288 = 4 * 322), so with ki <= KI_MAX = 65535 (integral time Kp / Ki down to 0.1 s at
the thesis's Kp), |e * ki_step_q16| <= 50000 * 21474 < 2**30, and I in Q10 is at most 65535 * 1024 < 2**26.
Allocation-free.
"""
from softhand_shared import sensors

from . import config

try:
    from micropython import const
except ImportError:  # CPython
    def const(v):
        return v

# Constants of this stage only (named, with units; config.py holds the shared ones).
_ERR_MAX_MN = const(50000)  # the force error fed to the PI is clamped to +-50 N

_Q = 10


class PI:
    def __init__(self, kp_u16_per_N=config.KP_U16_PER_N, ki_u16_per_Ns=config.KI_U16_PER_NS,
                 u_max=config.MAX_CLOSURE_U16):
        self.set_gains(kp_u16_per_N, ki_u16_per_Ns)
        self.u_max = u_max
        self.i_q10 = 0
        self.u = 0
        self.e = 0

    def set_gains(self, kp_u16_per_N, ki_u16_per_Ns):
        """kp 0..config.GAIN_MAX, ki 0..config.KI_MAX (range-checked by the `set` command)."""
        self.kp = kp_u16_per_N
        self.ki = ki_u16_per_Ns
        # ki [u16/(N s)] * T [us] / 1e6 [s/us] / 1000 [mN/N] * 2**16 = ki * T * 1024 / 15625000, formed by
        # sensors.mul_div so even this one-off product stays a small int (ki * T <= 3.3e8).
        self.ki_step_q16 = sensors.mul_div(ki_u16_per_Ns * config.CONTROL_PERIOD_US, 1024, 15625000)

    def reset(self, u0):
        if u0 < 0:
            u0 = 0
        if u0 > self.u_max:
            u0 = self.u_max
        self.i_q10 = u0 << _Q
        self.u = u0
        self.e = 0

    def reset_bumpless(self, u0, target_mN, fc_mN):
        """Start so that the first output equals u0 exactly: I = u0 - P(e0) (no kick at the switch)."""
        self.reset(u0)
        e = target_mN - fc_mN
        if e > _ERR_MAX_MN:
            e = _ERR_MAX_MN
        elif e < -_ERR_MAX_MN:
            e = -_ERR_MAX_MN
        i = (u0 - (self.kp * e) // 1000) << _Q
        top = self.u_max << _Q
        self.i_q10 = 0 if i < 0 else (top if i > top else i)

    def update(self, target_mN, fc_mN):
        """One step: returns the duty_u16 command 0..u_max."""
        e = target_mN - fc_mN
        if e > _ERR_MAX_MN:
            e = _ERR_MAX_MN
        elif e < -_ERR_MAX_MN:
            e = -_ERR_MAX_MN
        self.e = e
        p = (self.kp * e) // 1000
        i_top = self.u_max << _Q
        u = p + (self.i_q10 >> _Q)
        # Conditional integration: skip when saturated and the error would push further out.
        if not ((u >= self.u_max and e > 0) or (u <= 0 and e < 0)):
            i = self.i_q10 + ((e * self.ki_step_q16) >> (16 - _Q))
            if i < 0:
                i = 0
            elif i > i_top:
                i = i_top
            self.i_q10 = i
            u = p + (i >> _Q)
        if u < 0:
            u = 0
        elif u > self.u_max:
            u = self.u_max
        self.u = u
        return u



# ---------------------------------------------------------------------------------------------------------
# ctl = 1: two-degree-of-freedom PI with a short integral time and a quiet hold phase (issue 15).

_I_SPAN_Q10 = const(268435456)  # I may range over +-4 full scales (262144 duty_u16, Q10): setpoint
                                # weighting moves the P term by up to Kp * target
_EF_SHIFT = const(3)            # error low-pass for the quiet-hold decision: alpha 1/8 per step (~40 ms)
_QUIET_BAND_MN = const(120)     # quiet hold once |filtered error| <= 120 mN ...
_QUIET_STEPS = const(20)        # ... for 20 steps (100 ms)
_QUIET_EXIT_MN = const(300)     # full gains again once |filtered error| > 300 mN ...
_QUIET_EXIT_STEPS = const(8)    # ... for 8 steps (40 ms: a disturbance, not one FSR noise excursion)


class PI2:
    """Two-degree-of-freedom PI (param ``ctl`` 1), positional, sampled at T = config.CONTROL_PERIOD_US:

        e_k  = clamp(r - y, +-ERR_MAX_MN)                              [mN]  (r = target, y = F_c)
        P_k  = Kp * clamp(b r / 100 - y, +-ERR_MAX_MN) / 1000          [duty_u16]  setpoint weight b %
        I_k  = I_(k-1) + Kp T / Ti * e_k / 1000                        [duty_u16, kept in Q10]
        u_k  = clamp(P_k + I_k, 0, u_max)

    Setpoint weighting (b < 100 %) takes (most of) the proportional kick out of a target change: the new
    target enters through the integral (time Ti) while the measured force goes through the full Kp, so a
    step is followed without the overshoot the kick gives on a stiff object; disturbances see the full PI.
    Ti in ms. The thesis's Ki 1.5 is read here per 10 ms sample (it ran at 100 Hz, and its 0.4-1 s
    settling needs that reading): Ti = Kp / Ki = 10 / 1.5 * 10 ms = 67 ms (read per second it is 6.7 s,
    the ctl 0 default, which settles in ~10 s on the simulated hand).

    Quiet hold: once the error, low-passed over ~40 ms (``ef``), stayed within _QUIET_BAND_MN for
    _QUIET_STEPS steps, Kp and the integral gain are scaled by hold_pct % (the P term feeds the FSR's
    ~0.15 N noise straight into the valve; a slower loop holds a steadier duty). A new target, or ``ef``
    beyond _QUIET_EXIT_MN for _QUIET_EXIT_STEPS steps, restores the full gains. Every gain change moves I so that the output
    does not jump (bumpless), also a `set` while holding.

    Anti-windup: conditional integration (no integration that would push a saturated output further),
    I clamped to +-4 full scales. Integer ranges (all < 2**30): |b r / 100 - y| <= ERR_MAX_MN and kp <=
    GAIN_MAX = 20000 give |kp * ep| <= 1e9; ki_step_q12 = Kp T 4096 / (Ti 1e6) <= 20480 for Ti >=
    config.TI_MIN_MS = 20 ms, so |e * ki_step_q12| <= 1.03e9; |I| in Q10 <= 2**28. Allocation-free.
    """

    def __init__(self, kp_u16_per_N=config.KP2_U16_PER_N, ti_ms=config.TI2_MS, sp_pct=config.SP2_PCT,
                 hold_pct=config.HOLD2_PCT, u_max=config.MAX_CLOSURE_U16):
        self.u_max = u_max
        self.i_q10 = 0
        self.u = 0
        self.e = 0
        self.ef = 0
        self.qn = 0
        self.quiet = 0
        self.r = 0
        self.kp_now = 0
        self.ki_now = 0
        self.sp_pct = 0
        self.set_gains(kp_u16_per_N, ti_ms, sp_pct, hold_pct)

    def set_gains(self, kp_u16_per_N, ti_ms, sp_pct, hold_pct):
        """kp 0..GAIN_MAX duty_u16/N, ti_ms TI_MIN_MS..TI_MAX_MS, sp_pct 0..100, hold_pct 1..100 (the `set`
        command checks the ranges). Bumpless: I absorbs the change of the P term."""
        p_old = self._p(self.kp_now)
        self.kp = kp_u16_per_N
        self.sp_pct = sp_pct
        # Kp T / Ti per mN in Q12: kp [u16/N] * (T / 1000) [ms] * 4096 / (Ti [ms] * 1000 [mN/N])
        self.ki_step_q12 = sensors.mul_div(kp_u16_per_N * (config.CONTROL_PERIOD_US // 1000), 4096,
                                           ti_ms * 1000)
        self.kp_hold = (kp_u16_per_N * hold_pct) // 100
        self.ki_hold_q12 = (self.ki_step_q12 * hold_pct) // 100
        self._gains(self.quiet, p_old)

    def _ep(self, y):
        ep = (self.sp_pct * self.r) // 100 - y
        if ep > _ERR_MAX_MN:
            return _ERR_MAX_MN
        if ep < -_ERR_MAX_MN:
            return -_ERR_MAX_MN
        return ep

    def _p(self, kp):
        """The P term at the low-passed force (r - ef), for bumpless gain changes: one noisy sample would
        leave its noise in I. |result| <= 1e6 duty_u16."""
        return (kp * self._ep(self.r - self.ef)) // 1000

    def _gains(self, quiet, p_old):
        """Switch to the full (quiet 0) or hold (1) gains; I takes up p_old - the new P term (bumpless)."""
        kp = self.kp_hold if quiet else self.kp
        d = p_old - self._p(kp)
        if d > 262144:
            d = 262144
        elif d < -262144:
            d = -262144
        self._set_i(self.i_q10 + (d << _Q))
        self.kp_now = kp
        self.ki_now = self.ki_hold_q12 if quiet else self.ki_step_q12
        self.quiet = quiet
        self.qn = 0

    def _set_i(self, i):
        if i > _I_SPAN_Q10:
            i = _I_SPAN_Q10
        elif i < -_I_SPAN_Q10:
            i = -_I_SPAN_Q10
        self.i_q10 = i

    def reset(self, u0):
        """Thesis-style start (I = u0): the first output adds Kp (b r - y) to the duty reached."""
        if u0 < 0:
            u0 = 0
        if u0 > self.u_max:
            u0 = self.u_max
        self.i_q10 = u0 << _Q
        self.u = u0
        self.e = 0
        self.ef = 0
        self.qn = 0
        self.quiet = 0
        self.kp_now = self.kp
        self.ki_now = self.ki_step_q12

    def reset_bumpless(self, u0, target_mN, fc_mN):
        """Start so that the first output equals u0 (I = u0 - P): no jump at the approach -> force switch or
        at a change of controller while holding."""
        self.reset(u0)
        self.r = target_mN
        self.e = target_mN - fc_mN
        self.ef = self.e
        self._set_i((self.u << _Q) - (((self.kp * self._ep(fc_mN)) // 1000) << _Q))

    def update(self, target_mN, fc_mN):
        """One step: returns the duty_u16 command 0..u_max."""
        e = target_mN - fc_mN
        if e > _ERR_MAX_MN:
            e = _ERR_MAX_MN
        elif e < -_ERR_MAX_MN:
            e = -_ERR_MAX_MN
        self.e = e
        ef = self.ef + ((e - self.ef) >> _EF_SHIFT)
        self.ef = ef
        if ef < 0:
            ef = -ef
        if target_mN != self.r:
            # a new target: full gains (bumpless with the old target's P term), then follow the new one
            if self.quiet:
                self._gains(0, self._p(self.kp_now))
            self.qn = 0
            self.r = target_mN
        elif self.quiet:
            if ef > _QUIET_EXIT_MN:
                self.qn += 1
                if self.qn >= _QUIET_EXIT_STEPS:
                    self._gains(0, self._p(self.kp_now))
            else:
                self.qn = 0
        elif ef <= _QUIET_BAND_MN:
            self.qn += 1
            if self.qn >= _QUIET_STEPS:
                self._gains(1, self._p(self.kp_now))
        else:
            self.qn = 0
        p = (self.kp_now * self._ep(fc_mN)) // 1000
        u = p + (self.i_q10 >> _Q)
        # Conditional integration: skip when saturated and the error would push further out.
        if not ((u >= self.u_max and e > 0) or (u <= 0 and e < 0)):
            self._set_i(self.i_q10 + ((e * self.ki_now) >> (12 - _Q)))
            u = p + (self.i_q10 >> _Q)
        if u < 0:
            u = 0
        elif u > self.u_max:
            u = self.u_max
        self.u = u
        return u
