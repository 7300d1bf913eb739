# SPDX-License-Identifier: MIT
"""The firmware on its CircuitPython backend (hal_circuitpy + tests/cpfake) under the real MicroPython VM.

The closed-loop grasp runs twice, in two VM processes, against the same plant (tests/fwplant): once on
the ``machine`` backend (fwplant.Rig, as tests/test_fw_closed_loop.py does) and once on CircuitPython's
modules (analogio, pwmio, digitalio, keypad, supervisor, microcontroller) from a CIRCUITPY drive laid
out by ``softhand deploy --circuitpy``. The same estimation and control code must reach the same result.
The CircuitPython run also crosses supervisor.ticks_ms()'s 2**29 wrap, stores a calibration sent over
the protocol in nvm while the drive is read-only, takes over a newer calib.json from the host, gets a
button press through keypad and feeds microcontroller.watchdog from the polled Timer.
"""

import json
from pathlib import Path

import pytest

from softhand import circuitpy
from softhand_shared import calib
from vmrun import run_vm

ROOT = Path(__file__).resolve().parents[1]
CPFAKE = ROOT / "tests" / "cpfake"
pytestmark = [pytest.mark.vm, pytest.mark.timeout(240)]

# The same grasp on either backend: rigid object at 30 deg, thesis preset plastic_cup (0.5/0.5/1 N),
# 12 s to settle, then 3 s of force error against the true contact force, then release.
SCENARIO = r"""
def scenario(r, R):
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
        f.obj_k = fwplant.RIGID_K
    R["grasp"] = r.cmd("grasp plastic_cup")
    r.run_ms(12000)
    se = [0, 0, 0]
    mx = [0, 0, 0]
    n = 600
    for _ in range(n):
        r.step()
        for i in range(3):
            e = r.plant.fingers[i].fc_mN - r.ctl.hand.fingers[i].target_mN
            se[i] += e * e
            mx[i] = max(mx[i], abs(e))
    R["rmse_mN"] = [int((s / n) ** 0.5) for s in se]
    R["maxerr_mN"] = mx
    R["fc_mN"] = [f.fc_mN for f in r.plant.fingers]
    R["states"] = [f.state for f in r.ctl.hand.fingers]
    R["statuses"] = [f.status for f in r.ctl.hand.fingers]
    R["fault"] = r.ctl.hand.fault_code
    R["release"] = r.cmd("release")
    r.run_ms(1500)
    R["duty_after_release"] = [r.ctl.board.valves[i].last_u16 for i in range(3)]
    R["states_after_release"] = [f.state for f in r.ctl.hand.fingers]
"""

MACHINE_RUN = (
    SCENARIO
    + r"""
import json, fwplant
R = {"backend": "machine"}
r = fwplant.Rig(%(cal)r)
scenario(r, R)
print(json.dumps(R))
"""
)

