# SPDX-License-Identifier: MIT
"""Closed-loop behaviour of the real firmware on the MicroPython VM against tests/fwplant.py.

One VM run (module fixture) plays every scenario and reports figures; each test checks one claim:
contact on a rigid object (and its detection delay), no contact in free space (NO_OBJECT, no false contact
from a single wild sample), force settles at target, a target change while holding is followed, release
vents, every limit trips its own fault (and vents the whole hand, latched until clear), stiffness cue
rigid vs soft, and an invalid or missing calibration blocks closed-loop actuation (sweep still works).
"""

import json

import pytest

from vmrun import run_vm

pytestmark = [pytest.mark.vm, pytest.mark.xdist_group("fw_closed_loop")]

SCRIPT = r"""
import json
import fwplant
CAL = %(cal)r
BAD = %(bad)r
MISSING = %(missing)r
R = {}

def rig(obj=-1, k=fwplant.RIGID_K, path=CAL):
    r = fwplant.Rig(path)
    for f in r.plant.fingers:
        f.obj_cdeg = obj
        f.obj_k = k
    return r

# ---- 1. rigid object: contact, delay, settling, stiffness, target change, release -------------------
r = rig(3000)
T = [0]
touch = [-1, -1, -1]; cross = [-1, -1, -1]; det = [-1, -1, -1]
acc = {"on": 0, "n": 0, "se": [0, 0, 0], "maxerr": [0, 0, 0], "esterr": [0, 0, 0]}
def watch(rr):
    T[0] += 5
    for i in range(3):
        pf = rr.plant.fingers[i]
        ff = rr.ctl.hand.fingers[i]
        if touch[i] < 0 and pf.fc_mN > 0:
            touch[i] = T[0]
        if cross[i] < 0 and pf.fc_mN > ff.threshold_mN():
            cross[i] = T[0]
        if det[i] < 0 and ff.state == 2:
            det[i] = T[0]
        if acc["on"]:
            e = pf.fc_mN - ff.target_mN
            acc["se"][i] += e * e
            acc["maxerr"][i] = max(acc["maxerr"][i], abs(e))
            acc["esterr"][i] = max(acc["esterr"][i], abs(ff.est.fc_mN - pf.fc_mN))
    if acc["on"] and 0:
        pass
r.watch = watch
R["grasp_reply"] = r.cmd("grasp plastic_cup")
r.run_ms(12000)
acc["on"] = 1
r.run_ms(3000)
acc["n"] = 600
R["rigid"] = {"touch_ms": touch, "cross_ms": cross, "detect_ms": det, "states": r.states(),
              "statuses": r.statuses(), "rmse": [int((s / 600) ** 0.5) for s in acc["se"]],
              "maxerr": acc["maxerr"], "esterr": acc["esterr"], "targets": [500, 500, 1000],
              "stiffness": [f.stiffness for f in r.ctl.hand.fingers],
              "max_true_fc": [f.max_fc_mN for f in r.plant.fingers]}
acc["on"] = 0
R["target_reply"] = r.cmd("target 800 800 1600")
r.run_ms(12000)
R["rigid_stiffness_after_target"] = [f.stiffness for f in r.ctl.hand.fingers]
acc["se"] = [0, 0, 0]; acc["maxerr"] = [0, 0, 0]; acc["on"] = 1
for i in range(3):
    pass
r.run_ms(3000)
R["target"] = {"rmse": [int((s / 600) ** 0.5) for s in acc["se"]], "maxerr": acc["maxerr"],
               "fc": r.true_fc(), "states": r.states()}
acc["on"] = 0
R["release_reply"] = r.cmd("release")
r.step()
R["release"] = {"duties_after_1_step": r.duties(), "states_after_1_step": r.states()}
r.run_ms(1500)
R["release"].update({"states_later": r.states(), "p_Pa": [f.p_Pa for f in r.plant.fingers],
                     "fc": r.true_fc(), "events": [e for e in r.events() if e.get("ev") != "state"]})

# ---- 2. free space: no contact, NO_OBJECT, vented; a single wild sample is not a contact --------------
r = rig(-1)
mx = [0]
seen_force = [0]
def watch2(rr):
    for i in range(3):
        mx[0] = max(mx[0], rr.ctl.hand.fingers[i].est.fc_mN)
        if rr.ctl.hand.fingers[i].state == 2:
            seen_force[0] = 1
r.watch = watch2
r.cmd("grasp plastic_cup")
r.run_ms(3000)
for i in range(3):
    r.plant.fingers[i].force_override = 65000   # one wild sample (~40 N) on every FSR
r.step()
for i in range(3):
    r.plant.fingers[i].force_override = -1
r.run_ms(9000)
R["free"] = {"max_fc_est": mx[0], "force_seen": seen_force[0], "statuses": r.statuses(),
             "states": r.states(), "duties": r.duties(), "max_true_fc": [f.max_fc_mN for f in r.plant.fingers]}

# ---- 3. soft object: stiffness cue ---------------------------------------------------------------------
r = rig(3000, fwplant.SOFT_K)
r.cmd("grasp 1500 1500 3000")
r.run_ms(14000)
R["soft"] = {"stiffness": [f.stiffness for f in r.ctl.hand.fingers],
             "slope": [f.stiff_slope for f in r.ctl.hand.fingers], "states": r.states()}

# ---- 4. limits ---------------------------------------------------------------------------------------
def fault_case(name, setup, trigger, undo, run_ms=6000, obj=-1):
    r = rig(obj)
    for c in setup:
        assert r.cmd(c).startswith("OK"), (name, c)
    t0 = [0]
    trigger(r)
    n = 0
    while r.ctl.hand.fault_code == 0 and n < run_ms // 5:
        r.step()
        n += 1
    h = r.ctl.hand
    out = {"code": h.fault_code, "finger": h.fault_finger, "channel": h.fault_channel, "after_ms": n * 5,
           "duties": r.duties(), "states": r.states(), "hand_state": h.state,
           "tele_fault": r.ctl.tele[3]}
    undo(r)
    r.run_ms(500)
    out["latched"] = h.fault_code
    out["duties_latched"] = r.duties()
    out["grasp_while_fault"] = r.cmd("grasp plastic_cup")[:20]
    out["clear"] = r.cmd("clear")[:40]
    r.run_ms(200)
    out["after_clear"] = {"state": h.state, "code": h.fault_code}
    out["events"] = [e for e in r.events() if e.get("ev") == "fault"]
    R["fault_" + name] = out

def nop(r):
    pass
def grasp(r):
    r.cmd("grasp plastic_cup")
fault_case("max_duty", ["set max_duty 20000"], grasp, nop)
fault_case("inflation", ["set max_inflate_ms 2000"], grasp, nop)
fault_case("pressure", ["set max_pressure 20000"], grasp, nop)
def push(r):
    r.cmd("grasp plastic_cup")
    r.run_ms(8000)
    for f in r.plant.fingers:
        f.obj_cdeg -= 1500            # the object is pushed into the hand
fault_case("ceiling", ["set ceiling 1500"], push, nop, obj=3000)
def bend_open(r):
    r.plant.fingers[1].bend_override = 0
def bend_ok(r):
    r.plant.fingers[1].bend_override = -1
fault_case("rail_bend", [], bend_open, bend_ok)
def fsr_short(r):
    r.plant.fingers[2].force_override = 65535
def fsr_ok(r):
    r.plant.fingers[2].force_override = -1
fault_case("rail_force", [], fsr_short, fsr_ok)
def press_open(r):
    r.plant.fingers[0].press_override = 0
def press_ok(r):
    r.plant.fingers[0].press_override = -1
fault_case("rail_pressure", [], press_open, press_ok)
def grasp_then_rail(r):
    r.cmd("grasp plastic_cup")
    r.run_ms(6000)
    r.plant.fingers[1].bend_override = 65535
fault_case("rail_while_holding", [], grasp_then_rail, bend_ok, obj=3000)

# ---- 5. invalid / missing calibration blocks actuation ---------------------------------------------------
for name, path in (("bad", BAD), ("missing", MISSING)):
    r = rig(3000, path=path)
    out = {"hello": r.cmd("hello"), "grasp": r.cmd("grasp plastic_cup"), "target": r.cmd("target 1 1 1")}
    t = r.clk.us
    r.plant.schedule = [(t + 50000, 0), (t + 250000, 1)]
    r.plant.sched_i = 0
    mxd = [0]
    def w(rr):
        mxd[0] = max(mxd[0], max(rr.duties()))
    r.watch = w
    r.run_ms(2000)
    out["max_duty_after_press"] = mxd[0]
    out["tele_fault"] = r.ctl.tele[3]
    out["led_mask"] = r.ctl.led.mask
    out["button_events"] = [e for e in r.events() if e.get("ev") == "button"]
    out["sweep"] = r.cmd("sweep 1 1")
    r.run_ms(3000)
    out["sweep_duty"] = r.duties()
    R["calib_" + name] = out

print(json.dumps(R))
"""


