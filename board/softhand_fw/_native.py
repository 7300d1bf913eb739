# SPDX-License-Identifier: MIT
"""Viper (machine-code) twins of the firmware's per-finger checks and the telemetry fill, for ports with the
native emitter (rp2, esp32: as softhand_shared._native, see DESIGN "Native code").

Imported only through ``try`` (diagnostics.py, limits.py, telemetry.py): a port without viper refuses this
module at compile time and the Python functions, the references, run instead. tests/test_fw_native.py
runs whole control steps both ways on the VM and compares every output. Same operations on the same values
as the references, so every intermediate stays within their +-2**30. Allocation-free.
"""
import micropython
from micropython import const

# The stage modules delete their pure-Python references once these kernels are in place: on this port
# the references' bytecode would only take heap (the tests set this to True before importing the stages,
# to compare the two).
KEEP_REFERENCES = False

# = protocol.STATE_* / FAULT_* and the stage constants of diagnostics.py / limits.py (inlined: viper needs
# compile-time ints; tests/test_fw_native.py checks they match)
_APPROACH = const(1)
_FORCE = const(2)
_SWEEP = const(5)
_MANUAL = const(6)
_FAULT_INFLATION_TIME = const(2)
_FAULT_FORCE_CEILING = const(3)
_FAULT_PRESSURE = const(4)
_FAULT_ADC_RAIL = const(5)
_FAULT_LEAK = const(8)
_FAULT_STUCK_VALVE = const(9)
_FAULT_SENSOR_STUCK = const(10)
_FAULT_NOISE = const(11)
_FAULT_CALIB = const(6)
_VALVE_MIN_DUTY_U16 = const(13763)

_NOISE_JUMP = const(4096)
_NOISE_JUMP_F = const(400)
_NOISE_HIT = const(8)
_NOISE_TRIP = const(28)
_STUCK_MS = const(1500)
_STUCK_SPAN = const(400)
_BIG_BEND = const(8000)
_FSR_SPAN = const(300)
_SAT_MS = const(3000)
_FAR_MS = const(20000)
_FSR_OPEN = const(256)
_FSR_OPEN_MS = const(100)
_FSR_OPEN_FI_MN = const(300)
_PRESS_DUTY_U16 = const(21627)
_PRESS_MS = const(1500)
_SHUT_PA = const(2000)
_LEAK_PA = const(8000)
_VENT_MS = const(500)
_VENT_PA = const(15000)
_CH_BEND = const(1)
_CH_FORCE = const(2)
_CH_PRESSURE = const(3)
_CH_VALVE = const(4)
_PB = const(0)
_DB = const(3)
_NB = const(6)
_OPEN = const(9)
_BMIN = const(10)
_BMAX = const(11)
_FMIN = const(12)
_FMAX = const(13)
_SATHI = const(14)
_SATLO = const(15)
_PRESS = const(16)
_VENT = const(17)
_FOPEN = const(18)
_LAST = const(19)
_HAVE = const(20)
_CH = const(21)

_VALVE_HYST_U16 = const(1376)
_LOST_MS = const(200)
_HOLD_TOL_MN = const(100)

_RAIL_MARGIN = const(64)
_RAIL_MS = const(50)
_PRESS_RAIL_LO = const(3277)
_PRESS_RAIL_HI = const(62258)
_LIMIT_SAMPLES = const(3)
_HI = const(65471)      # 65535 - _RAIL_MARGIN


