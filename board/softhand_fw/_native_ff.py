# SPDX-License-Identifier: MIT
"""Viper (machine-code) twin of pi_ff.update_ref: ctl 2's PI step (feedforward + PI trim, issue 15).

Loaded by pi_ff.py only, i.e. with the first ``set ctl 2``: its machine code stays off the heap of a hand
that never selects ctl 2 (tests/test_fw_heap.py). Same operations on the same values as the reference
(every intermediate within its +-2**30, pi_ff.py's docstring); the rare work (a new target, the contact,
the gain switches of the quiet phase) calls pi_ff's and the PI's own Python functions: one implementation.
tests/test_fw_native_ctl.py runs both side by side and compares every output and field. Constants outside
0..65535 that are not an 8-bit value shifted are formed at run time (ARMv6-M literal words: _native.py's
docstring). Allocation-free.
"""
import micropython
from micropython import const

# = pi.py / pi_ff.py (inlined: viper needs compile-time ints)
_ERR_MAX_MN = const(50000)
_EF_SHIFT = const(3)
_QUIET_BAND_MN = const(120)
_QUIET_STEPS = const(20)
_QUIET_EXIT_MN = const(300)
_QUIET_EXIT_STEPS = const(8)
_Q = const(10)
_I_SPAN_Q10 = const(268435456)  # 1 << 28: an 8-bit value shifted (loads without a literal word)
_CONTROL_PERIOD_MS = const(5)
_FF_UFF = const(0)              # = pi._FF_* (the PI's ctl 2 state array)
_FF_LK = const(1)
_FF_RM = const(2)
_FF_UZ = const(3)
_FF_TAU = const(6)


@micropython.viper
def ff_update(pi, target_mN: int, fc_mN: int) -> int:
    """pi_ff.update_ref in machine code: one ctl 2 step -> duty_u16 0..u_max."""
    e = target_mN - fc_mN
    if e > _ERR_MAX_MN:
        e = _ERR_MAX_MN
    elif e < 0 - _ERR_MAX_MN:
        e = 0 - _ERR_MAX_MN
    pi.e = e
    ff = ptr32(pi.ff)
    sb = 1
    sb = sb << 31                        # sign bit: a 64-bit port loads int32 items zero-extended
    if target_mN != int(pi.r) or (ff[_FF_UZ] ^ sb) - sb + 2 == 0:   # a new target, or uz -2: just reset
        pi.fx.retarget(pi, target_mN, fc_mN)
    ef0 = int(pi.ef)                     # PI._phase
    ef = ef0 + ((e - ef0) >> _EF_SHIFT)
    pi.ef = ef
    if ef < 0:
        ef = 0 - ef
    if target_mN != int(pi.r):
        if int(pi.quiet):
            pi._gains(0, pi._p(pi.kp_now))
        pi.qn = 0
        pi.r = target_mN
    elif int(pi.quiet):
        if ef > _QUIET_EXIT_MN:
            qn = int(pi.qn) + 1
            pi.qn = qn
            if qn >= _QUIET_EXIT_STEPS:
                pi._gains(0, pi._p(pi.kp_now))
        else:
            pi.qn = 0
    elif int(pi.kp_hold) != int(pi.kp) or int(pi.ki_hold) != int(pi.ki_step):
        if ef <= _QUIET_BAND_MN:
            qn = int(pi.qn) + 1
            pi.qn = qn
            if qn >= _QUIET_STEPS:
                pi._gains(1, pi._p(pi.kp_now))
        else:
            pi.qn = 0
    tau = ff[_FF_TAU]                    # reference model and pulse decay (T = 5 ms)
    rm = (ff[_FF_RM] ^ sb) - sb
    rm += (((target_mN << 4) - rm) * _CONTROL_PERIOD_MS) // tau
    ff[_FF_RM] = rm
    lk = (ff[_FF_LK] ^ sb) - sb
    lk -= (lk * _CONTROL_PERIOD_MS) // tau
    ff[_FF_LK] = lk
    ep = (rm >> 4) - fc_mN               # PI._ep
    if ep > _ERR_MAX_MN:
        ep = _ERR_MAX_MN
    elif ep < 0 - _ERR_MAX_MN:
        ep = 0 - _ERR_MAX_MN
    p = (int(pi.kp_now) * ep) // 1000 + ff[_FF_UFF] + (lk >> 4)
    iq = int(pi.i_q10)
    u = p + (iq >> _Q)
    umax = int(pi.u_max)
    if not ((u >= umax and ep > 0) or (u <= 0 and ep < 0)):
        i = iq + ((ep * int(pi.ki_now)) >> 2)     # Q12 Ki_step -> Q10 I
        if i < 0 - _I_SPAN_Q10:                   # PI._set_i (ctl != 0)
            i = 0 - _I_SPAN_Q10
        elif i > _I_SPAN_Q10:
            i = _I_SPAN_Q10
        pi.i_q10 = i
        u = p + (i >> _Q)
    if u < 0:
        u = 0
    elif u > umax:
        u = umax
    pi.u = u
    return u