@pytest.fixture(scope="module")
def res(tmp_path_factory):
    import fwplant
    from softhand_shared import calib

    d = tmp_path_factory.mktemp("cl")
    lib = fwplant.compile_mpy(d / "lib")
    good = calib.dumps(fwplant.test_calibration())
    (d / "calib.json").write_text(good)
    bad = json.loads(good)
    bad["fingers"][0]["threshold_mN"] += 1  # content changed, checksum not: corrupt
    (d / "bad.json").write_text(json.dumps(bad))
    out = run_vm(
        SCRIPT % {"cal": str(d / "calib.json"), "bad": str(d / "bad.json"), "missing": str(d / "missing.json")},
        path=[lib],
        heapsize="512k",
        timeout=200,
    )
    r = json.loads(out.strip().splitlines()[-1])
    print(json.dumps(r, indent=1))
    return r


def test_contact_detected_on_rigid_object(res):
    r = res["rigid"]
    assert res["grasp_reply"].startswith("OK grasp")
    assert r["states"] == [2, 2, 2]  # every finger switched to FORCE
    for i in range(3):
        assert r["touch_ms"][i] > 0 and r["detect_ms"][i] > 0
        # detection after the true contact force crossed the threshold: well under 100 ms
        assert 0 <= r["detect_ms"][i] - r["cross_ms"][i] < 60, r
        # from first touch (the thesis's measure, ~400 ms there at a 2 N threshold)
        assert r["detect_ms"][i] - r["touch_ms"][i] < 400, r
    print(
        "detection delay after threshold crossing (ms):",
        [r["detect_ms"][i] - r["cross_ms"][i] for i in range(3)],
        "after first touch (ms):",
        [r["detect_ms"][i] - r["touch_ms"][i] for i in range(3)],
    )


