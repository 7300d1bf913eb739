# SPDX-License-Identifier: MIT
"""ctl 2 (pi.py's docstring: feedforward + PI trim, issue 15): its step (``update``: the viper twin of
_native_ff.py where the port has one, else ``update_ref``), and its rare work: set the parameters, start the
plant model at contact, move the feedforward at a new target, re-identify the plant slope once settled,
hand the duty back to the integral when another controller takes over.

Functions of the PI object ``c`` (pi.PI), its ctl 2 state in ``c.ff`` (array('i'), layout _FF_* below); ``c.fx``
is this module (pi.py and the kernels call c.fx.*). Loaded by the first ``PI.set_ff`` only, so a hand that
never selects ctl 2 keeps this code and that state off its heap. No float; allocation-free after set_ff.

Integer ranges: |h * d| <= H_MAX * 50000 = 1e9 (d clamped to +-50 N); (u - uz) * 1000 <= 6e8 (u within the
PI's +-4 full scales); the pulse increment (u - ub) * kick <= 65535 * 400 before its Q4 shift, the pulse
clamped to +-LK_MAX (2**22): all < 2**30.
"""
from softhand_shared import const

from . import config

# The layout of c.ff: feedforward duty (duty_u16), fill / vent pulse (Q4 duty_u16), reference model (Q4 mN),
# zero-force duty (duty_u16; -1 unknown, -2 taken at the next step), plant slope and its nominal value
# (duty_u16 per N), time constant (ms), pulse (%), the gains before normalisation (kp duty_u16/N, Ti ms,
# hold %). = pi._FF_RM and _native_ff._FF_* (tests/board/vm/check_pi.py checks them)
_FF_UFF = const(0)
_FF_LK = const(1)
_FF_RM = const(2)
_FF_UZ = const(3)
_FF_H = const(4)
_FF_HNOM = const(5)
_FF_TAU = const(6)
_FF_KICK = const(7)
_FF_KP = const(8)
_FF_TI = const(9)
_FF_HOLD = const(10)
_FF_N = const(11)
_ERR_MAX_MN = const(50000)      # = pi._ERR_MAX_MN
_Q = const(10)                  # = pi._Q

_CONTROL_PERIOD_MS = const(5)   # = config.CONTROL_PERIOD_MS
_H_MAX = const(20000)           # largest plant slope h, duty_u16 per N (30 % per N) = params' ff_h range
_H_DEFAULT = const(4500)        # the nominal slope when param ff_h is 0: ~6.9 %/N, the simulated can (DESIGN)
_LEARN_MIN_MN = const(300)      # the secant is taken only at forces of at least 0.3 N
_LK_MAX = const(4194304)        # fill/vent pulse clamp, Q4 duty_u16 (4 full scales)


def set_ff(c, kp_u16_per_N, ti_ms, hold_pct, h_u16_per_N, tau_ms, kick_pct):
    """pi.PI.set_ff: the parameters; the identified slope restarts at the nominal one (a new object at the
    next contact). From ctl 0 / 1 while holding the integral keeps the duty and there is no plant model
    (no zero-force duty) until the next contact: the slope is used, not re-identified."""
    p_old = c._p(c.kp_now)
    if c.ff is None:
        c.ff = config.int_array(_FF_N)
    f = c.ff
    if h_u16_per_N <= 0:
        h_u16_per_N = _H_DEFAULT
    if c.ctl != 2:
        f[_FF_UFF] = 0
        f[_FF_LK] = 0
        f[_FF_RM] = (c.r - c.ef) << 4
        f[_FF_UZ] = -1
    c.ctl = 2
    c.sp_pct = 100
    f[_FF_KP] = kp_u16_per_N
    f[_FF_TI] = ti_ms
    f[_FF_HOLD] = hold_pct
    f[_FF_HNOM] = h_u16_per_N
    f[_FF_H] = h_u16_per_N
    f[_FF_TAU] = tau_ms
    f[_FF_KICK] = kick_pct
    c._set_gains(kp_u16_per_N, ti_ms, hold_pct)
    c._gains(c.quiet, p_old)


def leave(c):
    """Leaving ctl 2 (set_thesis / set_2dof): the feedforward duty and the pulse go into I (bumpless; the
    PI's _gains clamps it)."""
    f = c.ff
    c.i_q10 += (f[_FF_UFF] + (f[_FF_LK] >> 4)) << _Q
    f[_FF_UFF] = 0
    f[_FF_LK] = 0


def start(c):
    """PI.reset (a contact): no feedforward yet, the model starts at the next step (retarget)."""
    f = c.ff
    f[_FF_UFF] = 0
    f[_FF_LK] = 0
    f[_FF_UZ] = -2


