# SPDX-License-Identifier: MIT
"""button.py: debounced short and long presses from the raw button level (issue 5)."""

import fakehw
from softhand_fw.button import ButtonInput, EV_LONG, EV_SHORT

DT = 5


def _run(b, hw, level, ms):
    hw.level = level
    evs = []
    for _ in range(ms // DT):
        e = b.update(DT)
        if e:
            evs.append(e)
    return evs


def check_bounce_shorter_than_debounce_is_ignored():
    hw = fakehw.Button()
    b = ButtonInput(hw)
    evs = []
    for _ in range(20):  # 10 ms pressed, 10 ms released, repeatedly
        evs += _run(b, hw, 1, 10) + _run(b, hw, 0, 10)
    assert evs == [] and b.presses == 0


def check_short_press_fires_once_on_release():
    hw = fakehw.Button()
    b = ButtonInput(hw)
    assert _run(b, hw, 1, 200) == []
    assert _run(b, hw, 0, 100) == [EV_SHORT]
    assert b.presses == 1


def check_long_press_fires_once_while_held():
    hw = fakehw.Button()
    b = ButtonInput(hw)
    assert _run(b, hw, 1, 1500) == [EV_LONG]
    assert _run(b, hw, 1, 1500) == []  # not again while still held
    assert _run(b, hw, 0, 100) == []  # and its release gives nothing
    assert _run(b, hw, 1, 100) + _run(b, hw, 0, 100) == [EV_SHORT]
    assert b.presses == 2
