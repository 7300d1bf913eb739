# SPDX-License-Identifier: MIT
"""Viper (machine-code) twins of issue 14's per-sample work (softhand_fw.estx), for ports with the native
emitter (rp2, esp32), as softhand_fw._native for the thesis path.

- ``fsr_correct(st, fm_mN, dt_ms)``: softhand_shared.fsrmodel.fsr_correct (the reference, ONE implementation
  shared with the host's fit) in machine code, on the same array ``st`` (layout fsrmodel._FC_*);
- ``correct(e, dt_ms, status, press_Pa)``: estx.correct_py (the reference) in machine code;
- ``fuse(x, fc_mN, angle_cdeg, status, press_Pa)``: estx.fuse_py (est 2's pressure channel) in machine code;
- ``bands(d, fc_mN, angle_cdeg, m, target_mN, dt_ms)``: estx.bands_py (the reference) in machine code.

Imported only through ``try`` by estx.py: a port without viper refuses this module at compile time and
the references run (CircuitPython, CPython). tests/board/vm/check__native_est.py proves each kernel
bit-identical to its reference over many random inputs on the MicroPython VM. Same operations on the same
values as the references, so every intermediate stays within their +-2**30 (tests/test_fw_ranges.py). Constants
outside 0..65535 are formed at run time (ARMv6-M frozen code: softhand_shared/_native.py's docstring);
viper's ``//`` is floor division, as Python's. Allocation-free.
"""
import micropython
from micropython import const

# = softhand_shared.fsrmodel._FC_* and estx._X_* (viper needs compile-time ints; check__native_est.py
# checks they match)
_FC_CREEP = const(0)
_FC_HYST = const(1)
_FC_TAU = const(2)
_FC_ENV = const(3)
_FC_SLOW = const(4)
_FC_TLOAD = const(5)
_FC_CF = const(6)
_FC_TICK = const(7)
_FC_PRIMED = const(8)
_FC_SLOW_MS = const(40)
_FC_ON_Q4 = const(3200)
_FC_TICK_MS = const(100)
_LOG2_1000_Q12 = const(40831)
_X_FCQ = const(9)
_X_FMC = const(16)
_HOLD_SHIFT = const(3)
_X_NBANDS = const(11)
_X_CUSUM_K = const(12)
_X_CUSUM_H = const(13)
_X_CUSUM = const(14)
_X_FIRED = const(15)
_X_EDGES = const(31)
_X_SEL = const(10)
_X_FSTEP = const(47)
_X_FN = const(48)
_X_FREE = const(49)
_X_DLQ = const(57)
_X_PST = const(58)
_X_DLC = const(59)
_X_FCC = const(60)
_X_A = const(61)
_X_NH = const(62)
_X_CQ = const(63)
_ST_MOVING = const(1)
_ST_CONTACT = const(2)
_ST_HOLDING = const(3)
_FUSE_MIN_PA = const(2000)
_FUSE_MIN_DL = const(200)
_FUSE_A_MIN = const(26)
_FUSE_A_MAX = const(2560)
_FUSE_NH_MAX = const(4096)


@micropython.viper
def log2_q12(x: int) -> int:
    """fsrmodel.log2_q12 in machine code (1 <= x < 2**30)."""
    k = 12
    while x >= 8192:
        x = x >> 1
        k += 1
    while x < 4096:
        x = x << 1
        k -= 1
    f = x - 4096
    return (k << 12) + f + ((((f * (4096 - f)) >> 12) * 1420) >> 12)


