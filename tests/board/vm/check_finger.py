# SPDX-License-Identifier: MIT
"""finger.py: one finger's switching controller (thesis fig. 4.9/4.10): ramp, contact, PI hold, release."""

import rigkit
from softhand_shared import protocol as P
from softhand_fw import config

TMP = "/tmp"


def check_approach_ramps_2_percent_every_200_ms():
    r = rigkit.rig(TMP)
    f = r.ctl.hand.fingers[2]
    rigkit.ok(r.cmd("grasp 0 0 1000"))
    assert f.state == P.STATE_APPROACH and r.ctl.hand.fingers[0].state == P.STATE_IDLE
    r.run_ms(1010)
    assert f.req_u16 == 5 * config.RAMP_STEP_U16, f.req_u16


def check_free_space_ends_as_no_object_and_vents():
    r = rigkit.rig(TMP)
    f = r.ctl.hand.fingers[2]
    rigkit.ok(r.cmd("grasp 0 0 1000"))
    top = 0
    for _ in range(14000 // 5):
        r.step()
        top = max(top, f.req_u16)
    assert top == config.MAX_CLOSURE_U16  # never above 90 %
    assert f.state == P.STATE_IDLE and f.status == P.STATUS_NO_OBJECT
    assert r.duties()[2] == 0


def check_contact_then_pi_holds_the_target():
    r = rigkit.rig(TMP)
    rigkit.place(r, 2, 4000)
    f = r.ctl.hand.fingers[2]
    rigkit.ok(r.cmd("grasp 0 0 1000"))
    states = set()
    for _ in range(20000 // 5):
        r.step()
        states.add(f.state)
    assert P.STATE_FORCE in states and f.state == P.STATE_FORCE
    assert f.status == P.STATUS_HOLDING, P.STATUS_NAMES[f.status]
    assert abs(f.est.fc_mN - 1000) <= f.hold_tol_mN(), f.est.fc_mN
    assert abs(r.true_fc()[2] - 1000) <= 250, r.true_fc()


def check_release_vents_then_idle():
    r = rigkit.rig(TMP)
    rigkit.place(r, 2, 4000)
    f = r.ctl.hand.fingers[2]
    rigkit.ok(r.cmd("grasp 0 0 1000"))
    r.run_ms(8000)
    rigkit.ok(r.cmd("release"))
    r.run_ms(20)
    assert f.state == P.STATE_RELEASE and r.duties()[2] == 0
    r.run_ms(1100)
    assert f.state == P.STATE_IDLE


def check_sweep_runs_its_cycles_and_reports_done():
    r = rigkit.rig(TMP)
    f = r.ctl.hand.fingers[0]
    rigkit.ok(r.cmd("sweep 1 1"))
    r.events()
    top = 0
    for _ in range(25000 // 5):
        r.step()
        top = max(top, f.req_u16)
        if f.state == P.STATE_IDLE:
            break
    assert f.state == P.STATE_IDLE
    assert top == config.SWEEP_MAX_U16
    assert {"ev": "sweep_done", "finger": 1} in r.events()  # the hand reports it to the host


def check_fault_vents_and_latches_until_clear():
    r = rigkit.rig(TMP)
    f = r.ctl.hand.fingers[1]
    rigkit.ok(r.cmd("duty 2 30000"))
    r.run_ms(50)
    assert r.duties()[1] == 30000 and f.state == P.STATE_MANUAL
    f.fault(P.FAULT_LEAK, 4)
    assert f.state == P.STATE_FAULT and f.valve.out_u16 == 0
    r.run_ms(100)
    assert f.state == P.STATE_FAULT and r.duties()[1] == 0
    f.clear()
    assert f.state == P.STATE_IDLE and f.fault_code == 0
