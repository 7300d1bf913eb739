# SPDX-License-Identifier: MIT
"""Viper (machine-code) twins of the control step above the per-stage kernels of _native.py: the PI update,
one finger's step (state machine, approach ramp, force loop), the hand's step and the controller's step, for
ports with the native emitter (as _native.py; DESIGN "Native code").

A module of its own so that a stage which needs only _native.py's small kernels (contact.py, limits.py,
valve.py) does not load these. Imported only through ``try`` (pi.py, finger.py, hand.py, controller.py):
without viper the Python references run. tests/test_fw_native.py runs whole control steps with every
kernel and with every reference side by side and compares all outputs. Same operations on the same values
as the references (every intermediate within their +-2**30); constants outside 0..65535 that are not an 8-bit
value shifted are formed at run time (ARMv6-M literal words: _native.py's docstring). Allocation-free.
"""
import micropython
from micropython import const

from ._native import screen, valve_set, tele_fill

# = protocol.STATE_* / STATUS_* / FAULT_* and the stage constants (inlined: viper needs compile-time ints;
# tests/test_fw_native.py checks they match)
_APPROACH = const(1)
_FORCE = const(2)
_SWEEP = const(5)
_MANUAL = const(6)
_CH_VALVE = const(4)
# pi.py and finger.py
_ERR_MAX_MN = const(50000)
_EF_SHIFT = const(3)
_QUIET_BAND_MN = const(120)
_QUIET_STEPS = const(20)
_QUIET_EXIT_MN = const(300)
_QUIET_EXIT_STEPS = const(8)
_Q = const(10)
_I_SPAN_Q10 = const(268435456)  # 1 << 28: an 8-bit value shifted (loads without a literal word)
_IDLE = const(0)
_RELEASE = const(3)
_FAULT = const(4)
_STATUS_CONTACT = const(2)
_STATUS_HOLDING = const(3)
_STATUS_NO_OBJECT = const(4)
_STATUS_LOST = const(5)
_FAULT_MAX_DUTY = const(1)
_NO_OBJECT_MS = const(1000)
_RELEASE_MS = const(1000)
_HOLD_MS = const(100)
_STIFF_DF_MN = const(300)
_STIFF_RIGID_CDEG_PER_N = const(300)
_STIFF_RIGID = const(1)
_STIFF_SOFT = const(2)
_HOLD_TOL_MN = const(100)


@micropython.viper
def pi_update(pi, target_mN: int, fc_mN: int) -> int:
    """pi.PI.update_py (the reference) in machine code: one PI step -> duty_u16 0..u_max. The rare gain
    switches of ctl 1's quiet phase call the PI's own Python methods (_gains, _p): one implementation.
    ctl 2 runs its own step (pi_ff.update, a kernel of _native_ff.py loaded with it: off the heap of a hand
    that never selects ctl 2)."""
    ctl = int(pi.ctl)
    if ctl == 2:
        return int(pi.fx.update(pi, target_mN, fc_mN))
    e = target_mN - fc_mN
    if e > _ERR_MAX_MN:
        e = _ERR_MAX_MN
    elif e < 0 - _ERR_MAX_MN:
        e = 0 - _ERR_MAX_MN
    pi.e = e
    ef0 = int(pi.ef)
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
    ep = (int(pi.sp_pct) * target_mN) // 100 - fc_mN        # PI._ep (pi.r is target_mN now)
    if ep > _ERR_MAX_MN:
        ep = _ERR_MAX_MN
    elif ep < 0 - _ERR_MAX_MN:
        ep = 0 - _ERR_MAX_MN
    p = (int(pi.kp_now) * ep) // 1000
    iq = int(pi.i_q10)
    u = p + (iq >> _Q)
    umax = int(pi.u_max)
    if not ((u >= umax and e > 0) or (u <= 0 and e < 0)):
        i = iq + ((e * int(pi.ki_now)) >> (8 if ctl == 0 else 2))    # Q18 / Q12 Ki_step -> Q10 I
        if ctl:                         # PI._set_i
            lo = 0 - _I_SPAN_Q10
            hi = _I_SPAN_Q10
        else:
            lo = 0
            hi = umax << _Q
        if i < lo:
            i = lo
        elif i > hi:
            i = hi
        pi.i_q10 = i
        u = p + (i >> _Q)
    if u < 0:
        u = 0
    elif u > umax:
        u = umax
    pi.u = u
    return u


