# SPDX-License-Identifier: MIT
"""led.py: one LED's 2 s patterns for the hand's situations (issue 5)."""

import fakehw
from softhand_shared import protocol as P
from softhand_fw.led import LedDriver, PAT_PRESET, pattern_for


class F:
    def __init__(self, status):
        self.status = status


class H:
    """A hand's LED-relevant fields (the native LedDriver.update reads the fields, pattern_for the queries)."""

    def __init__(self, state=P.STATE_IDLE, fault=0, calib_ok=1, lost=0, no_object=0, preset=0):
        self.state = state
        self.fault_code = fault
        self.calib_ok = calib_ok
        self._lost = lost
        self._no = no_object
        self._p = preset
        st = P.STATUS_LOST if lost else (P.STATUS_NO_OBJECT if no_object else P.STATUS_CONTACT)
        self.fingers = (F(P.STATUS_CONTACT), F(st), F(P.STATUS_IDLE))
        self.preset_idx = preset
        self.last_preset = 0

    def lost(self):
        return self._lost

    def no_object(self):
        return self._no

    def active_preset(self):
        return self._p


def check_patterns_of_the_table():
    assert [pattern_for(H(preset=i)) for i in range(4)] == list(PAT_PRESET) == [0x1, 0x5, 0x15, 0x55]
    assert pattern_for(H(preset=4)) == pattern_for(H(preset=7)) == 0x1F  # a preset stored on flash
    assert pattern_for(H(state=P.STATE_APPROACH)) == 0x55555
    assert pattern_for(H(state=P.STATE_SWEEP)) == 0x55555
    assert pattern_for(H(state=P.STATE_FORCE)) == 0xFFFFF
    assert pattern_for(H(state=P.STATE_FORCE, lost=1)) == 0x7C1F
    assert pattern_for(H(no_object=1)) == 0x7C1F
    assert pattern_for(H(fault=P.FAULT_MAX_DUTY)) == 0x155
    assert pattern_for(H(calib_ok=0)) == 0x155


def check_driver_plays_the_mask_in_100_ms_slots():
    hw = fakehw.Led()
    d = LedDriver(hw)
    h = H(preset=1)  # 0x5: on, off, on, then dark
    for t in range(0, 2000, 50):
        d.update(h, t)
    want = []
    for slot in range(20):
        want += [(0x5 >> slot) & 1] * 2
    assert hw.levels == want
    d.update(h, 2000)  # the frame repeats
    assert hw.levels[-1] == 1


def check_driver_mask_is_pattern_for():
    # LedDriver.update (softhand_fw._native_ctl.led_update where the port has viper) shows pattern_for's mask
    d = LedDriver(fakehw.Led())
    n = 0
    for state in range(7):
        for fault in (0, P.FAULT_LEAK):
            for calib_ok in (0, 1):
                for lost, no in ((0, 0), (1, 0), (0, 1)):
                    for preset in range(6):
                        h = H(state, fault, calib_ok, lost, no, preset)
                        d.update(h, 1234)
                        assert d.mask == pattern_for(h), (state, fault, calib_ok, lost, no, preset)
                        n += 1
    assert n == 7 * 2 * 2 * 3 * 6
