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
precomputed as ki_step_q18 = ki * T * 2**18 / 10**9 (983 -> 1288, 0.04 % quantisation), so with ki <= 10000,
|e * ki_step_q18| <= 50000 * 13107 < 2**30, and I in Q10 is at most 65535 * 1024 < 2**26. Allocation-free.
"""
from softhand_shared import const, sensors

from . import config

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
        # ki [u16/(N s)] * T [us] / 1e6 [s/us] / 1000 [mN/N] * 2**18 = ki * T * 4096 / 15625000, formed by
        # sensors.mul_div so even this one-off product stays a small int (ki * T <= 5e7).
        self.ki_step_q18 = sensors.mul_div(ki_u16_per_Ns * config.CONTROL_PERIOD_US, 4096, 15625000)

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
            i = self.i_q10 + ((e * self.ki_step_q18) >> (18 - _Q))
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
