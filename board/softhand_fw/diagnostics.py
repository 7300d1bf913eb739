# SPDX-License-Identifier: MIT
"""Plausibility diagnostics per finger: faults the plain limits (limits.py) cannot see (issue 7).

``check(finger, v, dt_ms)`` (``v = new()`` per finger) runs in the control step after limits.check_inputs and returns 0 or
a fault code (protocol FAULT_*), with ``v[CH]`` (limits.CH_*; ``channel(v)``) naming the culprit. The hand then vents
and latches the fault like any limit. Every rule is a consistency check between what the valve was told
and what the sensors say (thesis 3.2-3.3: the bend angle follows the chamber pressure, the FSR reads the
internal force F_i(theta) as the finger bends), so none needs a new sensor. Bounds (worst case, from the
fault's onset; 200 Hz step) are the constants below:

- NOISE (11): raw counts that jump by more than NOISE_JUMP in one 5 ms step and reverse direction (for
  the FSR: F_m jumping by more than NOISE_JUMP_F mN): no finger moves like that (a full 90 deg bend is
  ~14000 bend counts and takes > 0.3 s). Noise on an unloaded FSR (idle) stays below ~0.1 N of F_m and
  is not reported (harmless); under load it is. A leaky counter (+NOISE_HIT per reversing jump, -1 per step) trips at NOISE_TRIP: ~4 such
  jumps within ~0.1 s. Channels: bend, FSR, pressure.
- SENSOR_STUCK (10): during an open-loop ramp (APPROACH, SWEEP) the bend input must move once the valve
  has been open (duty >= VALVE_MIN_DUTY_U16) for STUCK_MS in total; a span of bend counts below
  STUCK_SPAN then = bend channel stuck. Once the bend has moved BIG_BEND counts, the FSR must have
  moved FSR_SPAN counts too (the internal force rises with the bend), else the FSR channel is stuck.
- ADC_RAIL (5) on the FSR: while holding (FORCE) the FSR reads at least F_i + F_c, so counts <= FSR_OPEN
  for FSR_OPEN_MS = an open FSR divider (idle, an unloaded FSR at the bottom rail is normal: limits.py).
  Only while the valve is open or the model puts F_i at FSR_OPEN_FI_MN or more: a vented finger in FORCE
  at rest (its PI output still below the valve's minimum pulse, nothing touching it) has an unloaded FSR,
  which also reads the bottom rail. (F_i alone is not enough: at a cup's contact angle it is below 0.3 N,
  and an open FSR there makes the PI squeeze the cup, so the valve is held as soon as it reads open.)
- LEAK (8): closed loop (FORCE) with F_c below target - tolerance for SAT_MS with the PI at its output
  ceiling, or for FAR_MS whatever the PI does: the finger cannot build the force -> air is escaping (or
  the object is gone, or the force input reads low); without this a FORCE finger would sit inflated
  forever (FORCE is exempt from the inflation-time limit). With a pressure sensor also: duty >=
  PRESS_DUTY_U16 for PRESS_MS while the chamber stays below LEAK_PA.
- STUCK_VALVE (9): the valve told 0 (vented: IDLE, RELEASE, and every state's zero-duty output) for
  VENT_MS while the chamber pressure stays above VENT_PA (sensor fitted) -> stuck open; the PI at 0 for
  SAT_MS in FORCE while F_c stays above target + tolerance -> stuck open; with a sensor, duty >=
  PRESS_DUTY_U16 for PRESS_MS and the chamber below SHUT_PA (no air at all) -> stuck closed.

A stuck-open valve cannot be vented by the board: the fault is reported (EV fault, telemetry) and every
other finger is vented. Allocation-free: one array('i') per finger; no product at all (sums and compares of counts, ms, Pa).
"""

from array import array

from softhand_shared import const, protocol

from . import config

