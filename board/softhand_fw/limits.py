# SPDX-License-Identifier: MIT
"""Limits that trip a fault: the finger (and then the hand) vents and latches FAULT until `clear`.

Checked every step by ``Limits.check_inputs(finger, dt_ms)`` (before control) and
``Limits.check_output(finger, duty_u16)`` (before the PWM write); each returns 0 or a fault code
(protocol FAULT_*) and sets ``channel`` (1 bend, 2 force, 3 pressure, 4 valve: CH_NAMES):

- ADC_RAIL (5): the bend input within RAIL_MARGIN counts of 0 or 65535 (open or shorted divider: a flex
  sensor is 10-200 kOhm, never that), or the FSR input at the top rail (FSR shorted; the bottom rail is a
  normal unloaded FSR, > 10 MOhm), or a fitted pressure sensor outside 5..95 % of supply (its output spans
  10..90 %), for _RAIL_MS in a row.
- PRESSURE (4): chamber pressure above max_pressure_Pa on LIMIT_SAMPLES steps in a row (sensor fitted).
- FORCE_CEILING (3): F_c above ceiling_mN on LIMIT_SAMPLES steps in a row while under closed-loop control
  (APPROACH, FORCE); in SWEEP/MANUAL there may be no internal-force model yet, so F_c is not meaningful.
- INFLATION_TIME (2): open-loop inflation (APPROACH, SWEEP, MANUAL) with the valve on continuously for more
  than max_inflate_ms. FORCE is exempt: holding an object for minutes is the point.
- MAX_DUTY (1): a duty above max_duty_u16 about to be written, whatever asked for it (the controllers clamp
  to max_closure_u16 themselves; this is the independent last check).

Allocation-free: counters are int attributes.
"""
from softhand_shared import const, protocol


# Constants of this stage only (named, with units; config.py holds the shared ones).
_RAIL_MARGIN = const(64)  # counts within 64 of 0 or 65535 = at a rail
_RAIL_MS = const(50)  # ... for this long = open or shorted divider
_PRESS_RAIL_LO = const(3277)  # ratiometric sensor output below 5 % or above 95 % of supply = broken
_PRESS_RAIL_HI = const(62258)
_LIMIT_SAMPLES = const(3)  # pressure / ceiling above limit on 3 consecutive steps trips

_CH_NONE = const(0)
_CH_BEND = const(1)
_CH_FORCE = const(2)
_CH_PRESSURE = const(3)
_CH_VALVE = const(4)
CH_NAMES = ("none", "bend", "force", "pressure", "valve")

_HI = 65535 - _RAIL_MARGIN

try:
    from ._native import limits_inputs as _check_inputs
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _check_inputs = None  # no native emitter (CircuitPython, CPython): Limits.check_inputs_py


class Limits:
    def __init__(self, params):
        self.params = params
        self.rail_ms = 0
        self.rail_ch = 0
        self.press_n = 0
        self.ceil_n = 0
        self.inflate_ms = 0
        self.channel = _CH_NONE

    def reset(self):
        self.rail_ms = 0
        self.press_n = 0
        self.ceil_n = 0
        self.inflate_ms = 0
        self.channel = _CH_NONE

    def check_inputs_py(self, f, dt_ms):
        """check_inputs in Python: the reference (softhand_fw._native.limits_inputs is its machine-code twin,
        used as check_inputs where the port has the native emitter; tests/test_fw_native.py)."""
        s = f.sense
        ch = 0
        b = s.bend_raw
        if b <= _RAIL_MARGIN or b >= _HI:
            ch = _CH_BEND
        elif s.force_raw >= _HI:
            ch = _CH_FORCE
        elif s.press_raw >= 0 and (s.press_raw < _PRESS_RAIL_LO or s.press_raw > _PRESS_RAIL_HI):
            ch = _CH_PRESSURE
        if ch:
            if ch != self.rail_ch:
                self.rail_ms = 0
                self.rail_ch = ch
            self.rail_ms += dt_ms
            if self.rail_ms >= _RAIL_MS:
                self.channel = ch
                return protocol.FAULT_ADC_RAIL
        else:
            # decay, not reset: an open divider read through ADC noise leaves the rail band now and then,
            # and a reset would make detection wait for RAIL_MS of unbroken rail samples (unbounded)
            self.rail_ms -= dt_ms
            if self.rail_ms <= 0:
                self.rail_ms = 0
                self.rail_ch = 0
        p = self.params
        if s.press_raw >= 0 and s.press_Pa > p.max_pressure_Pa:
            self.press_n += 1
            if self.press_n >= _LIMIT_SAMPLES:
                self.channel = _CH_PRESSURE
                return protocol.FAULT_PRESSURE
        else:
            self.press_n = 0
        st = f.state
        if (st == protocol.STATE_APPROACH or st == protocol.STATE_FORCE) and f.est.fc_mN > p.ceiling_mN:
            self.ceil_n += 1
            if self.ceil_n >= _LIMIT_SAMPLES:
                self.channel = _CH_FORCE
                return protocol.FAULT_FORCE_CEILING
        else:
            self.ceil_n = 0
        if (st == protocol.STATE_APPROACH or st == protocol.STATE_SWEEP or st == protocol.STATE_MANUAL) \
                and f.valve.out_u16 > 0:
            self.inflate_ms += dt_ms
            if self.inflate_ms > p.max_inflate_ms:
                self.channel = _CH_VALVE
                return protocol.FAULT_INFLATION_TIME
        else:
            self.inflate_ms = 0
        return 0

    check_inputs = _check_inputs if _check_inputs is not None else check_inputs_py

    def check_output(self, f, duty_u16):
        if duty_u16 > self.params.max_duty_u16:
            self.channel = _CH_VALVE
            return protocol.FAULT_MAX_DUTY
        return 0


if _check_inputs is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del Limits.check_inputs_py               # the kernel runs instead: free the reference's bytecode
