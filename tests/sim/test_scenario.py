# SPDX-License-Identifier: MIT
"""Headless scenarios (softhand_sim.scenario, run with the host's flash and calibration by
softhand.scenario_runner.run_scenario): the runner itself, then the real firmware on the VM
against the simulated hand, closed loop, with the thesis's protocols.

The firmware tests use a calibration made the product way ("calibration": "auto": a free-space sweep of
this hand in the sim, fitted by softhand.calibrate.fit_file), once per module. Budget: ~45 s.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from softhand import scenario_runner as S
from softhand_sim import scenario as simscenario

pytestmark = [pytest.mark.vm, pytest.mark.timeout(300), pytest.mark.xdist_group("sim_scenario")]

PLANT_SEED = 3
# The firmware is over its 128 KB budget today (tests/test_fw_heap.py; its own closed-loop tests run at
# 512k): these tests are about the simulated hand and the control loop, not the heap, so they give the VM
# room unless SOFTHAND_SIM_HEAPSIZE says otherwise. The product default stays vmproc.DEFAULT_HEAPSIZE.
FW_HEAP = os.environ.get("SOFTHAND_SIM_HEAPSIZE") or "512k"


def _flash(tmp_path, main_src):
    fl = tmp_path / "flash"
    fl.mkdir()
    (fl / "main.py").write_text(main_src)
    return fl


# ------------------------------------------------------------------------------------------ the runner
ECHO_MAIN = r"""
import sys, select, time
import simvm_world
W = simvm_world.world()
p = select.poll()
p.register(sys.stdin, select.POLLIN)
while True:
    if p.poll(0):
        line = sys.stdin.readline().strip()
        print("OK echo {\"line\": \"%s\", \"t_us\": %d}" % (line, W.now))
    time.sleep_ms(5)
"""


def test_host_lines_reach_the_board_at_their_virtual_time(tmp_path):
    fl = _flash(tmp_path, ECHO_MAIN)
    sc = {
        "duration_s": 2.0,
        "final_status": False,
        "events": [
            {"t": 0.5, "do": "host", "line": "first"},
            {"t": 1.25, "do": "host", "line": "second"},
            {"t": 1.25, "do": "host", "line": "third"},
        ],
    }
    r = simscenario.run_scenario(sc, flash_dir=fl, timeout_s=60)  # the sim alone
    assert r["error"] is None, r
    got = [(h["line"], h["reply"]["data"]["line"], h["reply"]["data"]["t_us"]) for h in r["host"]]
    assert [g[0] for g in got] == ["first", "second", "third"] == [g[1] for g in got]
    for (line, _, t_us), t in zip(got, (0.5, 1.25, 1.25)):
        assert t * 1e6 <= t_us <= t * 1e6 + 5100  # read at the board's next 5 ms loop turn
    assert r["outcome"] == "no_object" and r["timing"]["virtual_s"] == pytest.approx(2.0)


def test_resets_restart_the_vm_and_the_world_carries_on(tmp_path):
    main = r"""
