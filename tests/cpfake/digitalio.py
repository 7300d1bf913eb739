# SPDX-License-Identifier: MIT
"""Fake ``digitalio``: DigitalInOut on the backend's machine.Pin."""

import _cpworld as W


class Direction:
    INPUT = "INPUT"
    OUTPUT = "OUTPUT"


class Pull:
    UP = "UP"
    DOWN = "DOWN"


class DriveMode:
    PUSH_PULL = "PUSH_PULL"
    OPEN_DRAIN = "OPEN_DRAIN"


class DigitalInOut:
    def __init__(self, pin):
        pin.claim(self)
        self.pin = pin
        self.direction = Direction.INPUT
        self.p = W.machine.Pin(pin.id, W.machine.Pin.IN)

    def switch_to_output(self, value=False, drive_mode=DriveMode.PUSH_PULL):
        m = W.machine
        self.direction = Direction.OUTPUT
        self.p = m.Pin(self.pin.id, m.Pin.OUT, value=1 if value else 0)

    def switch_to_input(self, pull=None):
        m = W.machine
        self.direction = Direction.INPUT
        if pull == Pull.UP:
            self.p = m.Pin(self.pin.id, m.Pin.IN, m.Pin.PULL_UP)
        else:
            self.p = m.Pin(self.pin.id, m.Pin.IN)

    @property
    def value(self):
        return bool(self.p.value())

    @value.setter
    def value(self, v):
        if self.direction != Direction.OUTPUT:
            raise AttributeError("Cannot set value when direction is input.")
        self.p.value(1 if v else 0)

    def deinit(self):
        self.pin.release()
