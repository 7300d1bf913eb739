# SPDX-License-Identifier: MIT
"""valve.py: requested duty -> written duty, with the VQ110U's minimum pulse and hysteresis (thesis 4.1.2)."""

import fakehw
from softhand_fw import config
from softhand_fw.valve import ValveDriver

MIN = config.VALVE_MIN_DUTY_U16


def check_zero_vents_and_full_requests_pass_through():
    hw = fakehw.Valve()
    v = ValveDriver(hw)
    assert v.set(0) == 0 and hw.last_u16 == 0
    assert v.set(MIN) == MIN and v.out_u16 == MIN
    assert v.set(40000) == 40000 and hw.last_u16 == 40000
    assert v.set(-7) == 0


def check_short_pulses_never_reach_the_valve_when_off():
    hw = fakehw.Valve()
    v = ValveDriver(hw)
    for req in (1, 500, MIN // 2, MIN - 1):
        assert v.set(req) == 0
    assert hw.writes == [0, 0, 0, 0]


def check_hysteresis_holds_the_minimum_pulse_when_on():
    v = ValveDriver(fakehw.Valve())
    v.set(MIN + 100)  # on
    assert v.set(MIN - 1) == MIN  # just below: rounded up to the smallest pulse that flows
    assert v.set(MIN - 1000) == MIN  # still within the hysteresis band
    assert v.set(MIN - 2000) == 0  # below the band: off
    assert v.set(MIN - 1000) == 0  # and stays off until a full pulse is asked for


def check_vent_writes_zero_and_resets_state():
    hw = fakehw.Valve()
    v = ValveDriver(hw)
    v.set(30000)
    v.vent()
    assert hw.last_u16 == 0 and v.out_u16 == 0 and v.on == 0
    assert v.set(MIN - 1) == 0
