# SPDX-License-Identifier: MIT
"""Fake CircuitPython ``board`` for a Raspberry Pi Pico: GP0..GP28, A0..A2, LED (pin names of the real one)."""

import microcontroller as _m

for _n in range(29):
    globals()["GP%d" % _n] = getattr(_m.pin, "GPIO%d" % _n)
A0 = GP26  # noqa: F821
A1 = GP27  # noqa: F821
A2 = GP28  # noqa: F821
LED = GP25  # noqa: F821
board_id = "raspberry_pi_pico"
del _n