@micropython.viper
def fsr_correct(st, fm_mN: int, dt_ms: int) -> int:
    """fsrmodel.fsr_correct in machine code: F_m (mN) with the FSR's creep and unloading hysteresis removed."""
    a = ptr32(st)
    sb = 1
    sb = sb << 31                       # sign bit: a 64-bit port loads int32 items zero-extended
    if int(a[_FC_PRIMED]) == 0:
        a[_FC_SLOW] = fm_mN << 4
        a[_FC_ENV] = fm_mN << 4
        a[_FC_TLOAD] = 0
        a[_FC_CF] = 4096
        a[_FC_TICK] = 0
        a[_FC_PRIMED] = 1
    s = (int(a[_FC_SLOW]) ^ sb) - sb
    s += (((fm_mN << 4) - s) * dt_ms) // _FC_SLOW_MS
    a[_FC_SLOW] = s
    cf = int(a[_FC_CF])                 # 4096..7616, like the other coefficients and counters: >= 0
    if s > _FC_ON_Q4:
        tmax = 1
        tmax = tmax << 29               # fsrmodel._FC_TMAX_MS
        t = int(a[_FC_TLOAD]) + dt_ms
        if t > tmax:
            t = tmax
        a[_FC_TLOAD] = t
        tick = int(a[_FC_TICK]) + dt_ms
        if tick >= _FC_TICK_MS:
            tick = 0
            cf = 4096 + ((int(a[_FC_CREEP]) * (((int(log2_q12(1000 + t)) - _LOG2_1000_Q12) * 1233) >> 12)) >> 16)
            a[_FC_CF] = cf
        a[_FC_TICK] = tick
    elif cf != 4096 or int(a[_FC_TLOAD]) != 0:
        a[_FC_TLOAD] = 0
        a[_FC_TICK] = 0
        cf = 4096
        a[_FC_CF] = cf
    dc = cf - 4096
    fh = fm_mN - (fm_mN * dc) // cf
    sh = s - ((((s >> 4) * dc) // cf) << 4)
    env = (int(a[_FC_ENV]) ^ sb) - sb
    env -= (env * dt_ms) // int(a[_FC_TAU])
    if sh > env:
        env = sh
    a[_FC_ENV] = env
    h = int(a[_FC_HYST])
    if h != 0:
        fh -= (((env - sh) >> 4) * h) // (4096 - h)
    return fh


@micropython.viper
def fuse(x, fc_mN: int, angle_cdeg: int, status: int, press_Pa: int) -> int:
    """estx.fuse_py in machine code: est 2's pressure channel; -> the F_c to use."""
    a = ptr32(x)
    sb = 1
    sb = sb << 31
    st = int(a[_X_FSTEP])
    n = int(a[_X_FN])
    p = press_Pa if press_Pa > 0 else 0
    k = p // st
    if k > n - 2:
        k = n - 2
    f = p - k * st
    if f > 2 * st:
        f = 2 * st
    f0 = (int(a[_X_FREE + k]) ^ sb) - sb
    f1 = (int(a[_X_FREE + k + 1]) ^ sb) - sb
    dl = f0 + ((f1 - f0) * f) // st - angle_cdeg
    pst = int(a[_X_PST])
    q = dl << 4
    if pst != 0:
        q = (int(a[_X_DLQ]) ^ sb) - sb
        q += ((dl << 4) - q) >> 2
    a[_X_DLQ] = q
    d = q >> 4
    a[_X_PST] = status + 1
    if status == _ST_CONTACT:
        if pst == _ST_MOVING + 1:
            a[_X_DLC] = d
            a[_X_FCC] = fc_mN
            a[_X_A] = 0 if p > _FUSE_MIN_PA else -1
        return fc_mN
    if status != _ST_HOLDING:
        return fc_mN
    if pst != _ST_HOLDING + 1:
        a[_X_NH] = 0
        if int(a[_X_A]) == 0:
            g = -1
            dd = d - ((int(a[_X_DLC]) ^ sb) - sb)
            if dd >= _FUSE_MIN_DL:
                g = ((fc_mN - ((int(a[_X_FCC]) ^ sb) - sb)) << 8) // dd
                if g < _FUSE_A_MIN or g > _FUSE_A_MAX:
                    g = -1
            a[_X_A] = g
    g = (int(a[_X_A]) ^ sb) - sb
    if g <= 0:
        return fc_mN
    fp = (g * d) >> 8
    nh = int(a[_X_NH])
    if nh < _FUSE_NH_MAX:
        nh += 1
        a[_X_NH] = nh
    c = (fc_mN - fp) << 4
    if nh > 1:
        cq = (int(a[_X_CQ]) ^ sb) - sb
        c = cq + (c - cq) // nh
    a[_X_CQ] = c
    return fp + (c >> 4)


@micropython.viper
def correct(e, dt_ms: int, status: int, press_Pa: int):
    """estx.correct_py in machine code: ext[X_FMC] the corrected F_m, e.fc_mN = it - F_i (est 2: fused with the
    pressure channel), low-passed while ``status`` is HOLDING."""
    x = e.model.ext
    a = ptr32(x)
    fmc = int(fsr_correct(x, int(e.fm_mN), dt_ms))
    a[_X_FMC] = fmc
    fc = fmc - int(e.fi_mN)
    if int(a[_X_SEL]) > 1 and int(a[_X_FSTEP]) > 0:
        fc = int(fuse(x, fc, int(e.angle_cdeg), status, press_Pa))
    sb = 1
    sb = sb << 31
    if status == _ST_HOLDING:
        q = (int(a[_X_FCQ]) ^ sb) - sb
        q += ((fc << 4) - q) >> _HOLD_SHIFT
    else:
        q = fc << 4
    a[_X_FCQ] = q
    e.fc_mN = q >> 4


@micropython.viper
def bands(d, fc_mN: int, angle_cdeg: int, m, target_mN: int, dt_ms: int) -> int:
    """estx.bands_py in machine code: the band's threshold into d.update(), then the CUSUM; -> 1 at contact."""
    b = ptr32(m.ext)
    sb = 1
    sb = sb << 31
    n = int(b[_X_NBANDS]) + _X_EDGES - 1
    i = _X_EDGES
    while i < n and angle_cdeg >= (int(b[i]) ^ sb) - sb:
        i += 1
    if int(d.update(fc_mN, (int(b[i + 8]) ^ sb) - sb, target_mN, dt_ms)):
        b[_X_FIRED] = 2
        return 1
    base = int(d.base_mN)
    x = fc_mN - base if base > 0 else fc_mN
    s = ((int(b[_X_CUSUM]) ^ sb) - sb) + (x - ((int(b[_X_CUSUM_K]) ^ sb) - sb)) * dt_ms
    cap = 1
    cap = cap << 28                     # estx._CUSUM_CAP
    if s < 0:
        s = 0
    elif s > cap:
        s = cap
    b[_X_CUSUM] = s
    if s > ((int(b[_X_CUSUM_H]) ^ sb) - sb) * 1000:
        b[_X_FIRED] = 3
        d.contact = 1
        d.low_ms = 0
        return 1
    return 0
