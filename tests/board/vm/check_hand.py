# SPDX-License-Identifier: MIT
"""hand.py: three fingers, presets (F1 + F2 = F3), calibration gate, hand-wide faults and the event ring."""

import rigkit
from softhand_shared import protocol as P
from softhand_fw import hand as H

TMP = "/tmp"


def check_presets_balance_the_two_sides():
    for name in P.PRESET_NAMES:
        t = P.PRESETS[name]
        assert t[0] + t[1] == t[2], name


def check_grasp_is_refused_without_calibration():
    r = rigkit.rig(TMP, "missing.json", valid=False)
    h = r.ctl.hand
    assert not h.calib_ok and h.calib_reason
    assert h.grasp_preset(0) == H.R_CALIB
    assert h.display_fault() == P.FAULT_CALIB


def check_target_rules():
    r = rigkit.rig(TMP)
    h = r.ctl.hand
    assert h.grasp_forces(0, 0, 0) == H.R_ZERO
    assert h.grasp_forces(-1, 0, 10) == H.R_RANGE
    assert h.grasp_forces(0, 0, r.ctl.params.ceiling_mN) == H.R_RANGE
    assert h.set_targets(100, 100, 200) == H.R_NOT_GRASPING
    assert h.grasp_preset(0) == H.R_OK and list(h.targets) == list(P.PRESETS[P.PRESET_NAMES[0]])
    assert h.grasp_preset(1) == H.R_BUSY
    assert h.set_targets(0, 500, 1000) == H.R_FINGER_ZERO


def check_a_fault_on_one_finger_vents_the_whole_hand():
    r = rigkit.rig(TMP)
    h = r.ctl.hand
    rigkit.ok(r.cmd("set max_duty 20000"))  # the output check trips once a ramp passes 30 %
    for i in range(3):
        rigkit.place(r, i, 9000)
    assert h.grasp_preset(0) == H.R_OK
    r.run_ms(12000)
    assert h.fault_code == P.FAULT_MAX_DUTY and 1 <= h.fault_finger <= 3
    assert r.duties() == [0, 0, 0]
    assert all(f.state == P.STATE_FAULT or f.valve.out_u16 == 0 for f in h.fingers)
    assert h.grasp_preset(0) == H.R_FAULT
    h.clear()
    assert h.fault_code == 0 and h.idle()


def check_event_ring_counts_what_it_drops():
    r = rigkit.rig(TMP)
    h = r.ctl.hand
    r.ctl.drain_events()
    for k in range(40):  # the ring holds 31
        h.push_ev(H.EV_PRESET, k % 3, 0, 0)
    assert h.ev_lost == 40 - 31
    evs = r.events()
    assert len(evs) == 31 and all(e["ev"] == "preset" for e in evs)