def test_no_contact_in_free_space(res):
    r = res["free"]
    assert r["force_seen"] == 0  # never switched to FORCE
    assert r["max_fc_est"] < 300  # estimate stays below every threshold
    assert r["statuses"] == [4, 4, 4]  # NO_OBJECT
    assert r["states"] == [0, 0, 0] and r["duties"] == [0, 0, 0]
    assert r["max_true_fc"] == [0, 0, 0]


def test_force_settles_at_target(res):
    r = res["rigid"]
    assert r["statuses"] == [3, 3, 3]  # HOLDING
    for i in range(3):
        assert r["rmse"][i] < 60, r  # over the last 3 s, true force vs target
        assert r["maxerr"][i] < 150, r
        assert r["esterr"][i] < 150, r  # estimate vs truth
    assert r["max_true_fc"][0] < 1000 and r["max_true_fc"][2] < 1600  # no crushing overshoot


def test_target_change_while_holding(res):
    assert res["target_reply"].startswith("OK target")
    r = res["target"]
    assert r["states"] == [2, 2, 2]
    for i in range(3):
        assert r["rmse"][i] < 80, r


def test_release_vents(res):
    r = res["release"]
    assert res["release_reply"].startswith("OK release")
    assert r["duties_after_1_step"] == [0, 0, 0]
    assert r["states_after_1_step"] == [3, 3, 3]
    assert r["states_later"] == [0, 0, 0]
    assert max(r["p_Pa"]) < 5000 and r["fc"] == [0, 0, 0]


@pytest.mark.parametrize(
    "name,code,channel",
    [
        ("max_duty", 1, 4),
        ("inflation", 2, 4),
        ("pressure", 4, 3),
        ("ceiling", 3, 2),
        ("rail_bend", 5, 1),
        ("rail_force", 5, 2),
        ("rail_pressure", 5, 3),
        ("rail_while_holding", 5, 1),
    ],
)
def test_limit_trips_its_fault(res, name, code, channel):
    r = res["fault_" + name]
    assert r["code"] == code, r
    assert r["channel"] == channel, r
    assert r["hand_state"] == 4 and r["states"] == [4, 4, 4], r  # the whole hand faults ...
    assert r["duties"] == [0, 0, 0], r  # ... and vents
    assert r["tele_fault"] == code
    assert r["latched"] == code and r["duties_latched"] == [0, 0, 0]  # latched after the cause is gone
    assert r["grasp_while_fault"].startswith("ERR grasp state")
    assert r["clear"].startswith("OK clear")
    assert r["after_clear"] == {"state": 0, "code": 0}
    assert len(r["events"]) == 1 and r["events"][0]["code"]


def test_rail_fault_names_finger(res):
    assert res["fault_rail_bend"]["finger"] == 2
    assert res["fault_rail_force"]["finger"] == 3
    assert res["fault_rail_pressure"]["finger"] == 1
    assert res["fault_rail_bend"]["after_ms"] >= 50  # 50 ms debounce of the rail check


def test_stiffness_cue(res):
    # the cue needs F_c to rise 300 mN above its value at contact: the 0.5 N targets (contact at ~0.3 N)
    # give it only with a controller that overshoots (ctl 0's P kick); it is never wrong, and known on every
    # finger once the target rose (0.8 / 1.6 N)
    assert all(s in (0, 1) for s in res["rigid"]["stiffness"]), res["rigid"]
    assert res["rigid_stiffness_after_target"] == [1, 1, 1]
    assert res["soft"]["stiffness"] == [2, 2, 2], res["soft"]


@pytest.mark.parametrize("name", ["bad", "missing"])
def test_invalid_calibration_blocks_actuation(res, name):
    r = res["calib_" + name]
    hello = json.loads(r["hello"].split(" ", 2)[2])
    assert hello["calib"] is False and hello["calib_reason"]
    assert ("checksum" in hello["calib_reason"]) if name == "bad" else ("missing" in hello["calib_reason"])
    assert r["grasp"].startswith("ERR grasp calib")
    assert r["target"].startswith("ERR target calib")
    assert r["max_duty_after_press"] == 0  # the button does nothing ...
    assert r["button_events"] and r["button_events"][0]["action"] == "refused"
    assert r["tele_fault"] == 6 and r["led_mask"] == 0x155  # ... but show the fault
    assert r["sweep"].startswith("OK sweep")  # the calibration sweep needs no model
    assert max(r["sweep_duty"]) > 0
