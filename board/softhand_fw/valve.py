# SPDX-License-Identifier: MIT
"""Valve driver: requested duty -> the duty_u16 actually written to the 60 Hz PWM (thesis 4.1.2).

The SMC VQ110U needs ~3.5 ms to open (config.VALVE_OPEN_US) and ~2 ms to close; a pulse shorter than the
opening time gives no flow at all. At 60 Hz (16.67 ms period) that is any duty below
config.VALVE_MIN_DUTY_U16 = 13763 (21 %). What this driver does with such requests:

- request 0 -> 0 (valve closed, finger vented).
- request >= VALVE_MIN_DUTY_U16 -> passed through unchanged (valve "on").
- 0 < request < VALVE_MIN_DUTY_U16: while the valve is "off" it is rounded down to 0 (no pulse that would
  only click the valve); while it is "on" it is rounded UP to VALVE_MIN_DUTY_U16 (the smallest pulse that
  flows) until the request falls below VALVE_MIN_DUTY_U16 - VALVE_HYST_U16, then it goes to 0. The
  hysteresis keeps a PI output hovering at the threshold from toggling between no flow and minimum flow
  every step.

The top end needs no rule: an off-time under VALVE_CLOSE_US (duty > 88 %) simply keeps the valve open, and
the controllers never ask for more than MAX_CLOSURE_U16 (90 %). ``out_u16`` is the last written duty, the
value telemetry reports. Allocation-free.
"""
from softhand_shared import const

from . import config

# Constants of this stage only (named, with units; config.py holds the shared ones).
_VALVE_HYST_U16 = const(1376)

try:
    from ._native import valve_set as _set
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _set = None  # no native emitter (CircuitPython, CPython): ValveDriver.set_py


class ValveDriver:
    def __init__(self, hal_valve):
        self.hw = hal_valve
        self.on = 0
        self.out_u16 = 0

    def set_py(self, req_u16):
        """set() in Python: the reference (softhand_fw._native.valve_set is its machine-code twin)."""
        if req_u16 <= 0:
            out = 0
        elif req_u16 >= config.VALVE_MIN_DUTY_U16:
            out = req_u16
        elif self.on and req_u16 >= config.VALVE_MIN_DUTY_U16 - _VALVE_HYST_U16:
            out = config.VALVE_MIN_DUTY_U16
        else:
            out = 0
        if out > 65535:
            out = 65535
        self.on = 1 if out > 0 else 0
        self.out_u16 = out
        self.hw.duty_u16(out)
        return out

    set = _set if _set is not None else set_py

    def vent(self):
        self.on = 0
        self.out_u16 = 0
        self.hw.duty_u16(0)


if _set is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del ValveDriver.set_py               # the kernel runs instead: free the reference's bytecode