def learn(c):
    """Settled (the quiet hold starts): h = the secant (duty now - uz) / F_filtered, within 1/8..8x the
    nominal; Kp and Ki scale with h / h_nom, so the loop gain is the same on a woolly hat as on a can."""
    f = c.ff
    y = c.r - c.ef
    uz = f[_FF_UZ]
    if uz < 0 or y < _LEARN_MIN_MN:
        return
    h = ((f[_FF_UFF] + (c.i_q10 >> _Q) - uz) * 1000) // y
    hn = f[_FF_HNOM]
    lo = hn >> 3
    hi = hn << 3
    if hi > _H_MAX:
        hi = _H_MAX
    if lo < 1:
        lo = 1
    h = lo if h < lo else (hi if h > hi else h)
    f[_FF_H] = h
    kp = (f[_FF_KP] * h) // hn
    c._set_gains(kp if kp < config.GAIN_MAX else config.GAIN_MAX, f[_FF_TI], f[_FF_HOLD])


def retarget(c, target_mN, fc_mN):
    """A new target, or the first step after contact: the feedforward duty uff = u + h (r - F), a pulse of
    kick % of the move, the integral folded into uff, the filtered error re-based on the new target, full
    gains. At contact the model starts: uz = u0 - h F_c (the approach ramps slowly: the duty reached is the
    static duty of the touch) and the reference model at F_c."""
    f = c.ff
    h = f[_FF_H]
    if f[_FF_UZ] == -2:
        y = fc_mN
        if y > _ERR_MAX_MN:
            y = _ERR_MAX_MN
        elif y < -_ERR_MAX_MN:
            y = -_ERR_MAX_MN
        ub = c.u
        uz = ub - (h * y) // 1000
        f[_FF_UZ] = uz if uz > 0 else 0
        f[_FF_RM] = y << 4
        c.ef = c.r - y
    else:
        y = c.r - c.ef
        ub = f[_FF_UFF] + (c.i_q10 >> _Q)     # the static duty: the decaying pulse stays apart
    d = target_mN - y
    if d > _ERR_MAX_MN:
        d = _ERR_MAX_MN
    elif d < -_ERR_MAX_MN:
        d = -_ERR_MAX_MN
    u = ub + (h * d) // 1000
    if u < 0:
        u = 0
    elif u > c.u_max:
        u = c.u_max
    lk = f[_FF_LK] + ((((u - ub) * f[_FF_KICK]) // 100) << 4)
    f[_FF_LK] = -_LK_MAX if lk < -_LK_MAX else (_LK_MAX if lk > _LK_MAX else lk)
    f[_FF_UFF] = u
    c.i_q10 = 0
    c.ef += target_mN - c.r
    c.kp_now = c.kp
    c.ki_now = c.ki_step
    c.quiet = 0
    c.qn = 0


def update_ref(c, target_mN, fc_mN):
    """ctl 2's step -> duty_u16 0..u_max. The reference; ``update`` is _native_ff.ff_update, its machine-code
    twin, where the port has viper (tests/test_fw_native_ctl.py proves them identical). As pi.PI.update_py
    (the error, its low-pass and the quiet phase: PI._phase), with the PI acting on rm - F_c on top of the
    feedforward duty and the decaying pulse."""
    e = target_mN - fc_mN
    if e > _ERR_MAX_MN:
        e = _ERR_MAX_MN
    elif e < -_ERR_MAX_MN:
        e = -_ERR_MAX_MN
    c.e = e
    f = c.ff
    if target_mN != c.r or f[_FF_UZ] == -2:
        retarget(c, target_mN, fc_mN)
    c._phase(target_mN, e)
    # reference model and pulse decay, time constant ff_tau (T = 5 ms per step)
    f[_FF_RM] += (((target_mN << 4) - f[_FF_RM]) * _CONTROL_PERIOD_MS) // f[_FF_TAU]
    f[_FF_LK] -= (f[_FF_LK] * _CONTROL_PERIOD_MS) // f[_FF_TAU]
    ep = c._ep(fc_mN)
    p = (c.kp_now * ep) // 1000 + f[_FF_UFF] + (f[_FF_LK] >> 4)
    u = p + (c.i_q10 >> _Q)
    # conditional integration on the trim error, I in +-4 full scales (PI._set_i)
    if not ((u >= c.u_max and ep > 0) or (u <= 0 and ep < 0)):
        c._set_i(c.i_q10 + ((ep * c.ki_now) >> (12 - _Q)))
        u = p + (c.i_q10 >> _Q)
    if u < 0:
        u = 0
    elif u > c.u_max:
        u = c.u_max
    c.u = u
    return u


try:
    from ._native_ff import ff_update as update
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    update = update_ref  # no native emitter (CircuitPython, CPython)
else:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del update_ref
