# SPDX-License-Identifier: MIT
"""Sensing stage: ADC counts -> bend angle and measured force F_m for one finger (thesis 3.2).

``FingerSensing(bend_in, force_in, press_in, model)`` holds one finger's inputs (objects with read_u16)
and its calibrated sensor parameters (``model``: an estimation.FingerModel). ``read()`` samples the channels
and converts with softhand_shared.sensors (the same integer functions the host's calibration fitting uses):

- bend_raw, force_raw, press_raw: counts 0..65535 (press_raw = -1 without a pressure sensor);
- angle_cdeg: eq. 3.3 two-point map of the flex resistance (corrected eq. 3.2), -18000..36000;
- fm_mN: F_m from the FSR's conductance through the calibration's fsr gain/offset, 0..100000;
- press_Pa: chamber gauge pressure (ASDX transfer function), 0 without a sensor.

Allocation-free; every intermediate within +-2**30 (see sensors.py). Where the port has the native emitter
``read`` runs as machine code (softhand_shared._native.sense, proven identical to ``read_py``).
"""
from softhand_shared import const, sensors


# Constants of this stage only (named, with units; config.py holds the shared ones).
_PRESSURE_PMAX_PA = const(689476)  # ASDX 0..100 psi gauge full scale (softhand_shared._native.sense inlines it)

try:
    from softhand_shared._native import sense as _read
    IMPL = "viper"
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _read = None  # no native emitter (CircuitPython, CPython): FingerSensing.read_py
    IMPL = "python"


class FingerSensing:
    def __init__(self, bend_in, force_in, press_in, model):
        self.bend_in = bend_in
        self.force_in = force_in
        self.press_in = press_in
        self.model = model
        self.bend_raw = 0
        self.force_raw = 0
        self.press_raw = -1
        self.angle_cdeg = 0
        self.fm_mN = 0
        self.press_Pa = 0

    def read_py(self):
        """read() in Python: the reference (softhand_shared._native.sense is its machine-code twin)."""
        par = self.model.par     # estimation.FingerModel.par: divider, r0, r90, FSR gain, FSR offset, ...
        b = self.bend_in.read_u16()
        f = self.force_in.read_u16()
        self.bend_raw = b
        self.force_raw = f
        self.angle_cdeg = sensors.angle_cdeg(sensors.resistance_ohm(b, par[0]), par[1], par[2])
        self.fm_mN = sensors.force_from_nS(sensors.conductance_nS(f, par[0]), par[3], par[4])
        if self.press_in is not None:
            p = self.press_in.read_u16()
            self.press_raw = p
            self.press_Pa = sensors.pressure_Pa(p, _PRESSURE_PMAX_PA)

    read = _read if _read is not None else read_py


if _read is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del FingerSensing.read_py               # the kernel runs instead: free the reference's bytecode
