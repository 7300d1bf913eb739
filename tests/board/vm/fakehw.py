# SPDX-License-Identifier: MIT
"""Small fakes of the HAL objects (hal_api's contract) for the module checks; CPython and MicroPython."""


class In:
    """An input with read_u16() -> ``v`` (settable)."""

    def __init__(self, v=0):
        self.v = v
        self.reads = 0

    def read_u16(self):
        self.reads += 1
        return self.v


class Valve:
    """duty_u16(v) recorded in ``writes``; ``last_u16`` as the contract says."""

    def __init__(self):
        self.last_u16 = 0
        self.writes = []

    def duty_u16(self, v):
        self.writes.append(v)
        self.last_u16 = v

    def deinit(self):
        self.duty_u16(0)


class Button:
    def __init__(self):
        self.level = 0

    def pressed(self):
        return self.level


class Led:
    def __init__(self):
        self.levels = []

    def set(self, on):
        self.levels.append(on)


class Pin:
    OUT = 1
    IN = 0
    PULL_UP = 1

    def __init__(self, m, pid, mode=-1, pull=-1, value=None):
        self.m = m
        self.id = pid
        self.v = 0 if value is None else value
        self.writes = 0

    def value(self, v=None):
        if v is None:
            return self.v
        self.v = v
        self.writes += 1


class Machine:
    """machine-like: Pin(id, mode, value=) objects kept in ``pins``."""

    def __init__(self):
        self.pins = {}
        m = self

        class _P(Pin):
            def __init__(self, pid, mode=-1, pull=-1, value=None):
                Pin.__init__(self, m, pid, mode, pull, value)
                m.pins[pid] = self

        self.Pin = _P


class Clock:
    """Virtual clock: sleep_us advances ``t_us``; ``sleeps`` counts the sleeps."""

    def __init__(self):
        self.t_us = 0
        self.sleeps = []

    def ticks_us(self):
        return self.t_us

    def ticks_ms(self):
        return self.t_us // 1000

    def ticks_diff(self, a, b):
        return a - b

    def ticks_add(self, a, d):
        return a + d

    def sleep_us(self, n):
        self.sleeps.append(n)
        self.t_us += n

    def sleep_ms(self, n):
        self.sleep_us(n * 1000)