@micropython.viper
def _force(f, e, fc: int, th: int, target: int, dt_ms: int):
    """Finger._force: contact watch, PI, HOLDING / LOST status, stiffness cue (finger_update's FORCE part;
    a function of its own: ARMv6-M jumps stay within 2 KB, see finger_update). ``e`` = f.est, ``target`` =
    f.target_mN (passed: an attribute lookup costs ~150-300 ARMv6-M instructions)."""
    det = f.det
    det.update(fc, th, target, dt_ms)
    f.req_u16 = pi_update(f.pi, target, fc)
    sts = int(f.status)
    if int(det.lost):
        if sts != _STATUS_LOST:
            f.status = _STATUS_LOST
            f.hold_ms = 0
            f.changed = 1
    else:
        err = target - fc              # = pi.e: the clamped error
        if err > _ERR_MAX_MN:
            err = _ERR_MAX_MN
        elif err < 0 - _ERR_MAX_MN:
            err = 0 - _ERR_MAX_MN
        if err < 0:
            err = 0 - err
        tol = target // 10             # Finger.hold_tol_mN
        if tol <= _HOLD_TOL_MN:
            tol = _HOLD_TOL_MN
        if err <= tol:
            hold = int(f.hold_ms)
            if hold < _HOLD_MS:
                hold += dt_ms
                f.hold_ms = hold
            if hold >= _HOLD_MS and sts != _STATUS_HOLDING:
                f.status = _STATUS_HOLDING
                f.changed = 1
        elif sts == _STATUS_LOST:
            f.hold_ms = 0
            f.status = _STATUS_CONTACT
            f.changed = 1
        elif int(f.hold_ms):           # (a store only when it changes: the same value)
            f.hold_ms = 0
    if int(f.stiffness) == 0:
        df = fc - int(f.c_fc)
        if df >= _STIFF_DF_MN:
            da = int(e.angle_cdeg) - int(f.c_angle)
            if da < 0:
                da = 0 - da
            slope = (da * 1000) // df
            f.stiff_slope = slope
            f.stiffness = _STIFF_RIGID if slope < _STIFF_RIGID_CDEG_PER_N else _STIFF_SOFT
            f.changed = 1


@micropython.viper
def _closed(f, p, e, st: int, dt_ms: int):
    """Finger._approach / _force dispatch with threshold_mN and _ramp inlined (finger_update's APPROACH
    and FORCE part). ``p`` = f.params, ``e`` = f.est."""
    idx = int(f.index)
    if idx == 0:
        th = int(p.th1_mN)
    elif idx == 1:
        th = int(p.th2_mN)
    else:
        th = int(p.th3_mN)
    if th <= 0:
        th = int(e.model.threshold_mN)
    fc = int(e.fc_mN)
    target = int(f.target_mN)
    if st == _FORCE:
        _force(f, e, fc, th, target, dt_ms)
        return
    m = e.model
    x = m.x
    if int(p.det) and x is not _NONE:    # det 1 (issue 14): estx's angle bands + CUSUM
        hit = int(x.bands(f.det, fc, e.angle_cdeg, m, target, dt_ms))
    else:
        hit = int(f.det.update(fc, th, target, dt_ms))
    if hit:
        req = int(f.req_u16)
        if int(p.pi_bumpless):
            f.pi.reset_bumpless(req, target, fc)
        else:
            f.pi.reset(req)
        f.c_angle = e.angle_cdeg
        f.c_fc = fc
        f.hold_ms = 0
        f.state = _FORCE
        f.status = _STATUS_CONTACT
        f.t_ms = 0
        f.changed = 1
        _force(f, e, fc, th, target, dt_ms)
        return
    top = int(p.max_closure_u16)
    req = int(f.req_u16)
    ramp = int(f.ramp_ms) + dt_ms
    per = int(p.ramp_period_ms)
    if ramp >= per:
        ramp -= per
        d = req + int(p.ramp_step_u16)
        req = d if d < top else top
        f.req_u16 = req
    f.ramp_ms = ramp
    if req >= top:
        t = int(f.at_max_ms) + dt_ms
        f.at_max_ms = t
        if t >= _NO_OBJECT_MS:
            f.req_u16 = 0
            f.state = _RELEASE
            f.status = _STATUS_NO_OBJECT
            f.t_ms = 0
            f.changed = 1