CP_RUN = (
    SCENARIO
    + r"""
import json, os, fwplant, cprig, _cpworld as W
from softhand_fw import profiles as _p
PROF = _p.PROFILES["pico"]
with open(%(flash)r + "/calib.json") as f:
    CAL = json.load(f)
plant = fwplant.Plant(CAL)
fm = fwplant.FakeMachine(plant, PROF)
fc = fwplant.FakeClock(plant, fm)
cprig.boot(%(flash)r, fm, fc, %(cpfake)r)
import supervisor, microcontroller, pwmio, keypad
R = {"backend": "circuitpy"}
def J(reply):
    return json.loads(reply[reply.index("{"):])
r = cprig.CPRig()
r.plant = plant
from softhand_fw import hal
R["classes"] = [type(x).__name__ + "@" + type(x).__module__ for x in (r.ctl.board, r.clk, r.ctl.board.valves[0], r.ctl.board.button)]
R["calib_source"] = r.ctl.hand.calib_source
R["pwm"] = [[v.pwm.frequency, v.pwm.pin.id] for v in r.ctl.board.valves]
t0 = supervisor.ticks_ms()
scenario(r, R)
R["cp_ticks"] = [t0, supervisor.ticks_ms()]
R["steps"] = r.ctl.steps
R["step_dt_us"] = [r.dt_min, r.dt_max]

# the control step allocates nothing on this backend either: approach, contact and holding under
# heap_lock (the sleeps between steps stay unlocked: the fake time.sleep is Python, CircuitPython's is C)
import micropython
R["locked_grasp"] = r.cmd("grasp plastic_cup")
locked = {"steps": 0, "memerr": 0}
for _ in range(2400):
    r.clk.sleep_us(5000)
    now = r.clk.ticks_us()
    micropython.heap_lock()
    try:
        r.ctl.step(now)
        locked["steps"] += 1
    except MemoryError:
        locked["memerr"] += 1
    finally:
        micropython.heap_unlock()
locked["states"] = [f.state for f in r.ctl.hand.fingers]
locked["fc_mN"] = [f.fc_mN for f in plant.fingers]
R["locked"] = locked
r.cmd("release")
r.run_ms(1500)

# the drive is read-only to code, as on CircuitPython without a boot.py remount
try:
    open("/probe.txt", "w")
    R["readonly"] = False
except OSError as e:
    R["readonly"] = e.args[0]

# calibration over the protocol: lands in nvm (the drive refuses it), survives a "reset"
from softhand_shared import calib
new = dict(CAL)
new.pop("checksum")
new["board"] = "sent over serial"
new = calib.seal(new)
text = calib.dumps(new).encode()
R["cal_begin"] = r.cmd("calib begin %%d %%s" %% (len(text), calib.crc32_hex(text)))
for i in range(0, len(text), 64):
    r.cmd("calib data " + "".join("%%02x" %% b for b in text[i:i + 64]))
R["cal_commit"] = r.cmd("calib commit")
with open("/calib.json") as f:
    R["file_unchanged"] = json.load(f)["board"] == CAL["board"]
r2 = cprig.CPRig()
R["after_reset"] = [r2.ctl.hand.calib_source, J(r2.cmd("calib show"))["calibration"]["board"]]

# the host writes a newer calib.json onto the drive (CircuitPython reloads): the file wins over nvm
newer = dict(CAL)
newer.pop("checksum")
newer["board"] = "copied by the host"
newer = calib.seal(newer)
W.mount(%(flash)r, False)
with open("/calib.json", "w") as f:
    f.write(calib.dumps(newer))
W.mount(%(flash)r, True)
r3 = cprig.CPRig()
R["after_host_write"] = [r3.ctl.hand.calib_source, J(r3.cmd("calib show"))["calibration"]["board"]]
r4 = cprig.CPRig()
R["next_boot"] = [r4.ctl.hand.calib_source, J(r4.cmd("calib show"))["calibration"]["board"]]
microcontroller.nvm.erase()          # a power cut during the nvm write: back to the file
r5 = cprig.CPRig()
R["after_nvm_loss"] = [r5.ctl.hand.calib_source, J(r5.cmd("calib show"))["calibration"]["board"]]

# with the drive writable for code (boot.py saw softhand_rw) a commit also replaces calib.json, so the
# drive shows what the board uses, and the next start does not take the file over again
W.mount(%(flash)r, False)
rw = dict(CAL)
rw.pop("checksum")
rw["board"] = "written by the board"
rw = calib.seal(rw)
text = calib.dumps(rw).encode()
r5.cmd("calib begin %%d %%s" %% (len(text), calib.crc32_hex(text)))
for i in range(0, len(text), 64):
    r5.cmd("calib data " + "".join("%%02x" %% b for b in text[i:i + 64]))
R["rw_commit"] = r5.cmd("calib commit")[:9]
with open("/calib.json") as f:
    R["rw_file"] = json.load(f)["board"]
r5 = cprig.CPRig()
R["rw_next_boot"] = [r5.ctl.hand.calib_source, J(r5.cmd("calib show"))["calibration"]["board"]]
W.mount(%(flash)r, True)

# button through keypad.Keys: one 200 ms press -> one short press event from the firmware
r6 = r5
r6.plant = plant
t = fc.us
plant.schedule = [(t + 100000, 0), (t + 300000, 1)]
plant.sched_i = 0
r6.run_ms(1000)
evs = []
for line in r6.ctl.drain_events():
    evs.append(json.loads(line.decode()[3:]))
R["button_events"] = [e for e in evs if e.get("ev") == "button"]
R["keys_scans"] = r6.ctl.board.button.keys.scans

# watchdog: fed by watchdog.py's Timer callback, polled from the clock, while the loop beats
from softhand_fw.watchdog import Watchdog
wd = Watchdog.start(r6.ctl.board.machine, r6.clk)
w = microcontroller.watchdog
wd_memerr = 0
for _ in range(400):        # 2 s of loop iterations; the polled Timer fires inside the locked step
    r6.clk.sleep_us(5000)
    now = r6.clk.ticks_us()
    micropython.heap_lock()
    try:
        r6.ctl.step(now)
        wd.beat()
    except MemoryError:
        wd_memerr += 1
    finally:
        micropython.heap_unlock()
R["wdt_alive"] = [w.mode, w.timeout, w.feeds > 0, w.expired()]
R["wdt_memerr"] = wd_memerr
f0 = w.feeds
for _ in range(800):        # the loop stops beating (stuck, still reading the clock): feeding stops
    r6.clk.sleep_us(5000)
R["wdt_stalled"] = [w.feeds - f0 <= 6, w.expired()]

# the esp32s3 profile: nine native ADC pins (analogio on each), no mux
wd.timer.deinit()
P2 = _p.PROFILES["esp32s3"]
plant2 = fwplant.Plant(CAL)
fm2 = fwplant.FakeMachine(plant2, P2)
fc2 = fwplant.FakeClock(plant2, fm2)
W.install(fm2, fc2)
r7 = cprig.CPRig("esp32s3")
r7.plant = plant2
E = {}
scenario(r7, E)
E["adc_pins"] = sorted(ch.adc.pin.id for ch in r7.ctl.board.bend + r7.ctl.board.force + r7.ctl.board.press)
E["mux"] = r7.ctl.board.mux is not None
R["esp32s3"] = E
print(json.dumps(R))
"""
)