@micropython.viper
def diag_check(f, v, dt_ms: int) -> int:
    """diagnostics.check_py (the reference) in machine code: -> 0 or a fault code, channel in v[_CH]."""
    a = ptr32(v)
    sb = 1
    sb = sb << 31                       # sign bit: a 64-bit port loads int32 items zero-extended
    s = f.sense
    st = int(f.state)
    if st != (int(a[_LAST]) ^ sb) - sb or int(a[_CH]) != 0:
        a[_LAST] = st
        a[_CH] = 0
        k = 0
        while k < _LAST:                # diagnostics.reset
            a[k] = 0
            k += 1
        a[_HAVE] = 0
        a[_BMIN] = 65535
        a[_FMIN] = 65535
    b = int(s.bend_raw)
    fr = int(s.force_raw)
    pr = int(s.press_raw)
    if int(a[_HAVE]):
        i = 0
        while i < 3:
            if i == 0:
                x = b
            elif i == 1:
                x = int(s.fm_mN)
            else:
                x = pr
            if x >= 0:
                d = x - ((int(a[_PB + i]) ^ sb) - sb)
                a[_PB + i] = x
                n = (int(a[_NB + i]) ^ sb) - sb
                if n > 0:
                    n -= 1
                lim = _NOISE_JUMP_F if i == 1 else _NOISE_JUMP
                if d > lim or d < 0 - lim:
                    sg = 1 if d > 0 else -1
                    if sg == 0 - ((int(a[_DB + i]) ^ sb) - sb):
                        n += _NOISE_HIT
                    a[_DB + i] = sg
                a[_NB + i] = n
                if n >= _NOISE_TRIP:
                    a[_CH] = i + 1
                    return _FAULT_NOISE
            i += 1
    else:
        a[_PB] = b
        a[_PB + 1] = fr
        a[_PB + 2] = pr
        a[_HAVE] = 1
    duty = int(f.valve.out_u16)
    if st == _APPROACH or st == _SWEEP:
        if b < int(a[_BMIN]):
            a[_BMIN] = b
        if b > int(a[_BMAX]):
            a[_BMAX] = b
        if fr < int(a[_FMIN]):
            a[_FMIN] = fr
        if fr > int(a[_FMAX]):
            a[_FMAX] = fr
        span = int(a[_BMAX]) - int(a[_BMIN])
        if duty >= _VALVE_MIN_DUTY_U16:
            t = int(a[_OPEN]) + dt_ms
            a[_OPEN] = t
            if t >= _STUCK_MS and span < _STUCK_SPAN:
                if 0 <= pr and int(s.press_Pa) < _SHUT_PA:
                    a[_CH] = _CH_VALVE
                    return _FAULT_STUCK_VALVE
                a[_CH] = _CH_BEND
                return _FAULT_SENSOR_STUCK
        if span >= _BIG_BEND and int(a[_FMAX]) - int(a[_FMIN]) < _FSR_SPAN:
            a[_CH] = _CH_FORCE
            return _FAULT_SENSOR_STUCK
    if st == _FORCE:
        if fr <= _FSR_OPEN and (duty > 0 or int(f.est.fi_mN) >= _FSR_OPEN_FI_MN):
            t = int(a[_FOPEN]) + dt_ms
            a[_FOPEN] = t
            if t >= _FSR_OPEN_MS:
                a[_CH] = _CH_FORCE
                return _FAULT_ADC_RAIL
        else:
            a[_FOPEN] = 0
        pi = f.pi
        tol = int(f.target_mN) // 10    # finger.Finger.hold_tol_mN (config.HOLD_TOL_MN) inlined
        if tol <= _HOLD_TOL_MN:
            tol = _HOLD_TOL_MN
        e = int(pi.e)
        u = int(pi.u)
        if e > tol:
            t = int(a[_SATHI]) + dt_ms
            a[_SATHI] = t
            if t >= _FAR_MS or (u >= int(pi.u_max) and t >= _SAT_MS):
                a[_CH] = _CH_VALVE
                return _FAULT_LEAK
        else:
            a[_SATHI] = 0
        if u <= 0 and e < 0 - tol:
            t = int(a[_SATLO]) + dt_ms
            a[_SATLO] = t
            if t >= _SAT_MS:
                a[_CH] = _CH_VALVE
                return _FAULT_STUCK_VALVE
        else:
            a[_SATLO] = 0
    if pr >= 0:
        p = int(s.press_Pa)
        if duty >= _PRESS_DUTY_U16 and p < _LEAK_PA:
            t = int(a[_PRESS]) + dt_ms
            a[_PRESS] = t
            if t >= _PRESS_MS:
                a[_CH] = _CH_VALVE
                return _FAULT_STUCK_VALVE if p < _SHUT_PA else _FAULT_LEAK
        else:
            a[_PRESS] = 0
        if duty == 0 and p > _VENT_PA:
            t = int(a[_VENT]) + dt_ms
            a[_VENT] = t
            if t >= _VENT_MS:
                a[_CH] = _CH_VALVE
                return _FAULT_STUCK_VALVE
        else:
            a[_VENT] = 0
    return 0


@micropython.viper
def limits_inputs(lm, f, dt_ms: int) -> int:
    """limits.Limits.check_inputs_py (the reference) in machine code: -> 0 or a fault code (channel set)."""
    s = f.sense
    ch = 0
    b = int(s.bend_raw)
    pr = int(s.press_raw)
    if b <= _RAIL_MARGIN or b >= _HI:
        ch = _CH_BEND
    elif int(s.force_raw) >= _HI:
        ch = _CH_FORCE
    elif pr >= 0 and (pr < _PRESS_RAIL_LO or pr > _PRESS_RAIL_HI):
        ch = _CH_PRESSURE
    if ch:
        if ch != int(lm.rail_ch):
            lm.rail_ms = 0
            lm.rail_ch = ch
        t = int(lm.rail_ms) + dt_ms
        lm.rail_ms = t
        if t >= _RAIL_MS:
            lm.channel = ch
            return _FAULT_ADC_RAIL
    else:
        t = int(lm.rail_ms) - dt_ms
        if t <= 0:
            lm.rail_ms = 0
            lm.rail_ch = 0
        else:
            lm.rail_ms = t
    p = lm.params
    if pr >= 0 and int(s.press_Pa) > int(p.max_pressure_Pa):
        n = int(lm.press_n) + 1
        lm.press_n = n
        if n >= _LIMIT_SAMPLES:
            lm.channel = _CH_PRESSURE
            return _FAULT_PRESSURE
    else:
        lm.press_n = 0
    st = int(f.state)
    if (st == _APPROACH or st == _FORCE) and int(f.est.fc_mN) > int(p.ceiling_mN):
        n = int(lm.ceil_n) + 1
        lm.ceil_n = n
        if n >= _LIMIT_SAMPLES:
            lm.channel = _CH_FORCE
            return _FAULT_FORCE_CEILING
    else:
        lm.ceil_n = 0
    if (st == _APPROACH or st == _SWEEP or st == _MANUAL) and int(f.valve.out_u16) > 0:
        t = int(lm.inflate_ms) + dt_ms
        lm.inflate_ms = t
        if t > int(p.max_inflate_ms):
            lm.channel = _CH_VALVE
            return _FAULT_INFLATION_TIME
    else:
        lm.inflate_ms = 0
    return 0