_NOISE_JUMP = const(4096)       # counts in one step: bend / pressure (6 % of full scale)
_NOISE_JUMP_F = const(400)      # FSR: mN of F_m (its counts jump by thousands at the 0.2 N turn-on)
_NOISE_HIT = const(8)           # leaky counter: + per reversing jump, -1 per step ...
_NOISE_TRIP = const(28)         # ... trips here: 4 reversing jumps within ~0.1 s (worst case 20 ms of noise)
_STUCK_MS = const(1500)         # valve-open time in a ramp after which the bend must have moved
_STUCK_SPAN = const(400)        # counts (~3 deg)
_BIG_BEND = const(8000)         # counts (~45 deg) of bending (the internal force is still below the FSR turn-on at 35 deg) ...
_FSR_SPAN = const(300)          # ... must move the FSR at least this many counts
_SAT_MS = const(3000)           # PI saturated (ceiling or 0) this long without reaching the target
_FAR_MS = const(20000)          # F_c below target - tolerance this long in FORCE, saturated or not
_FSR_OPEN = const(256)          # FSR counts (< 0.05 N) ...
_FSR_OPEN_MS = const(100)       # ... this long while holding: open FSR divider (F_i alone reads more)
_FSR_OPEN_FI_MN = const(300)    # ... where F_i(angle) is at least this (an intact strip reads > 0.2 N there)
_PRESS_DUTY_U16 = const(21627)  # 33 % duty (~24 % flow after the valve's 3.5 ms opening delay) ...
_PRESS_MS = const(1500)         # ... this long must give some pressure:
_SHUT_PA = const(2000)          # below 2 kPa: no air at all -> valve stuck closed
_LEAK_PA = const(8000)          # below 8 kPa: air escaping -> leak
_VENT_MS = const(500)           # vented this long ...
_VENT_PA = const(15000)         # ... but the chamber above 15 kPa -> valve stuck open

_CH_BEND = const(1)            # = limits.CH_* (constants inlined: no module globals in RAM)
_CH_FORCE = const(2)
_CH_VALVE = const(4)


# Per-finger state is one array('i') (indices below), held by the finger: no object, no attribute dict.
_PB = const(0)        # previous raw counts bend, force, press (3)
_DB = const(3)        # sign of the last big jump per channel (3)
_NB = const(6)        # leaky noise counters (3)
_OPEN = const(9)      # valve-open time in this ramp, ms
_BMIN = const(10)
_BMAX = const(11)
_FMIN = const(12)
_FMAX = const(13)
_SATHI = const(14)    # ms the PI sat at its ceiling short of the target
_SATLO = const(15)    # ms the PI sat at 0 above the target
_PRESS = const(16)    # ms of high duty with too little pressure
_VENT = const(17)     # ms vented with pressure in the chamber
_FOPEN = const(18)    # ms of an FSR at the bottom rail while holding
_LAST = const(19)     # finger state seen last step (a change restarts the per-state checks)
_HAVE = const(20)     # 1 once _PB holds real counts
_CH = const(21)       # channel (limits.CH_*) of the last trip
_N = const(22)


def new():
    """A finger's diagnostic state: array('i') of _N ints (v[_CH] = channel of the last trip)."""
    v = array("i", [0] * _N)
    v[_LAST] = -1
    reset(v)
    return v


def reset(v):
    """Restart every check (a state change: e.g. after `clear`, stale counts must not look like a jump)."""
    k = 0
    while k < _LAST:      # no range object: reset() runs inside the step
        v[k] = 0
        k += 1
    v[_HAVE] = 0
    v[_BMIN] = 65535
    v[_FMIN] = 65535


