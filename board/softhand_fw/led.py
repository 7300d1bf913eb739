# SPDX-License-Identifier: MIT
"""Status LED patterns (issue 5), one LED, allocation-free.

A pattern is a 20-bit mask over a 2 s frame of 20 slots of 100 ms (bit k = slot k, 1 = on), repeated:

| hand                                 | pattern                                   | mask     |
|--------------------------------------|-------------------------------------------|----------|
| idle, preset 1 / 2 / 3 / 4 active    | 1 / 2 / 3 / 4 short flashes, then dark    | 0x1 / 0x5 / 0x15 / 0x55 |
| idle, a stored preset active         | one long 0.5 s flash, then dark           | 0x1F     |
| approaching, sweep or manual         | even fast blink, 5 Hz                      | 0x55555  |
| holding (any finger in FORCE)        | solid on                                   | 0xFFFFF  |
| no object / object lost              | slow blink, 0.5 s on / 0.5 s off           | 0x7C1F   |
| fault latched, or no valid calibration | burst of 5 fast flashes, then 1 s dark  | 0x155    |

Presets count 1 = plastic_cup, 2 = paper_cup, 3 = eggshell, 4 = auto (protocol.PRESET_NAMES order).
"""
from softhand_shared import const, protocol


# Constants of this stage only (named, with units; config.py holds the shared ones).
_LED_SLOT_MS = const(100)  # LED patterns are 20 slots of 100 ms (a 2 s frame); see led.py

PAT_PRESET = (0x1, 0x5, 0x15, 0x55)
_PAT_MOVING = const(0x55555)
_PAT_HOLDING = const(0xFFFFF)
_PAT_NO_OBJECT = const(0x7C1F)
_PAT_FAULT = const(0x155)
_PAT_STORED = const(0x1F)   # a preset stored on flash (issue 16): one long 0.5 s flash


def pattern_for(hand):
    """The mask for the hand's current situation (see the table above)."""
    st = hand.state
    if hand.fault_code or not hand.calib_ok and st == protocol.STATE_IDLE:
        return _PAT_FAULT
    if st == protocol.STATE_FORCE:
        return _PAT_NO_OBJECT if hand.lost() else _PAT_HOLDING
    if st == protocol.STATE_APPROACH or st == protocol.STATE_SWEEP or st == protocol.STATE_MANUAL:
        return _PAT_MOVING
    if hand.no_object():
        return _PAT_NO_OBJECT
    i = hand.active_preset()
    return PAT_PRESET[i] if i < 4 else _PAT_STORED


class LedDriver:
    def __init__(self, hal_led):
        self.hw = hal_led
        self.mask = 0
        self.slot = -1      # t_ms // _LED_SLOT_MS and hand.ev_head at the last update (Controller.step)
        self.ev = 0

    def update(self, hand, t_ms):
        m = pattern_for(hand)
        self.mask = m
        slot = (t_ms // _LED_SLOT_MS) % 20
        self.hw.set((m >> slot) & 1)
