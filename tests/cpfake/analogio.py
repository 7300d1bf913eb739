# SPDX-License-Identifier: MIT
"""Fake ``analogio``: AnalogIn(pin).value (0..65535) read from the backend's ADC on that pin."""

import _cpworld as W


class AnalogIn:
    def __init__(self, pin):
        pin.claim(self)
        self.pin = pin
        m = W.machine
        self.adc = m.ADC(m.Pin(pin.id))
        self.reference_voltage = 3.3

    @property
    def value(self):
        return self.adc.read_u16()

    def deinit(self):
        self.pin.release()
