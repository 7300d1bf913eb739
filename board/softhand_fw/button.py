# SPDX-License-Identifier: MIT
"""Debounced push button polled from the control step (issue 5): short press and long press events.

``ButtonInput(hal_button)``.update(dt_ms) -> _EV_NONE, EV_SHORT or EV_LONG, allocation-free.

- Debounce: the raw level must differ from the debounced state continuously for BUTTON_DEBOUNCE_MS
  (20 ms, 4 steps at 200 Hz) before the state flips; contact bounce (a few ms of chatter) never does.
  A press shorter than that is treated as bounce and ignored; any longer press is seen exactly once,
  because events come from debounced edges only.
- Long press: fired once when the debounced press has lasted LONG_PRESS_MS (1 s), while still held, so
  the user sees the preset change without letting go; its release then gives nothing.
- Short press: fired on the debounced release of a press shorter than LONG_PRESS_MS.
"""
from softhand_shared import const


# Constants of this stage only (named, with units; config.py holds the shared ones).
_BUTTON_DEBOUNCE_MS = const(20)  # the raw level must agree for 20 ms to change the debounced state
_LONG_PRESS_MS = const(1000)  # held >= 1 s = long press (next preset), fired once while held

_EV_NONE = const(0)
EV_SHORT = 1
EV_LONG = 2


class ButtonInput:
    def __init__(self, hal_button):
        self.hw = hal_button
        self.stable = 0
        self.diff_ms = 0
        self.held_ms = 0
        self.long_fired = 0
        self.presses = 0   # debounced presses seen (for tests and status)

    def update(self, dt_ms):
        raw = self.hw.pressed()
        ev = _EV_NONE
        if raw != self.stable:
            self.diff_ms += dt_ms
            if self.diff_ms >= _BUTTON_DEBOUNCE_MS:
                self.stable = raw
                self.diff_ms = 0
                if raw:
                    self.held_ms = 0
                    self.long_fired = 0
                    self.presses += 1
                elif not self.long_fired:
                    ev = EV_SHORT
        else:
            self.diff_ms = 0
        if self.stable and not self.long_fired:
            self.held_ms += dt_ms
            if self.held_ms >= _LONG_PRESS_MS:
                self.long_fired = 1
                ev = EV_LONG
        return ev
