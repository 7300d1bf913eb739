# SPDX-License-Identifier: MIT
"""Issue 5 on the simulated hand: the firmware on the MicroPython VM, the button and no host at all.

The scenario runner attaches nothing to the serial port until its closing `status` (``final_status``);
what the hand does is read from the simulator's truth log (true forces, valve duties, object state).
The firmware-only variants (test plant, scripted serial) are in test_fw_standalone.py; the host that
attaches mid-hold and is killed is test_rel_vboard.py::test_host_killed_mid_hold_changes_nothing; the
watchdog on the simulated hand is test_cp_sim.py::test_stalled_loop_is_reset_by_the_watchdog.
"""

import json

import pytest

from softhand import scenario_runner as S
from softhand_shared import calib as calibmod

pytestmark = [pytest.mark.vm, pytest.mark.xdist_group("standalone_sim")]

PLANT_SEED = 2


@pytest.fixture(scope="module")
def calib(tmp_path_factory):
    d = tmp_path_factory.mktemp("autocal")
    obj, _ = S.auto_calibration({"plant_seed": PLANT_SEED, "seed": 1}, d, timeout_s=240)
    p = d / "calib.json"
    p.write_text(calibmod.dumps(obj))
    return p


def _run(calib, **sc):
    base = {"plant_seed": PLANT_SEED, "seed": 3, "calibration": str(calib), "record_truth": True, "truth_period_ms": 20}
    base.update(sc)
    r = S.run_scenario(base, timeout_s=300)
    assert r["error"] is None, json.dumps({k: r.get(k) for k in ("error", "console", "exits")}, indent=1)
    return r


def _between(truth, t0, t1):
    return [q for q in truth if t0 <= q["t"] < t1]


def test_press_grasps_holds_30s_through_lift_and_rotation_then_press_releases(calib):
    """Bouncy short press -> auto grasp (the workflow's preset; a cup on a nominal-bend hand: 0.4/0.4/0.8 N) -> 30 s hold ->
    lift 30 cm, +-90 deg -> press -> released."""
    r = _run(
        calib,
        object={"kind": "plastic_cup"},
        duration_s=52.0,
        events=[
            {"t": 1.0, "do": "press_button", "hold_s": 0.15, "bounce": True},
            {"t": 36.0, "do": "lift", "height_m": 0.3, "duration_s": 1.0},
            {"t": 38.0, "do": "rotate", "deg": 90, "duration_s": 1.0},
            {"t": 40.0, "do": "rotate", "deg": -90, "duration_s": 2.0},
            {"t": 43.0, "do": "rotate", "deg": 0, "duration_s": 1.0},
            {"t": 45.0, "do": "press_button", "hold_s": 0.15, "bounce": True},
        ],
    )
    tr = r["truth"]
    hold = _between(tr, 6.0, 45.0)  # from shortly after the grasp to the releasing press
    assert hold and all(q["object"] == "held" for q in hold), sorted({q["object"] for q in hold})
    # one action per bouncy press: the valves never fall back to 0 during the hold (a doubled press
    # would have released right after the grasp)
    assert all(min(q["duty_u16"]) > 0 for q in hold), min(min(q["duty_u16"]) for q in hold)
    # this hand keeps the nominal bend constants (auto_calibration, no `calibrate bend`): the auto grasp says
    # so and gives every wide object the gentlest level (classify.bend_nominal), whichever of crushable or
    # rigid its slope alone gives; that level (0.4/0.4/0.8 N) held over the 30 s hold before the lift
    st = r["board"]["final_status"]
    assert st["preset"] == "auto" and st["object"]["bend"] == "nominal", st["object"]
    assert st["object"]["class"] in ("crushable", "rigid"), st["object"]
    still = _between(tr, 10.0, 35.0)
    means = [sum(q["force_n"][i] for q in still) / len(still) for i in range(3)]
    assert st["targets"] == [400, 400, 800], st["targets"]
    assert means == pytest.approx([0.4, 0.4, 0.8], abs=0.25), means
    after = _between(tr, 47.0, 52.0)
    assert all(max(q["duty_u16"]) == 0 for q in after)  # released: every valve vented
    assert r["outcome"] == "released", (r["outcome"], r["object"])
    assert not r["object"]["deformed"] and not r["object"]["dropped"]
    print(
        "\nheld 0.4/0.4/0.8 N (auto, crushable): mean true force over the 30 s hold %s N; max %s N; outcome %s"
        % ([round(m, 3) for m in means], r["max_true_force_n"], r["outcome"])
    )


def test_long_press_selects_the_next_preset_for_the_next_grasp(calib):
    """Long press (1.5 s) -> next preset (after the workflow's `auto`: plastic cup, 0.5/0.5/1 N) -> short
    press grasps with it, not with what auto would give the can (2/2/4 N)."""
    r = _run(
        calib,
        object={"kind": "rigid"},
        duration_s=16.0,
        events=[
            {"t": 1.0, "do": "press_button", "hold_s": 1.5, "bounce": True},
            {"t": 4.0, "do": "press_button", "hold_s": 0.15, "bounce": True},
        ],
    )
    tr = r["truth"]
    assert all(max(q["duty_u16"]) == 0 for q in _between(tr, 0.0, 4.0))  # the long press grasped nothing
    still = _between(tr, 12.0, 16.0)
    means = [sum(q["force_n"][i] for q in still) / len(still) for i in range(3)]
    st = r["board"]["final_status"]
    assert st["preset"] == "plastic_cup" and st["targets"] == [500, 500, 1000], st
    assert st["object"] is None, st["object"]  # a fixed preset: no classification
    assert st["button_presses"] == 2, st  # two bouncy presses, two actions
    # and the hand squeezes with it: the cup level, well below the can's auto level
    assert means == pytest.approx([0.5, 0.5, 1.0], abs=0.3), means
    print(
        "\nafter one long press: preset %s, targets %s mN, true force held %s N"
        % (st["preset"], st["targets"], [round(m, 3) for m in means])
    )