def check_py(f, v, dt_ms):
    """One step's checks for finger ``f`` with its state ``v``; -> 0 or a fault code (channel in v[_CH]).
    The reference: ``check`` is softhand_fw._native.diag_check, its machine-code twin, where the port has
    the native emitter (tests/test_fw_native.py proves them identical)."""
    s = f.sense
    st = f.state
    if st != v[_LAST] or v[_CH]:
        # a new state, or the first step after a trip (the finger sat in FAULT, unchecked, until `clear`):
        # start over, so counts from before the fault cannot look like a jump or a stuck input
        v[_LAST] = st
        v[_CH] = 0
        reset(v)
    b = s.bend_raw
    fr = s.force_raw
    pr = s.press_raw
    # --- noise: reversing jumps no finger can make ------------------------------------------------
    if v[_HAVE]:
        i = 0
        while i < 3:
            x = b if i == 0 else (s.fm_mN if i == 1 else pr)   # FSR in mN: its counts are steep at turn-on
            if x >= 0:
                d = x - v[_PB + i]
                v[_PB + i] = x
                n = v[_NB + i]
                if n > 0:
                    n -= 1
                lim = _NOISE_JUMP_F if i == 1 else _NOISE_JUMP
                if d > lim or d < -lim:
                    sg = 1 if d > 0 else -1
                    if sg == -v[_DB + i]:
                        n += _NOISE_HIT
                    v[_DB + i] = sg
                v[_NB + i] = n
                if n >= _NOISE_TRIP:
                    v[_CH] = i + 1      # CH_BEND, CH_FORCE, CH_PRESSURE
                    return protocol.FAULT_NOISE
            i += 1
    else:
        v[_PB] = b
        v[_PB + 1] = fr
        v[_PB + 2] = pr
        v[_HAVE] = 1
    duty = f.valve.out_u16
    # --- stuck inputs: an open-loop ramp must move the bend, and the bend the FSR -------------------
    if st == protocol.STATE_APPROACH or st == protocol.STATE_SWEEP:
        if b < v[_BMIN]:
            v[_BMIN] = b
        if b > v[_BMAX]:
            v[_BMAX] = b
        if fr < v[_FMIN]:
            v[_FMIN] = fr
        if fr > v[_FMAX]:
            v[_FMAX] = fr
        span = v[_BMAX] - v[_BMIN]
        if duty >= config.VALVE_MIN_DUTY_U16:
            v[_OPEN] += dt_ms
            if v[_OPEN] >= _STUCK_MS and span < _STUCK_SPAN:
                if 0 <= pr and s.press_Pa < _SHUT_PA:   # no air either: the valve, not the sensor
                    v[_CH] = _CH_VALVE
                    return protocol.FAULT_STUCK_VALVE
                v[_CH] = _CH_BEND
                return protocol.FAULT_SENSOR_STUCK
        if span >= _BIG_BEND and v[_FMAX] - v[_FMIN] < _FSR_SPAN:
            v[_CH] = _CH_FORCE
            return protocol.FAULT_SENSOR_STUCK
    # --- closed loop: open FSR, target out of reach (leak), valve that will not vent ----------------
    if st == protocol.STATE_FORCE:
        if fr <= _FSR_OPEN and (duty > 0 or f.est.fi_mN >= _FSR_OPEN_FI_MN):
            v[_FOPEN] += dt_ms
            if v[_FOPEN] >= _FSR_OPEN_MS:
                v[_CH] = _CH_FORCE
                return protocol.FAULT_ADC_RAIL
        else:
            v[_FOPEN] = 0
        pi = f.pi
        tol = f.hold_tol_mN()
        if pi.e > tol:
            v[_SATHI] += dt_ms
            if v[_SATHI] >= _FAR_MS or (pi.u >= pi.u_max and v[_SATHI] >= _SAT_MS):
                v[_CH] = _CH_VALVE
                return protocol.FAULT_LEAK
        else:
            v[_SATHI] = 0
        if pi.u <= 0 and pi.e < -tol:
            v[_SATLO] += dt_ms
            if v[_SATLO] >= _SAT_MS:
                v[_CH] = _CH_VALVE
                return protocol.FAULT_STUCK_VALVE
        else:
            v[_SATLO] = 0
    # --- with a pressure sensor: the chamber must follow the valve -----------------------------------
    if pr >= 0:
        p = s.press_Pa
        if duty >= _PRESS_DUTY_U16 and p < _LEAK_PA:
            v[_PRESS] += dt_ms
            if v[_PRESS] >= _PRESS_MS:
                v[_CH] = _CH_VALVE
                return protocol.FAULT_STUCK_VALVE if p < _SHUT_PA else protocol.FAULT_LEAK
        else:
            v[_PRESS] = 0
        if duty == 0 and p > _VENT_PA:
            v[_VENT] += dt_ms
            if v[_VENT] >= _VENT_MS:
                v[_CH] = _CH_VALVE
                return protocol.FAULT_STUCK_VALVE
        else:
            v[_VENT] = 0
    return 0


def screen_py(f, dt_ms):
    """Every input check of one step of finger ``f`` (finger.update): limits.check_inputs, then ``check``,
    the channel of a trip into ``f.limits.channel``. -> a fault code; -1 = hold the valve (an input at a rail,
    or one that reads like a broken divider, not yet decided: do not act on it); 0 = act on the readings.
    The reference; ``screen`` is softhand_fw._native.screen where the port has the native emitter."""
    lm = f.limits
    code = lm.check_inputs(f, dt_ms)
    if not code:
        v = f.diag
        code = check(f, v, dt_ms)
        lm.channel = v[_CH]
    if code:
        return code
    if lm.rail_ch or f.diag[_FOPEN] > 0:
        return -1
    return 0


try:
    from ._native import diag_check as check, screen, KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del check_py, screen_py     # the kernels run instead: free the references' bytecode
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    check = check_py  # no native emitter (CircuitPython, CPython)
    screen = screen_py
