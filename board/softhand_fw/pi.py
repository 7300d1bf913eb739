# SPDX-License-Identifier: MIT
"""Force controller: PI on the contact-force error (thesis eq. 3.15), in two parameterisations (param ``ctl``).

One positional PI, sampled at the fixed control period T = config.CONTROL_PERIOD_US (r = target_mN,
y = F_c in mN):

    e_k  = clamp(r - y, +-ERR_MAX_MN)                                   [mN]
    P_k  = Kp * clamp(b r / 100 - y, +-ERR_MAX_MN) / 1000               [duty_u16]  setpoint weight b %
    I_k  = I_(k-1) + Ki_step * e_k                                      [duty_u16, kept in Q10]
    u_k  = clamp(P_k + I_k, 0, u_max)                                   [duty_u16]

``set_thesis(kp, ki)`` (ctl 0): the thesis's controller as it always was here: b = 100 %, Ki in duty_u16 per
N s (thesis 5.7: Kp 10 %/N -> 6554, Ki 1.5 %/(N s) -> 983, read per second: integral time Kp/Ki = 6.7 s),
I kept in [0, u_max], no quiet phase.

``set_2dof(kp, ti_ms, sp_pct, hold_pct)`` (ctl 1, issue 15): a two-degree-of-freedom PI with the integral
time Ti in ms (Ki_step = Kp T / Ti), b = sp_pct, I in +-4 full scales (setpoint weighting moves P by up to
Kp b r) and a quiet hold phase:
- setpoint weighting (b < 100 %) takes part of the proportional kick out of a target change: the rest of
  the new target enters through the integral, the measured force goes through the full Kp, so a step
  overshoots less while disturbances still see the full PI;
- Ti: the thesis ran at 100 Hz and reports 0.4-1 s settling with Ki 1.5, which fits Ki read per 10 ms
  sample (Ti = 10 / 1.5 * 10 ms = 67 ms), not per second (6.7 s, the ctl 0 reading, ~10 s here). The
  default (config.TI2_MS) is 120 ms: 67 ms oscillates on the slower test plant (tests/fwplant.py, 150 ms
  pneumatic lag) and gains nothing measurable on the simulated hand (DESIGN "Force control");
- quiet hold: once the error, low-passed over ~40 ms (``ef``), stayed within _QUIET_BAND_MN for
  _QUIET_STEPS steps, Kp and Ki_step are scaled by hold_pct % (the P term feeds the FSR's ~0.15 N noise
  straight into the valve; a slower loop holds a steadier duty). A new target, or ``ef`` beyond
  _QUIET_EXIT_MN for _QUIET_EXIT_STEPS steps (a disturbance, not one noise excursion), restores the full
  gains. Every gain change in ctl 1, and the switch between ctl 0 and 1, moves I so that the output does not
  jump (bumpless), using P at the low-passed force (one noisy sample would leave its noise in I).

``set_ff(kp, ti_ms, hold_pct, h_u16_per_N, tau_ms, kick_pct)`` (ctl 2, issue 15; its step and rare work are
in pi_ff.py, its kernel in _native_ff.py): ctl 1's PI as a TRIM on a feedforward duty, with a reference model
instead of the setpoint weight and gains normalised by the plant:
- the plant model is a line through the zero-force duty ``uz`` with slope ``h`` (duty_u16 per N; the
  inverse of the plant gain): at contact uz = u0 - h F_c0 (the approach ramps slowly, so the duty reached
  is the static duty of the touch), h = h_u16_per_N (param ``ff_h``; 0 = pi_ff's default, the simulated
  can's slope). A new target r moves the duty at once to
  uff = u_now + h (r - F_filtered) (pi_ff.retarget: the integral is folded into uff);
- a fill / vent pulse: kick_pct % of that duty step is added on top and decays with tau_ms (the pneumatic
  charge the syringe needs; the valve's dead band below 21 % is crossed by the same pulse);
- the PI acts on rm - F_c, rm the target through a first-order reference model of time constant tau_ms,
  so it trims what the feedforward got wrong without fighting the plant's own lag;
- once settled (the quiet phase starts), h is re-identified as the secant (u_now - uz) / F and Kp, Ki
  scale with h / h_nom: force per % duty differs ~5x between a woolly hat and a can, the loop gain does not.
  The next target change uses the identified h.

Start from the approach (thesis fig. 4.9: the PI takes over the duty the ramp reached): reset(u0) sets I = u0
(the first output adds P to the duty reached at contact, thesis 5.7); reset_bumpless(u0, r, y) (param
``pi_bumpless`` 1) sets I = u0 - P so the first output is u0 plus one integral step.

Anti-windup by conditional integration: the integrator does not move further in the direction that pushes
a saturated output deeper into saturation; I itself is clamped (see above).

ctl 2: |h (r - F)| <= H_MAX * 50000 = 1e9; (u - uz) * 1000 <= 6e8; rm in Q4 mN and the pulse lk in Q4
duty_u16 (|lk| <= 2**22) times the period 5 stay far below.
Integer ranges (every intermediate < 2**30): |ep| <= 50000 and kp <= GAIN_MAX = 20000 give |kp * ep| <= 1e9.
Ki_step is Q18 in ctl 0 (ki * T * 2**18 / 10**9: 983 -> 1288, 0.04 % quantisation; <= 13107 for ki <= KI_MAX
= 10000, so ctl 0 cannot express an integral time below ~0.7 s at the thesis's Kp: ctl 1 is the fix) and Q12
in ctl 1 (kp * T * 4096 / Ti: <= 20480 for Ti >= TI_MIN_MS = 20 ms), so |e * Ki_step| <= 50000 * 20480
< 2**30; |I| in Q10 <= 2**28. Allocation-free.
"""
from softhand_shared import const, sensors

