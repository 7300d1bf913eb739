# SPDX-License-Identifier: MIT
"""The closed-loop grasp on the simulated hand (the World of host/softhand_sim) on the CircuitPython backend.

Same runner (softhand.scenario_runner.run_scenario), same World, same scenario as
tests/sim/test_scenario.py's plastic-cup test on the ``machine`` backend: a button press grasps the cup
(preset plastic_cup, thesis 5.8), it is lifted 30 cm and rotated +-90 deg, and must be held, not crushed.
Only the board differs: tests/cpfake/cpsim_boot.py starts the VM as CircuitPython does (read-only
CIRCUITPY drive laid out by ``softhand deploy --circuitpy``, boot.py then code.py, fake analogio/pwmio/
digitalio/keypad/supervisor/microcontroller modules backed by the World's pins, ADC, PWM and clock).
The calibration is made once the product way (S.auto_calibration) and used by both backends.
"""

import json
from pathlib import Path

import pytest

from softhand import circuitpy
from softhand import scenario_runner as S
from softhand_sim import vmproc

ROOT = Path(__file__).resolve().parents[2]
CPFAKE = ROOT / "tests" / "cpfake"
PLANT_SEED = 3
# Heaps: this test compares backends, it does not measure memory (tests/test_fw_heap.py does). The
# CircuitPython run compiles .py sources at import (CircuitPython's .mpy is another format), hence 1 MB.
MACHINE_HEAP = "512k"
CP_HEAP = "1m"
pytestmark = [pytest.mark.vm, pytest.mark.timeout(300), pytest.mark.xdist_group("cp_sim")]

GRASP = {
    "object": {"kind": "plastic_cup"},
    "duration_s": 20.0,
    "events": [
        {"t": 1.0, "do": "press_button", "hold_s": 0.15},
        {"t": 8.0, "do": "lift", "height_m": 0.3},
        {"t": 10.0, "do": "rotate", "deg": 90},
        {"t": 12.0, "do": "rotate", "deg": -90, "duration_s": 2.0},
        {"t": 15.0, "do": "rotate", "deg": 0},
        {"t": 16.0, "do": "host", "line": "hello"},
    ],
}


def _cp_launcher(mp):
    """Point the runner's VM launch at cpsim_boot.py with cpfake first on MICROPYPATH."""
    real_env = vmproc.vm_env

    def vm_env(base=None, mpy=True):
        env = real_env(base, mpy)
        sim = env["MICROPYPATH"]
        env["MICROPYPATH"] = str(CPFAKE) + ":" + sim
        env["CPSIM_VM_DIR"] = str(vmproc.VM_DIR)
        env["CPFAKE_DIR"] = str(CPFAKE)
        return env

    def vm_argv(config_path, interactive=False, heapsize=None):
        # .py sources compile on the VM at import (CircuitPython's .mpy format is not MicroPython's)
        return [vmproc.micropython_path(), "-X", "heapsize=" + CP_HEAP, str(CPFAKE / "cpsim_boot.py"), str(config_path)]

    mp.setattr(vmproc, "vm_env", vm_env)
    mp.setattr(vmproc, "vm_argv", vm_argv)


@pytest.fixture(scope="module")
def calib_path(tmp_path_factory):
    d = tmp_path_factory.mktemp("cpsim_cal")
    obj, _ = S.auto_calibration({"plant_seed": PLANT_SEED, "seed": 1}, d, timeout_s=240, heapsize=MACHINE_HEAP)
    # The button runs the thesis preset here, not the default "auto": this hand's bend sensor is on nominal
    # constants (no `calibrate bend`), and auto's paper/plastic split by contact angle needs a calibrated
    # bend (a plastic cup read 22.0 deg on plant 3 and took the paper level, 1.8 N). Auto is tested on
    # workflow-calibrated hands (tests/system/test_auto_grasp.py, the bench's auto section).
    from softhand_shared import calib as calibmod

    obj = calibmod.seal(dict(obj, preset="plastic_cup"))
    from softhand_shared import calib as calibmod

    p = d / "calib.json"
    p.write_text(calibmod.dumps(obj))
    return p