@micropython.viper
def finger_update(f, dt_us: int) -> int:
    """finger.Finger.update_py (the reference, with _approach, _ramp, _force, threshold_mN, hold_tol_mN and
    limits.check_output inlined) in machine code: one finger's step, in three functions (_closed, _force):
    on ARMv6-M a jump beyond 2 KB loads its offset from a literal word, which frozen code (2-byte aligned)
    misreads (a HardFault; tests/test_fw_native.py checks there is none). Sensing, estimation and contact
    run through their objects' methods (kernels where the port has them); the sweep, a fault and the PI's
    start call the finger's and the PI's own Python methods. Each object and attribute is looked up once
    (~150-300 ARMv6-M instructions per lookup on a Cortex-M0: most of the step's cost)."""
    dt_ms = dt_us // 1000
    s = f.sense
    s.read()
    e = f.est
    p = f.params
    m = e.model
    x = m.x                              # issue 14: softhand_fw.estx with a v2 calibration, else None
    est = 0
    if x is not _NONE:
        est = int(p.est)
        if est != int(m.ext[10]):        # estx.X_SEL: thesis (0) or corrected (1) F_i in use
            x.select(m, est)
    e.update(s.angle_cdeg, s.fm_mN)
    if est:
        x.correct(e, dt_ms, int(f.status), int(s.press_Pa))   # FSR creep/hysteresis inverse (est 2: + pressure)
    st = int(f.state)
    if st != _FAULT:
        code = int(screen(f, dt_ms))
        if code > 0:
            f.fault(code, f.limits.channel)
            return code
        if code:
            valve_set(f.valve, int(f.req_u16))
            return 0
    f.t_ms = int(f.t_ms) + dt_ms
    if st == _APPROACH or st == _FORCE:
        _closed(f, p, e, st, dt_ms)
        req = int(f.req_u16)
    elif st == _RELEASE:
        req = 0
        f.req_u16 = 0
        if int(f.t_ms) >= _RELEASE_MS:
            f.state = _IDLE
            f.changed = 1
    elif st == _SWEEP:
        f._sweep(dt_ms)
        req = int(f.req_u16)
    elif st == _MANUAL:
        f.req_u16 = f.manual_u16
        req = int(f.req_u16)
    else:
        req = 0
        f.req_u16 = 0
    # (no branch above enters FAULT: only f.fault does, and it returns)
    if st != _FAULT and req > int(p.max_duty_u16):      # limits.Limits.check_output
        f.limits.channel = _CH_VALVE
        f.fault(_FAULT_MAX_DUTY, _CH_VALVE)
        return _FAULT_MAX_DUTY
    valve_set(f.valve, req)
    return 0

# hand.py (EV_* kinds) and controller.py
_EV_STATE = const(1)
_EV_SWEEP = const(3)
_EV_STIFF = const(4)
_EV_SHORT = const(1)
_EV_LONG = const(2)
_MAX_DT_US = const(20000)
_CONTROL_PERIOD_US = const(5000)
_LED_SLOT_MS = const(100)
_NONE = None                    # None as an object (ctl_step's "is not None")