from . import config

# Constants of this stage only (named, with units; config.py holds the shared ones).
_ERR_MAX_MN = const(50000)      # the force error fed to the PI is clamped to +-50 N
_I_SPAN_Q10 = const(268435456)  # ctl 1: I in +-4 full scales (262144 duty_u16) in Q10
_EF_SHIFT = const(3)            # error low-pass for the quiet-hold decision: alpha 1/8 per step (~40 ms)
_QUIET_BAND_MN = const(120)     # quiet hold once |filtered error| <= 120 mN ...
_QUIET_STEPS = const(20)        # ... for 20 steps (100 ms)
_QUIET_EXIT_MN = const(300)     # full gains again once |filtered error| > 300 mN ...
_QUIET_EXIT_STEPS = const(8)    # ... for 8 steps (40 ms)

# ctl 2's state is an array('i') ``PI.ff``, its layout pi_ff._FF_*; here only the reference model's index
_FF_RM = const(2)

_Q = 10

try:
    from ._native_ctl import pi_update as _update
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _update = None  # no native emitter (CircuitPython, CPython): PI.update_py


class PI:
    def __init__(self, u_max=config.MAX_CLOSURE_U16):
        self.u_max = u_max
        self.i_q10 = 0
        self.u = 0
        self.e = 0
        self.ef = 0                   # low-passed error, mN
        self.qn = 0                   # steps counted towards entering / leaving the quiet phase
        self.quiet = 0
        self.r = 0                    # the target of the last step, mN
        self.ctl = 0
        self.kp = 0
        self.kp_now = 0
        self.sp_pct = 100
        self.ff = None                # ctl 2's state, array('i') (layout _FF_*), made by the first set_ff
        self.set_thesis(config.KP_U16_PER_N, config.KI_U16_PER_NS)

    def set_thesis(self, kp_u16_per_N, ki_u16_per_Ns):
        """ctl 0: kp 0..GAIN_MAX duty_u16/N, ki 0..KI_MAX duty_u16/(N s) (range-checked by `set`)."""
        p_old = self._p(self.kp_now) if self.ctl else None     # bumpless only when coming from ctl 1 / 2
        if self.ctl == 2:
            self.fx.leave(self)
        self.ctl = 0
        self.kp = kp_u16_per_N
        self.sp_pct = 100
        # ki [u16/(N s)] * T [us] / 1e6 [s/us] / 1000 [mN/N] * 2**18 = ki * T * 4096 / 15625000, formed by
        # sensors.mul_div so even this one-off product stays a small int (ki * T <= 5e7).
        self.ki_step = sensors.mul_div(ki_u16_per_Ns * config.CONTROL_PERIOD_US, 4096, 15625000)
        self.kp_hold = kp_u16_per_N
        self.ki_hold = self.ki_step
        self._gains(self.quiet, p_old)

    def set_2dof(self, kp_u16_per_N, ti_ms, sp_pct, hold_pct):
        """ctl 1: kp 0..GAIN_MAX duty_u16/N, ti_ms TI_MIN_MS..TI_MAX_MS, sp_pct 0..100, hold_pct 1..100."""
        p_old = self._p(self.kp_now)
        if self.ctl == 2:
            self.fx.leave(self)
        self.ctl = 1
        self.sp_pct = sp_pct
        self._set_gains(kp_u16_per_N, ti_ms, hold_pct)
        self._gains(self.quiet, p_old)

    def _set_gains(self, kp_u16_per_N, ti_ms, hold_pct):
        self.kp = kp_u16_per_N
        # Kp T / Ti per mN in Q12: kp [u16/N] * (T / 1000) [ms] * 4096 / (Ti [ms] * 1000 [mN/N])
        self.ki_step = sensors.mul_div(kp_u16_per_N * (config.CONTROL_PERIOD_US // 1000), 4096, ti_ms * 1000)
        self.kp_hold = (kp_u16_per_N * hold_pct) // 100
        self.ki_hold = (self.ki_step * hold_pct) // 100

    def set_ff(self, kp_u16_per_N, ti_ms, hold_pct, h_u16_per_N, tau_ms, kick_pct):
        """ctl 2: kp 0..GAIN_MAX duty_u16/N at the nominal plant slope, ti_ms TI_MIN_MS..TI_MAX_MS, hold_pct
        1..100, h_u16_per_N 0..H_MAX (the nominal slope, 0 = default), tau_ms 5..2000, kick_pct 0..400. In
        pi_ff.py, loaded by the first ctl 2, which gives this PI ``ff`` and ``fx`` (= pi_ff): the code and
        the state stay off the heap of a hand that never uses ctl 2."""
        from . import pi_ff
        self.fx = pi_ff
        pi_ff.set_ff(self, kp_u16_per_N, ti_ms, hold_pct, h_u16_per_N, tau_ms, kick_pct)

    def _ep(self, y):
        ep = ((self.ff[_FF_RM] >> 4) if self.ctl == 2 else (self.sp_pct * self.r) // 100) - y
        if ep > _ERR_MAX_MN:
            return _ERR_MAX_MN
        if ep < -_ERR_MAX_MN:
            return -_ERR_MAX_MN
        return ep

    def _p(self, kp):
        """The P term at the low-passed force (r - ef); |result| <= 1e6 duty_u16."""
        return (kp * self._ep(self.r - self.ef)) // 1000

    def _gains(self, quiet, p_old):
        """Switch to the full (quiet 0) or hold (1) gains; I takes up p_old - the new P (p_old None: no move)."""
        if quiet and self.ctl == 2:
            self.fx.learn(self)
        kp = self.kp_hold if quiet else self.kp
        if p_old is not None:
            d = p_old - self._p(kp)
            if d > 262144:
                d = 262144
            elif d < -262144:
                d = -262144
            self._set_i(self.i_q10 + (d << _Q))
        self.kp_now = kp
        self.ki_now = self.ki_hold if quiet else self.ki_step
        self.quiet = quiet
        self.qn = 0

    def _set_i(self, i):
        if self.ctl:
            lo = -_I_SPAN_Q10
            hi = _I_SPAN_Q10
        else:
            lo = 0
            hi = self.u_max << _Q
        self.i_q10 = lo if i < lo else (hi if i > hi else i)

    def reset(self, u0):
        """Start with I = u0 (thesis 5.7: the PI adds to the duty reached at contact), full gains."""
        if u0 < 0:
            u0 = 0
        if u0 > self.u_max:
            u0 = self.u_max
        self.i_q10 = u0 << _Q
        self.u = u0
        self.e = 0
        self.ef = 0
        if self.ff is not None:
            self.fx.start(self)       # ctl 2: its model starts at the next step (pi_ff)
        self._gains(0, None)

    def reset_bumpless(self, u0, target_mN, fc_mN):
        """Start so that the first output equals u0 (I = u0 - P(e0)): no proportional kick at the switch."""
        self.reset(u0)
        self.r = target_mN
        self.ef = target_mN - fc_mN
        self._set_i((u0 - (self.kp * self._ep(fc_mN)) // 1000) << _Q)

    def _phase(self, target_mN, e):
        """The error low-pass ``ef`` and the quiet-hold decision of one step (every ctl; the reference of the
        kernels' inlined copies)."""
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
        elif self.kp_hold != self.kp or self.ki_hold != self.ki_step:
            if ef <= _QUIET_BAND_MN:
                self.qn += 1
                if self.qn >= _QUIET_STEPS:
                    self._gains(1, self._p(self.kp_now))
            else:
                self.qn = 0

    def update_py(self, target_mN, fc_mN):
        """One step: returns the duty_u16 command 0..u_max. The reference; ``update`` is
        softhand_fw._native_ctl.pi_update, its machine-code twin, where the port has viper
        (tests/test_fw_native_ctl.py proves them identical)."""
        if self.ctl == 2:
            return self.fx.update_ref(self, target_mN, fc_mN)   # pi_ff.py: ctl 2's step
        e = target_mN - fc_mN
        if e > _ERR_MAX_MN:
            e = _ERR_MAX_MN
        elif e < -_ERR_MAX_MN:
            e = -_ERR_MAX_MN
        self.e = e
        self._phase(target_mN, e)
        p = (self.kp_now * self._ep(fc_mN)) // 1000
        u = p + (self.i_q10 >> _Q)
        # Conditional integration: skip when saturated and the error would push further out.
        if not ((u >= self.u_max and e > 0) or (u <= 0 and e < 0)):
            # Ki_step is Q18 in ctl 0, Q12 in ctl 1 / 2; I is Q10
            self._set_i(self.i_q10 + ((e * self.ki_now) >> ((18 - _Q) if self.ctl == 0 else (12 - _Q))))
            u = p + (self.i_q10 >> _Q)
        if u < 0:
            u = 0
        elif u > self.u_max:
            u = self.u_max
        self.u = u
        return u

    update = _update if _update is not None else update_py


if _update is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del PI.update_py               # the kernel runs instead: free the reference's bytecode
        del PI._phase                  # (its part; pi_ff then runs _native_ff's kernel, which inlines it)