# the main loop hangs for 3 s while holding: the watchdog (fed by watchdog.py's Timer only while the loop
# beats) must reset the board, which comes back vented and running
STALL = {
    "object": {"kind": "rigid"},
    "duration_s": 10.0,
    "events": [
        {"t": 0.5, "do": "host", "line": "grasp plastic_cup"},
        {"t": 5.0, "do": "stall", "s": 3.0},
        {"t": 9.5, "do": "host", "line": "hello"},
    ],
}


def _pair(calib_path, tmp_path_factory, scenario):
    """(machine result, CircuitPython result) of one scenario."""
    base = {"plant_seed": PLANT_SEED, "seed": 1, "calibration": str(calib_path)}
    base.update(scenario)
    m = S.run_scenario(dict(base), timeout_s=240, heapsize=MACHINE_HEAP)
    drive = tmp_path_factory.mktemp("cpsim") / "CIRCUITPY"
    drive.mkdir()
    (drive / "boot_out.txt").write_text("Adafruit CircuitPython (simulated) on a Raspberry Pi Pico\n")
    circuitpy.deploy_circuitpy(drive, profile="pico")
    with pytest.MonkeyPatch.context() as mp:
        _cp_launcher(mp)
        c = S.run_scenario(dict(base), flash_dir=drive, timeout_s=240)
    for r in (m, c):
        print(
            json.dumps(
                {
                    k: r.get(k)
                    for k in ("outcome", "max_true_force_n", "final_true_force_n", "error", "timing", "exits")
                },
                default=str,
            )
        )
    return m, c


@pytest.fixture(scope="module")
def runs(calib_path, tmp_path_factory):
    return _pair(calib_path, tmp_path_factory, GRASP)


@pytest.fixture(scope="module")
def stall_runs(calib_path, tmp_path_factory):
    return _pair(calib_path, tmp_path_factory, STALL)


def _ok(r):
    assert r["error"] is None, json.dumps({k: r.get(k) for k in ("error", "console", "exits")}, indent=1, default=str)


def test_cup_held_on_the_circuitpython_backend(runs):
    m, c = runs
    _ok(c)
    assert c["outcome"] == "held", (c["outcome"], c["max_true_force_n"], c.get("plant_events"), c.get("console"))
    assert max(c["max_true_force_n"]) < 1.6  # not crushed
    hello = [h for h in c["host"] if h["line"] == "hello"][0]["reply"]["data"]
    assert hello["fw"] == circuitpy.fw_version()
    assert any(e.get("ev") == "button" for e in c["events"]), c["events"]
    assert any(e.get("ev") == "boot" and e.get("calib") for e in c["events"]), c["events"]


def test_same_outcome_as_the_machine_backend(runs):
    m, c = runs
    _ok(m)
    _ok(c)
    assert m["outcome"] == c["outcome"] == "held"
    for fm, fc in zip(m["final_true_force_n"], c["final_true_force_n"]):
        assert abs(fm - fc) < 0.25, (m["final_true_force_n"], c["final_true_force_n"])


def test_stalled_loop_is_reset_by_the_watchdog(stall_runs):
    m, c = stall_runs
    for r in (m, c):
        _ok(r)
        kinds = [e["kind"] for e in r["exits"]]
        assert kinds == ["watchdog", "done"], r["exits"]
        boots = [e for e in r["events"] if e.get("ev") == "boot"]
        assert len(boots) == 2, boots
        assert max(r["final_true_force_n"]) < 0.05  # vented after the reset
        hello = [h for h in r["host"] if h["line"] == "hello"][0]["reply"]
        assert hello is not None and hello["data"]["fw"] == circuitpy.fw_version()  # running again
    cp_boots = [e for e in c["events"] if e.get("ev") == "boot"]
    assert [b["reset_cause"] for b in cp_boots] == ["POWER_ON", "WATCHDOG"]