@micropython.viper
def tele_fill(v, hand, seq: int, t_ms: int):
    """telemetry.fill_py (the reference) in machine code: the record's 39 ints into array('i') ``v``.
    The fault field is hand.display_fault() inlined (the latched code, else FAULT_CALIB without calibration)."""
    a = ptr32(v)
    a[0] = seq
    a[1] = t_ms
    a[2] = int(hand.state)
    fc = int(hand.fault_code)
    if fc == 0 and int(hand.calib_ok) == 0:
        fc = _FAULT_CALIB
    a[3] = fc
    a[4] = int(hand.fault_finger)
    a[5] = int(hand.preset_idx)
    fs = hand.fingers
    i = 0
    j = 6
    while i < 3:
        f = fs[i]
        e = f.est
        s = f.sense
        a[j] = int(f.state)
        a[j + 1] = int(f.status)
        a[j + 2] = int(e.angle_cdeg)
        a[j + 3] = int(e.fm_mN)
        a[j + 4] = int(e.fi_mN)
        a[j + 5] = int(e.fc_mN)
        a[j + 6] = int(f.target_mN)
        a[j + 7] = int(f.valve.out_u16)
        a[j + 8] = int(s.bend_raw)
        a[j + 9] = int(s.force_raw)
        a[j + 10] = int(s.press_raw)
        j += 11
        i += 1


@micropython.viper
def screen(f, dt_ms: int) -> int:
    """diagnostics.screen_py (the reference) in machine code: limits, then diagnostics, for one step."""
    lm = f.limits
    code = int(limits_inputs(lm, f, dt_ms))
    if code == 0:
        v = f.diag
        code = int(diag_check(f, v, dt_ms))
        a = ptr32(v)
        lm.channel = int(a[_CH])
    if code:
        return code
    a = ptr32(f.diag)
    if int(lm.rail_ch) or int(a[_FOPEN]) > 0:
        return -1
    return 0


@micropython.viper
def valve_set(vd, req_u16: int) -> int:
    """valve.ValveDriver.set_py (the reference) in machine code: request -> written duty (see valve.py)."""
    if req_u16 <= 0:
        out = 0
    elif req_u16 >= _VALVE_MIN_DUTY_U16:
        out = req_u16
    elif int(vd.on) and req_u16 >= _VALVE_MIN_DUTY_U16 - _VALVE_HYST_U16:
        out = _VALVE_MIN_DUTY_U16
    else:
        out = 0
    if out > 65535:
        out = 65535
    vd.on = 1 if out > 0 else 0
    vd.out_u16 = out
    vd.hw.duty_u16(out)
    return out


@micropython.viper
def contact_update(det, fc_mN: int, threshold_mN: int, target_mN: int, dt_ms: int) -> int:
    """contact.ContactDetector.update_py (the reference) in machine code: -> 1 once contact is established."""
    x = fc_mN
    contact = int(det.contact)
    if not contact:
        base = int(det.base_mN)
        if fc_mN < base:
            base = fc_mN
            det.base_mN = base
        if base > 0:
            x = fc_mN - base
    ns = int(det.n_samples)
    above = int(det.above)
    if x > threshold_mN:
        if above < ns:
            det.above = above + 1
            above += 1
    else:
        det.above = 0
        above = 0
    if not contact:
        if above >= ns:
            det.contact = 1
            det.low_ms = 0
            return 1
        return 0
    level = threshold_mN if threshold_mN < target_mN else target_mN
    if fc_mN < (level >> 1):
        low = int(det.low_ms)
        if low < _LOST_MS:
            low += dt_ms
            det.low_ms = low
        if low >= _LOST_MS:
            det.lost = 1
    else:
        det.low_ms = 0
        if above >= ns:
            det.lost = 0
    return contact

