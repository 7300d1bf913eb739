# SPDX-License-Identifier: MIT
"""The whole hand's control step allocates nothing: >= 10,000 steps under micropython.heap_lock() on the VM.

The steps cover every finger state (approach, force/holding with the three force controllers (ctl 0, 1
and 2, switched while holding, ctl 2 also from contact), target change, release, sweep, manual,
fault + clear) and button presses, on both profiles (pico: through the CD74HC4067 mux; esp32s3: native
ADC with attenuation), and include the telemetry encoding. Any allocation raises MemoryError inside the
lock and fails the test. The heap here is 256 KB because the test plant (fwplant, ~16 KB) shares it; the
128 KB figure for the controller alone is test_fw_heap.py's.
"""

import json

import pytest

from vmrun import run_vm

pytestmark = pytest.mark.vm

SCRIPT = r"""
import gc, json, micropython
gc.collect()
m0 = gc.mem_alloc()
from softhand_fw import app, profiles
import fwplant
path = %(path)r
with open(path) as f:
    c = json.load(f)
plant = fwplant.Plant(c)
prof = profiles.PROFILES[%(profile)r]
m = fwplant.FakeMachine(plant, prof)
clk = fwplant.FakeClock(plant, m)
ctl = app.build(prof, clk, path, m)
del c
gc.collect()
boot = gc.mem_alloc()
peak = boot
enc = ctl.enc
for f in plant.fingers:
    f.obj_cdeg = 3000

seen_st = bytearray(8)
seen_ss = bytearray(8)
fingers = ctl.hand.fingers

def run(n):
    k = 0
    tot = 0
    while k < n:
        clk.sleep_us(5000)
        ctl.step(clk.ticks_us())
        tot += enc.encode(ctl.tele)
        for i in range(3):
            seen_st[fingers[i].state] = 1
            seen_ss[fingers[i].status] = 1
        k += 1
    return tot

locked = 0
def phase(cmd, n):
    global locked, peak
    if cmd:
        r = ctl.handle_line(cmd)
        assert r.startswith(b"OK"), r
    ctl.drain_events()
    a = gc.mem_alloc()
    if a > peak:
        peak = a
    gc.collect()
    micropython.heap_lock()
    try:
        run(n)
    finally:
        micropython.heap_unlock()
    locked += n

phase(b"grasp plastic_cup", 2400)
phase(b"target 700 700 1400", 1000)
phase(b"set ctl %%d" %% (1 - ctl.params.ctl), 600)   # the other force controller, switched while holding
phase(b"target 900 900 1800", 600)
phase(b"set ctl %%d" %% (1 - ctl.params.ctl), 200)
phase(b"set ctl 2", 400)                 # ctl 2 (feedforward, issue 15), switched to while holding
phase(b"target 700 700 1400", 800)       # its feedforward move, pulse, settling and re-identification
phase(b"release", 300)
phase(b"grasp plastic_cup", 2400)        # ctl 2 from contact (its plant model starts in the step)
phase(b"set ctl 1", 200)                 # and switched away while holding
phase(b"release", 300)
for f in plant.fingers:
    f.obj_cdeg = -1
phase(b"grasp paper_cup", 2800)          # free space: ramps to max closure -> NO_OBJECT
phase(b"sweep 2 1", 1200)
phase(b"duty 3 30000", 200)
phase(b"duty 3 0", 100)
plant.fingers[0].bend_override = 0        # open bend divider -> ADC_RAIL fault
phase(None, 100)
plant.fingers[0].bend_override = -1
phase(b"clear", 100)
for f in plant.fingers:
    f.obj_cdeg = 3000
t = clk.us
plant.schedule = [(t + 100000, 0), (t + 102000, 1), (t + 104000, 0), (t + 300000, 1),   # bouncy short press
                  (t + 8000000, 0), (t + 9300000, 1)]                                   # long press
plant.sched_i = 0
phase(None, 2000)
gc.collect()
print(json.dumps({"locked_steps": locked, "boot_alloc": boot - m0, "boot_total": boot, "peak": peak,
                  "heap_free": gc.mem_free(), "states": [k for k in range(8) if seen_st[k]],
                  "statuses": [k for k in range(8) if seen_ss[k]],
                  "presses": ctl.button.presses, "tele_hz": ctl.tele_hz, "preset": ctl.hand.preset_idx}))
"""


@pytest.fixture(scope="module")
def mpy_lib(tmp_path_factory):
    import fwplant

    return fwplant.compile_mpy(tmp_path_factory.mktemp("lib"))


@pytest.mark.parametrize("profile", ["pico", "esp32s3"])
def test_control_step_allocates_nothing(tmp_path, profile, mpy_lib):
    import fwplant
    from softhand_shared import calib

    (tmp_path / "calib.json").write_text(calib.dumps(fwplant.test_calibration()))
    out = run_vm(
        SCRIPT % {"path": str(tmp_path / "calib.json"), "profile": profile},
        path=[mpy_lib],
        heapsize="256k",
        timeout=120,
    )
    r = json.loads(out.strip().splitlines()[-1])
    print("VM figures (%s): %s" % (profile, r))
    assert r["locked_steps"] >= 10000
    # every finger state but FAULT-while-locked was visited with the heap locked
    assert {0, 1, 2, 3, 4, 5, 6} <= set(r["states"])
    assert {1, 2, 3, 4, 6} <= set(r["statuses"])
    assert r["presses"] == 2  # the bouncy press counted once, plus the long press
    assert r["preset"] == 1  # long press advanced plastic_cup -> paper_cup
