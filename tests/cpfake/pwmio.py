# SPDX-License-Identifier: MIT
"""Fake ``pwmio``: PWMOut(pin, frequency=..., duty_cycle=...) on the backend's PWM (duty 0..65535)."""

import _cpworld as W


class PWMOut:
    def __init__(self, pin, *, duty_cycle=0, frequency=500, variable_frequency=False):
        if not 0 <= duty_cycle <= 65535:
            raise ValueError("duty_cycle must be 0-65535")
        pin.claim(self)
        self.pin = pin
        self.frequency = frequency
        m = W.machine
        self.pwm = m.PWM(m.Pin(pin.id), freq=frequency, duty_u16=duty_cycle)
        self._duty = duty_cycle
        self.writes = 0

    @property
    def duty_cycle(self):
        return self._duty

    @duty_cycle.setter
    def duty_cycle(self, v):
        if not 0 <= v <= 65535:
            raise ValueError("duty_cycle must be 0-65535")
        self._duty = v
        self.writes += 1
        self.pwm.duty_u16(v)

    def deinit(self):
        self.pwm.duty_u16(0)
        self.pin.release()
