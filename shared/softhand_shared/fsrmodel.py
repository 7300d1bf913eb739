# SPDX-License-Identifier: MIT
"""The strip FSR's creep and unloading hysteresis, inverted in integer fixed point (issue 14).

The strip FSR's reading depends on its load history (Interlink datasheet; plant-parameters.md): it creeps
up with the time under load, logarithmically (drift "per decade of time": creep factor 1 + c log10(1 + t_s)),
and on unloading it reads a fraction h of the recent peak too high (the envelope of the load, forgotten
with a time constant tau). ``fsr_correct`` inverts both on F_m, before F_i is subtracted (thesis eq. 3.13
F_c = F_m - F_i(theta) then holds for the true load). ONE implementation for board and host: the board runs
it every control step (softhand_fw.estx, loaded only with a calibration that has the "est" block), the host
corrects the calibration sweep with it before fitting F_i (softhand.fit.correct_fm).

Coefficients creep_q16 (c * 2**16, 0..9830), hyst_q12 (h * 2**12, 0..2048), tau_ms (100..60000): calib.py's
"est" block and its ranges.
Ranges: F_m 0..100000 mN; env / slow in q4 (<= 1.6e6); creep factor q12 4096..7616 (2**29 ms under load);
every product stays under 2**30 (F_m * 3520, q4 * dt_ms <= 50, (q4 >> 4) * 2048); tests/test_fw_ranges.py.
Allocation-free. Runs unchanged on MicroPython and CPython.
"""
from . import const

# The array ``a`` fsr_correct works in (array('i'), at least N): coefficients, then state (all zero = unprimed)
_FC_CREEP = const(0)      # creep per decade of load time, q16
_FC_HYST = const(1)       # unloading hysteresis, q12 of the envelope
_FC_TAU = const(2)        # the envelope's memory, ms
_FC_ENV = const(3)        # envelope of the creep-free slow F_m, mN q4
_FC_SLOW = const(4)       # F_m through a 40 ms first-order filter, mN q4 (noise out of the envelope)
TLOAD = const(5)          # ms under load (above the turn-on force)
_FC_CF = const(6)         # creep factor, q12 (4096 = 1)
_FC_TICK = const(7)       # ms since the creep factor was last recomputed
PRIMED = const(8)
N = const(9)
_FC_SLOW_MS = const(40)
_FC_ON_Q4 = const(3200)      # 200 mN (datasheet turn-on ~0.2 N): the creep clock runs above it
_FC_TICK_MS = const(100)     # the log10 is re-evaluated this often (it changes slowly)
_FC_TMAX_MS = const(1 << 29)
_LOG2_1000_Q12 = const(40831)  # log2_q12(1000), so that t = 0 gives exactly 0 (log2(1000) * 4096 = 40820)


def log2_q12(x):
    """log2(x) * 4096 for 1 <= x < 2**30 (error < 0.01 bit). Integer only, allocation-free."""
    k = 12
    while x >= 8192:
        x >>= 1
        k += 1
    while x < 4096:
        x <<= 1
        k -= 1
    f = x - 4096                       # mantissa - 1, q12; log2(1 + f) ~ f + 0.3466 f (1 - f)
    return (k << 12) + f + ((((f * (4096 - f)) >> 12) * 1420) >> 12)


def fsr_correct(st, fm_mN, dt_ms):
    """F_m (mN, 0..100000) with the FSR's creep and unloading hysteresis removed: the estimated true load, mN.

    st: array('i') of at least N: creep_q16, hyst_q12, hyst_tau_ms, then the state (zero = unprimed; PRIMED
    0 restarts it); dt_ms: time since the last call (1..50). With creep_q16 = hyst_q12 = 0 it returns fm_mN
    unchanged. Allocation-free."""
    if not st[PRIMED]:
        st[_FC_SLOW] = fm_mN << 4
        st[_FC_ENV] = fm_mN << 4
        st[TLOAD] = 0
        st[_FC_CF] = 4096
        st[_FC_TICK] = 0
        st[PRIMED] = 1
    s = st[_FC_SLOW]
    s += (((fm_mN << 4) - s) * dt_ms) // _FC_SLOW_MS
    st[_FC_SLOW] = s
    cf = st[_FC_CF]
    if s > _FC_ON_Q4:
        t = st[TLOAD] + dt_ms
        if t > _FC_TMAX_MS:
            t = _FC_TMAX_MS
        st[TLOAD] = t
        tick = st[_FC_TICK] + dt_ms
        if tick >= _FC_TICK_MS:
            tick = 0
            # log10(1 + t_s) in q12 = (log2(1000 + t_ms) - log2(1000)) * log10(2); 1233 / 4096 = log10(2)
            cf = 4096 + ((st[_FC_CREEP] * (((log2_q12(1000 + t) - _LOG2_1000_Q12) * 1233) >> 12)) >> 16)
            st[_FC_CF] = cf
        st[_FC_TICK] = tick
    elif cf != 4096 or st[TLOAD]:
        st[TLOAD] = 0
        st[_FC_TICK] = 0
        cf = 4096
        st[_FC_CF] = cf
    dc = cf - 4096
    fh = fm_mN - (fm_mN * dc) // cf                      # creep removed (fm / cf)
    sh = s - ((((s >> 4) * dc) // cf) << 4)
    env = st[_FC_ENV]
    env -= (env * dt_ms) // st[_FC_TAU]
    if sh > env:
        env = sh
    st[_FC_ENV] = env
    h = st[_FC_HYST]
    if h:
        # reading = L + h (E - L)  =>  L = reading - h / (1 - h) * (E - reading); E from the slow signal
        fh -= (((env - sh) >> 4) * h) // (4096 - h)
    return fh