def _last_json(out):
    return json.loads(out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    import fwplant

    d = tmp_path_factory.mktemp("cp")
    cal = fwplant.test_calibration()
    good = calib.dumps(cal)
    (d / "calib.json").write_text(good)
    drive = d / "CIRCUITPY"
    drive.mkdir()
    (drive / "boot_out.txt").write_text("Adafruit CircuitPython (fake) on a Raspberry Pi Pico\n")
    circuitpy.deploy_circuitpy(drive, profile="pico", calib=cal)
    m = _last_json(
        run_vm(MACHINE_RUN % {"cal": str(d / "calib.json")}, path=[ROOT / "tests"], heapsize="512k", timeout=120)
    )
    c = _last_json(
        run_vm(
            CP_RUN % {"flash": str(drive), "cpfake": str(CPFAKE)},
            path=[CPFAKE, ROOT / "tests"],
            heapsize="1m",
            timeout=120,
        )
    )
    print(json.dumps({"machine": m, "circuitpy": c}, indent=1))
    return m, c


def test_circuitpython_backend_is_the_one_running(runs):
    _, c = runs
    assert c["classes"] == [
        "Board@softhand_fw.hal",
        "Clock@softhand_fw.hal_circuitpy",
        "Valve@softhand_fw.hal_circuitpy",
        "Button@softhand_fw.hal_circuitpy",
    ]
    assert c["pwm"] == [[60, 10], [60, 11], [60, 12]]  # pwmio.PWMOut at 60 Hz on the profile's pins
    assert c["calib_source"] == "file"


@pytest.mark.parametrize("backend", [0, 1], ids=["machine", "circuitpy"])
def test_closed_loop_grasp_holds_the_preset(runs, backend):
    r = runs[backend]
    assert r["grasp"].startswith("OK grasp")
    assert r["fault"] == 0
    assert r["states"] == [2, 2, 2] and r["statuses"] == [3, 3, 3]  # FORCE, HOLDING
    for i, target in enumerate((500, 500, 1000)):
        assert abs(r["fc_mN"][i] - target) < 150, (i, r["fc_mN"])
        assert r["rmse_mN"][i] < 150, r["rmse_mN"]
    assert r["release"].startswith("OK release")
    assert r["duty_after_release"] == [0, 0, 0]


def test_esp32s3_profile_on_circuitpython(runs):
    e = runs[1]["esp32s3"]
    assert e["adc_pins"] == [1, 2, 3, 4, 5, 6, 7, 8, 9] and not e["mux"]
    assert e["fault"] == 0 and e["states"] == [2, 2, 2] and e["statuses"] == [3, 3, 3]
    for i, target in enumerate((500, 500, 1000)):
        assert abs(e["fc_mN"][i] - target) < 150 and e["rmse_mN"][i] < 150, e
    assert e["duty_after_release"] == [0, 0, 0]


def test_same_result_on_both_backends(runs):
    m, c = runs
    for i in range(3):
        assert abs(m["fc_mN"][i] - c["fc_mN"][i]) <= 60, (m["fc_mN"], c["fc_mN"])
        assert abs(m["rmse_mN"][i] - c["rmse_mN"][i]) <= 40, (m["rmse_mN"], c["rmse_mN"])
    assert m["states"] == c["states"] and m["statuses"] == c["statuses"]


def test_supervisor_ticks_wrap_is_harmless(runs):
    _, c = runs
    t0, t1 = c["cp_ticks"]
    assert t1 < t0, "the run should have crossed supervisor.ticks_ms()'s 2**29 wrap"
    assert c["steps"] == (12000 + 3000 + 1500) // 5
    # every step 5 ms apart by the firmware's own clock (1 ms resolution: the mux settles add up to one
    # more millisecond now and then), also across the wrap
    assert 5000 <= c["step_dt_us"][0] and c["step_dt_us"][1] <= 6000, c["step_dt_us"]
    assert c["fault"] == 0


CLOCK_CHECK = r"""
import json
from softhand_fw import hal_circuitpy as H
class Sup:
    ms = 0
    def ticks_ms(self):
        return self.ms % (1 << 29)       # CircuitPython: wraps at 2**29
class Micro:
    def delay_us(self, n):
        pass
class T:
    def sleep(self, s):
        pass
sup = Sup()
bad = []
checked = 0
for start in (0, (1 << 29) - 7, (1 << 30) - 3, 3 * (1 << 29) - 1, 12345678):
    sup.ms = start
    c = H.Clock(T(), sup, Micro())
    total = start % (1 << 29)          # the clock starts from what supervisor says
    prev_ms = c.ticks_ms()
    prev_us = c.ticks_us()
    for step in (1, 5, 999, 1, 65536, 3, (1 << 28), 7, (1 << 28) + 5, 2, 5000, 1):
        sup.ms += step
        total += step
        ms = c.ticks_ms()
        us = c.ticks_us()
        checked += 1
        if ms != total % (1 << 30) or us != (total * 1000) % (1 << 30):
            bad.append(["value", start, step, ms, us, total])
        if c.ticks_diff(ms, prev_ms) != step:
            bad.append(["diff_ms", start, step, c.ticks_diff(ms, prev_ms)])
        if step < 500000 and c.ticks_diff(us, prev_us) != step * 1000:
            bad.append(["diff_us", start, step, c.ticks_diff(us, prev_us)])
        for v in (ms, us):
            if not 0 <= v < (1 << 30):
                bad.append(["range", v])
        prev_ms, prev_us = ms, us
print(json.dumps({"bad": bad[:10], "checked": checked}))
"""


def test_clock_ticks_across_circuitpython_wraps():
    """hal_circuitpy.Clock against an exact big-int reference: ms and us ticks wrap at 2**30 like
    MicroPython's although supervisor.ticks_ms() wraps at 2**29, and every value is a small int."""
    out = _last_json(run_vm(CLOCK_CHECK, path=[CPFAKE], heapsize="256k", timeout=60))
    assert out["checked"] == 60
    assert out["bad"] == []


def test_control_step_allocates_nothing(runs):
    _, c = runs
    assert c["locked_grasp"].startswith("OK grasp")
    assert c["locked"]["memerr"] == 0 and c["locked"]["steps"] == 2400, c["locked"]
    assert c["locked"]["states"] == [2, 2, 2], c["locked"]  # it got as far as holding


def test_calibration_store_on_a_read_only_drive(runs):
    _, c = runs
    assert c["readonly"] == 30  # EROFS, as CircuitPython says
    assert c["cal_begin"].startswith("OK calib") and c["cal_commit"].startswith("OK calib"), c["cal_commit"]
    assert c["file_unchanged"]
    assert c["after_reset"] == ["nvm", "sent over serial"]
    assert c["after_host_write"] == ["file", "copied by the host"]
    assert c["next_boot"] == ["nvm", "copied by the host"]  # taken over into nvm, not re-imported
    assert c["after_nvm_loss"] == ["file", "copied by the host"]
    assert c["rw_commit"] == "OK calib " and c["rw_file"] == "written by the board"
    assert c["rw_next_boot"] == ["nvm", "written by the board"]


def test_button_through_keypad(runs):
    _, c = runs
    assert len(c["button_events"]) == 1 and c["button_events"][0]["press"] == "short", c["button_events"]
    assert c["keys_scans"] > 0


def test_watchdog_fed_while_alive_and_not_when_stalled(runs):
    _, c = runs
    mode, timeout_s, fed, expired = c["wdt_alive"]
    assert mode == "RESET" and timeout_s == 2.0 and fed and not expired
    assert c["wdt_memerr"] == 0  # timer poll + feed inside the step allocate nothing
    assert c["wdt_stalled"] == [True, True]
