# SPDX-License-Identifier: MIT
"""Contact detection on the estimated contact force (thesis 3.3.3 and 5.5).

The thesis declares contact when F_c exceeds the finger's threshold (2 N, 0.4 N, 0.6 N for fingers 1-3,
chosen from the internal-force residuals, fig. 5.9). One noisy sample must not do it, so
``ContactDetector.update(fc_mN, threshold_mN)`` counts consecutive steps above the threshold and reports
contact after ``n_samples`` of them (default config.CONTACT_SAMPLES = 3, i.e. 15 ms at 200 Hz, on top of the
~15 ms of the estimator's IIR). Against the thesis ramp (+2 % per 200 ms) that is a delay of well under
one ramp step (the thesis saw ~400 ms with a 2 N threshold, most of it from the threshold itself).

Offset at the start (not in the thesis, which always started from a rested sensor): an FSR that has just
shed a large load reads high for seconds (hysteresis / creep recovery: after a full closure in free space
the simulator's strip still reads 0.3-0.5 N with the finger vented, and a grasp started then was declared
in contact at 0 % duty). So before contact the detector compares F_c minus ``base_mN``, the lowest F_c seen
since the approach began (clamped at 0), with the threshold. With a rested sensor noise takes that
minimum below 0 within a few steps, so the base is 0 and detection is exactly the thesis threshold; with a
decaying offset the base follows it down and only a force that rises above it counts. An object already
pressing the finger when the grasp starts is then detected one threshold above that force.

After contact, ``lost`` becomes 1 when F_c stays below half of min(threshold, target) for _LOST_MS
(the object slipped out or was taken); it clears as soon as contact is seen again. Allocation-free.
"""
from softhand_shared import const

from . import config

# Constants of this stage only (named, with units; config.py holds the shared ones).
_LOST_MS = const(200)  # F_c below half the contact level this long while holding = LOST
_NO_BASE = const(1 << 29)  # base_mN before the first sample (any F_c is lower)

try:
    from ._native import contact_update as _update
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _update = None  # no native emitter (CircuitPython, CPython): ContactDetector.update_py


class ContactDetector:
    def __init__(self):
        self.n_samples = config.CONTACT_SAMPLES
        self.reset()

    def reset(self):
        self.base_mN = _NO_BASE
        self.above = 0
        self.contact = 0
        self.low_ms = 0
        self.lost = 0

    def update_py(self, fc_mN, threshold_mN, target_mN, dt_ms):
        """Feed one step's F_c (mN); returns 1 once contact is established (stays 1 until reset()).
        The reference; ``update`` is softhand_fw._native.contact_update where the port has viper."""
        x = fc_mN
        if not self.contact:
            if fc_mN < self.base_mN:
                self.base_mN = fc_mN
            if self.base_mN > 0:
                x = fc_mN - self.base_mN
        if x > threshold_mN:
            if self.above < self.n_samples:
                self.above += 1
        else:
            self.above = 0
        if not self.contact:
            if self.above >= self.n_samples:
                self.contact = 1
                self.low_ms = 0
            return self.contact
        level = threshold_mN if threshold_mN < target_mN else target_mN
        if fc_mN < (level >> 1):
            if self.low_ms < _LOST_MS:
                self.low_ms += dt_ms
            if self.low_ms >= _LOST_MS:
                self.lost = 1
        else:
            self.low_ms = 0
            if self.above >= self.n_samples:
                self.lost = 0
        return self.contact

    update = _update if _update is not None else update_py


if _update is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del ContactDetector.update_py               # the kernel runs instead: free the reference's bytecode