import machine, time
import simvm_world
W = simvm_world.world()
print("BOOT", machine.reset_cause(), W.now // 1000)
pw = machine.PWM(machine.Pin(10), freq=60, duty_u16=0)
if W.boots == 1:
    pw.duty_u16(50000)
    time.sleep_ms(300)
    machine.reset()
while True:
    time.sleep_ms(10)
"""
    fl = _flash(tmp_path, main)
    sc = {
        "duration_s": 1.0,
        "final_status": False,
        "object": "rigid",
        "events": [{"t": 0.6, "do": "power_cut", "off_s": 0.2}],
    }
    r = simscenario.run_scenario(sc, flash_dir=fl, timeout_s=60)  # the sim alone
    assert r["error"] is None, r
    assert [e["kind"] for e in r["exits"]] == ["hard", "power", "done"]
    boots = [l.split() for l in r["console"] if l.startswith("BOOT")]
    assert [b[1] for b in boots] == ["1", "2", "1"]  # power-up, hard reset, power-up
    t = [int(b[2]) for b in boots]
    assert t[0] == 0 and 300 <= t[1] <= 310 and 800 <= t[2] <= 810  # one virtual clock across processes
    assert r["max_true_force_n"][0] > 0.5 and r["final_true_force_n"][0] == 0.0


def test_the_sim_alone_asks_its_caller_for_flash_and_calibration(tmp_path):
    # the simulator knows nothing of deploy or calibration (tests/test_layers.py): without the host's
    # runner (softhand.scenario_runner) a scenario needs its own flash and its own calibration
    with pytest.raises(S.ScenarioError, match="no flash"):
        simscenario.run_scenario({"duration_s": 1.0}, workdir=tmp_path / "w1")
    fl = _flash(tmp_path, "print('never runs')\n")
    for kind in ("auto", "workflow"):
        with pytest.raises(S.ScenarioError, match="scenario_runner"):
            simscenario.run_scenario(
                {"duration_s": 1.0, "calibration": kind}, flash_dir=fl, workdir=tmp_path / ("w" + kind)
            )
    assert not (fl / "calib.json").exists()
    with pytest.raises(S.ScenarioError, match="unknown calibration"):
        S.calibrate_scenario("guess", {"plant_seed": 1, "seed": 1}, tmp_path / "w3")


def test_scenario_validation():
    with pytest.raises(S.ScenarioError):
        S.load_scenario({"object": {"kind": "teapot"}})
    with pytest.raises(S.ScenarioError):
        S.load_scenario({"events": [{"t": 1, "do": "explode"}]})
    with pytest.raises(S.ScenarioError):
        S.load_scenario({"events": [{"t": 1, "do": "host"}]})
    for p in sorted((Path(__file__).resolve().parents[2] / "examples" / "scenarios").glob("*.json")):
        S.load_scenario(p)


# ------------------------------------------------------------------------------------------ firmware
@pytest.fixture(scope="module")
def calib(tmp_path_factory):
    d = tmp_path_factory.mktemp("autocal")
    obj, info = S.auto_calibration({"plant_seed": PLANT_SEED, "seed": 1}, d, timeout_s=240, heapsize=FW_HEAP)
    # The button runs the thesis preset here, not the default "auto": this hand's bend sensor is on nominal
    # constants (no `calibrate bend`), and auto's paper/plastic split by contact angle needs a calibrated
    # bend (a plastic cup read 22.0 deg on plant 3 and took the paper level, 1.8 N). Auto is tested on
    # workflow-calibrated hands (tests/system/test_auto_grasp.py, the bench's auto section).
    from softhand_shared import calib as calibmod

    obj = calibmod.seal(dict(obj, preset="plastic_cup"))
    p = d / "calib.json"
    from softhand_shared import calib as calibmod

    p.write_text(calibmod.dumps(obj))
    return p, info


def _run(calib, **sc):
    base = {"plant_seed": PLANT_SEED, "seed": 1, "calibration": str(calib[0])}
    base.update(sc)
    r = S.run_scenario(base, timeout_s=240, heapsize=FW_HEAP)
    assert r["error"] is None, json.dumps({k: r[k] for k in ("error", "console", "exits")}, indent=1)
    return r


def _thesis_trial(calib, kind, targets, seed):
    """Thesis 5.8: grasp to the targets, lift 30 cm, rotate +-90 deg about x, back; the object's fate."""
    return _run(
        calib,
        seed=seed,
        object={"kind": kind},
        duration_s=16.0,
        events=[
            {"t": 0.5, "do": "host", "line": "grasp %d %d %d" % targets},
            {"t": 6.0, "do": "lift", "height_m": 0.3, "duration_s": 1.0},
            {"t": 7.5, "do": "rotate", "deg": 90, "duration_s": 1.0},
            {"t": 9.0, "do": "rotate", "deg": -90, "duration_s": 2.0},
            {"t": 11.5, "do": "rotate", "deg": 0, "duration_s": 1.0},
            {"t": 13.0, "do": "lift", "height_m": 0.0, "duration_s": 1.0},
        ],
    )


def test_button_grasp_lift_rotate_holds_the_plastic_cup(calib):
    r = _run(
        calib,
        object={"kind": "plastic_cup"},
        duration_s=30.0,
        events=[
            {"t": 1.0, "do": "press_button", "hold_s": 0.15},
            {"t": 8.0, "do": "lift", "height_m": 0.3},
            {"t": 10.0, "do": "rotate", "deg": 90},
            {"t": 12.0, "do": "rotate", "deg": -90, "duration_s": 2.0},
            {"t": 15.0, "do": "rotate", "deg": 0},
        ],
    )
    assert r["outcome"] == "held", (r["outcome"], r["max_true_force_n"], r["plant_events"])
    assert r["board"]["final_status"] is not None
    assert max(r["max_true_force_n"]) < 1.6  # not crushed
    # The speed-up over real time (issue 3 asks >= 20x by CPU time) is a property of the machine as much as
    # of the code: under load it fell to 9.9x in CI. It is printed here and judged by `make bench`, never
    # asserted in a test (issue 12).
    t = r["timing"]
    assert t["virtual_s"] >= 30.0, t  # the whole scenario ran in virtual time
    print(
        "closed loop speed-up: %.1fx real time by CPU time, %.1fx by wall time (printed, not judged)"
        % (t["speedup_cpu"] or 0.0, t["speedup"] or 0.0)
    )


def test_cup_squeezed_too_hard_is_deformed_and_held_too_gently_drops(calib):
    hard = _thesis_trial(calib, "plastic_cup", (2000, 2000, 4000), seed=5)
    assert hard["outcome"] == "deformed", (hard["max_true_force_n"], hard["plant_events"])
    soft = _thesis_trial(calib, "paper_cup", (250, 250, 500), seed=6)
    assert soft["outcome"] == "dropped", (soft["max_true_force_n"], soft["plant_events"])
    assert any("dropped" in e[1] for e in soft["plant_events"])


def test_firmware_sweep_internal_force_differs_per_finger_and_is_not_linear(calib):
    info = calib[1]
    assert info["rows"] > 1000
    r = _run(
        calib,
        object={"kind": "none"},
        duration_s=14.0,
        record_telemetry=True,
        final_status=False,
        events=[{"t": 0.2, "do": "host", "line": "tele 100"}, {"t": 0.5, "do": "host", "line": "sweep all 1"}],
    )
    recs = r["telemetry"]["list"]
    curves = []
    for f in range(3):
        a = np.array([x["fingers"][f]["angle_cdeg"] / 100.0 for x in recs if x["fingers"][f]["state"] == 5])
        fm = np.array([x["fingers"][f]["fm_mN"] / 1000.0 for x in recs if x["fingers"][f]["state"] == 5])
        assert len(a) > 300 and fm.max() > 1.0  # free space, yet the FSR reads newtons (thesis 5.1.3)
        lin = np.polyfit(a, fm, 1)
        p4 = np.polyfit(a, fm, 4)
        r1 = np.sqrt(np.mean((np.polyval(lin, a) - fm) ** 2))
        r4 = np.sqrt(np.mean((np.polyval(p4, a) - fm) ** 2))
        assert r4 < 0.85 * r1, (f, r1, r4)
        curves.append(np.polyval(p4, [40.0, 70.0, 100.0]))
    curves = np.array(curves)
    assert (curves.max(axis=0) - curves.min(axis=0)).max() > 0.3, curves


def _manual_hold(calib, lpf_ml):
    """Thesis 5.2: one finger held at 50 % duty (manual, open loop); its FSR as the firmware reads it."""
    r = _run(
        calib,
        object={"kind": "none"},
        duration_s=3.0,
        record_telemetry=True,
        final_status=False,
        lpf_ml=lpf_ml,
        events=[{"t": 0.1, "do": "host", "line": "tele 100"}, {"t": 0.2, "do": "host", "line": "duty 1 32768"}],
    )
    raw = np.array(
        [
            x["fingers"][0]["force_raw"]
            for x in r["telemetry"]["list"]
            if x["fingers"][0]["state"] == 6 and x["t_ms"] > 250
        ]
    )  # MANUAL, valve driven
    faults = [e for e in r["faults"] if e.get("code") == "NOISE"]
    return raw, faults


def test_without_lpf_the_firmware_sees_the_fsr_shake(calib):
    raw, noise_faults = _manual_hold(calib, 0)
    filt, quiet = _manual_hold(calib, 30)
    # no filter: the chamber ripples at 60 Hz, the FSR shakes, the firmware's noise check trips and
    # vents (issue 7); with the 30 ml syringe the same hold is calm
    assert noise_faults and noise_faults[0]["channel"] == "force", noise_faults
    assert not quiet and len(filt) > 200
    jump_raw = np.median(np.abs(np.diff(raw))) if len(raw) > 3 else np.inf
    jump_filt = np.median(np.abs(np.diff(filt[50:])))
    assert jump_raw > 3.0 * jump_filt, (jump_raw, jump_filt)


def _ramp_events(finger=2, top_pct=70):
    ev = [{"t": 0.1, "do": "host", "line": "tele 100"}]
    t = 0.3
    for k in range(1, top_pct // 2 + 1):  # thesis 5.5/5.6: +2 % every 200 ms
        ev.append({"t": round(t, 3), "do": "host", "line": "duty %d %d" % (finger, k * 1311)})
        t += 0.2
    return ev, t


def test_rigid_stops_the_bending_soft_does_not_as_the_firmware_sees_it(calib):
    out = {}
    for kind in ("rigid", "soft"):
        ev, t_end = _ramp_events()
        r = _run(
            calib,
            object={"kind": kind, "contact_deg": 45.0},
            duration_s=t_end + 0.3,
            events=ev,
            record_telemetry=True,
            final_status=False,
            truth_period_ms=10,
            record_truth=True,
        )
        tr = r["truth"]
        k0 = next(i for i, x in enumerate(tr) if x["force_n"][1] > 0.05)
        t0 = tr[k0]["t"] * 1000
        tel = [x for x in r["telemetry"]["list"] if x["t_ms"] >= t0]
        a = np.array([x["fingers"][1]["angle_cdeg"] / 100.0 for x in tel])
        fm = np.array([x["fingers"][1]["fm_mN"] / 1000.0 for x in tel])
        out[kind] = (a[-10:].mean() - a[:10].mean(), fm[-10:].mean() - fm[:10].mean())
    assert out["rigid"][0] < 4.0 and out["rigid"][1] > 1.5, out  # angle stays, force rises (thesis 5.6)
    assert out["soft"][0] > 15.0, out  # the hat lets the finger bend on


def test_workflow_calibration_measures_this_hands_sensors_then_the_scenario_runs(
    tmp_path, monkeypatch, workflow_plant1
):
    """ "calibration": "workflow": the user's whole calibration (softhand.workflow: deploy with mpremote, bend
    two-point, FSR with known weights, sweep, fit, flash) on a real-time virtual board of this hand, then the
    scenario on that calibration. The workflow's run is conftest's workflow_plant1 (hand 1, the bench's
    settings, made once per session): the scenario runner's call is checked against the real function's
    signature and gets that run's result."""
    import inspect

    from softhand import workflow

    real, calls = workflow.calibrate_virtual_hand, []

    def recorded_run(*args, **kw):
        call = inspect.signature(real).bind(*args, **kw)
        call.apply_defaults()
        calls.append(call.arguments)
        return json.loads(json.dumps(workflow_plant1["res"]))

    monkeypatch.setattr(workflow, "calibrate_virtual_hand", recorded_run)
    r = S.run_scenario(
        {
            "plant_seed": 1,
            "seed": 2,
            "calibration": "workflow",
            "calibration_cycles": 2,
            "object": {"kind": "rigid"},
            "duration_s": 12.0,
            "record_telemetry": True,
            "events": [
                {"t": 0.5, "do": "host", "line": "tele 50"},
                {"t": 0.6, "do": "host", "line": "grasp 2000 2000 2000"},
            ],
        },
        timeout_s=280,
        heapsize=FW_HEAP,
        workdir=tmp_path / "w",
    )
    assert r["error"] is None, r.get("console")
    # the runner asked for the workflow on the scenario's hand with its settings (those of the shared run)
    assert len(calls) == 1, calls
    assert (calls[0]["plant_seed"], calls[0]["cycles"], calls[0]["speed"]) == (1, 2, 1.0), calls
    assert calls[0]["quick"] is False
    info = r["calibration"]
    assert info["source"] == "workflow" and info["cycles"] == 2 and info["sweep"]["gaps"] == 0
    assert all(1 <= d <= 10 for d in info["degrees"].values())
    # the bend and FSR constants are this hand's, not the nominal ones
    from softhand import calibrate

    nom = calibrate.nominal_calibration()["fingers"]
    got = [info["sensors"][str(f)] for f in (1, 2, 3)]
    assert [g["r0_ohm"] for g in got] != [n["bend"]["r0_ohm"] for n in nom]
    assert [g["fsr_mN_per_uS_q8"] for g in got] != [n["fsr"]["mN_per_uS_q8"] for n in nom]
    assert [g["finger"] for g in info["fsr_gain"]] == [1, 2, 3]
    # and the firmware grasps with it: every finger detects the can and controls force
    last = r["telemetry"]["list"][-1]
    assert all(f["state"] == 2 for f in last["fingers"]), last