@micropython.viper
def hand_step(h, dt_us: int):
    """hand.Hand.step_py (the reference, with _aggregate inlined) in machine code: every finger's step
    (finger_update), faults to the whole hand, events queued (Hand.push_ev), the hand state."""
    fs = h.fingers
    i = 0
    while i < 3:
        f = fs[i]
        code = int(finger_update(f, dt_us))
        if code:
            h.fault_all(code, i + 1, f.fault_channel)
        i += 1
    i = 0
    while i < 3:
        f = fs[i]
        if int(f.changed):
            f.changed = 0
            h.push_ev(_EV_STATE, i + 1, f.state, f.status)
            if int(f.stiffness) and int(f.state) == _FORCE and int(f.stiff_reported) == 0:
                f.stiff_reported = 1
                h.push_ev(_EV_STIFF, i + 1, f.stiffness, f.stiff_slope)
        if int(f.sweep_done):
            f.sweep_done = 0
            h.push_ev(_EV_SWEEP, i + 1, 0, 0)
        i += 1
    if int(h.auto) and h.clsmod:        # clsmod: a module or None (viper cannot compare with None)
        h._auto_step()
    if int(h.fault_code):
        h.state = _FAULT
        return
    one = 1
    m = (one << int(fs[0].state)) | (one << int(fs[1].state)) | (one << int(fs[2].state))
    if m & (1 << _SWEEP):
        st = _SWEEP
    elif m & (1 << _MANUAL):
        st = _MANUAL
    elif m & (1 << _APPROACH):
        st = _APPROACH
    elif m & (1 << _FORCE):
        st = _FORCE
    elif m & (1 << _RELEASE):
        st = _RELEASE
    else:
        st = _IDLE
    h.state = st


@micropython.viper
def ctl_step(c, now_us: int):
    """controller.Controller.step_py (the reference) in machine code: time keeping, button, the hand's step
    (hand_step), LED, the telemetry record (tele_fill) and its decimation."""
    if int(c.started):
        dt = int(c.clock.ticks_diff(now_us, c.last_us))
        if dt < 0:
            dt = 0
        elif dt > _MAX_DT_US:
            dt = _MAX_DT_US
    else:
        dt = _CONTROL_PERIOD_US
        c.started = 1
    c.last_us = now_us
    one = 1
    m30 = (one << 30) - one             # 0x3FFFFFFF, formed at run time (module docstring)
    r = int(c.t_rem_us) + dt
    t_ms = (int(c.t_ms) + r // 1000) & m30
    c.t_ms = t_ms
    c.t_rem_us = r % 1000
    dt_ms = dt // 1000
    h = c.hand
    b = c.button
    if b is not _NONE:                  # viper: "is None" only against an object (an instance's truth
                                        # costs ~800 ARMv6-M instructions: a __bool__ / __len__ lookup)
        ev = int(b.update(dt_ms))
        if ev == _EV_SHORT:
            h.button_short()
        elif ev == _EV_LONG:
            h.button_long()
    hand_step(h, dt)
    led = c.led
    if led is not _NONE:
        slot = t_ms // _LED_SLOT_MS     # Controller.step_py: only when it can change (a new slot, an event)
        evh = int(h.ev_head)
        if slot != int(led.slot) or evh != int(led.ev):
            led.slot = slot
            led.ev = evh
            led.update(h, t_ms)
    tele_fill(c.tele, h, int(c.seq), t_ms)
    hz = int(c.tele_hz)
    if hz:
        mil = 1000
        mil = mil * 1000                # 1000000 (module docstring: no literal word)
        acc = int(c.tele_acc) + hz * dt
        if acc >= mil:
            acc -= mil
            if acc >= mil:
                acc = 0
            c.tele_due = 1
        c.tele_acc = acc
    c.steps = int(c.steps) + 1

