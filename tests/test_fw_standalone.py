# SPDX-License-Identifier: MIT
"""Issue 5, firmware side, on the MicroPython VM: button, LED, host attach/detach, Ctrl-C, watchdog,
safe boot and boot.py venting. The hand here is tests/fwplant.py driven by the real main loop
(Controller.run) with a scripted serial link, so no host process is involved.
"""

import json

import pytest

from vmrun import BOARD, run_vm

pytestmark = [pytest.mark.vm, pytest.mark.xdist_group("fw_standalone")]

SCRIPT = r"""
import json
import fwplant
from softhand_shared import protocol as P
R = {}

class Ser:
    # host link: ``script`` = [(t_us, bytes)], gone_at_us: after this the host has vanished (cable pulled)
    def __init__(self, clk, script=(), gone_at=-1):
        self.clk = clk
        self.script = list(script)
        self.gone_at = gone_at
        self.pending = b""
        self.out = []
        self.tele = 0
        self.dropped = 0
    def gone(self):
        return self.gone_at >= 0 and self.clk.us >= self.gone_at
    def read_into(self, buf):
        while self.script and self.script[0][0] <= self.clk.us:
            self.pending += self.script.pop(0)[1]
        if self.gone():
            self.pending = b""
        n = min(len(buf), len(self.pending))
        for i in range(n):
            buf[i] = self.pending[i]
        self.pending = self.pending[n:]
        return n
    def writable(self):
        return not self.gone()
    def write(self, buf, n):
        if self.gone():
            self.dropped += 1
            return False
        b = bytes(buf[:n])
        if b.startswith(b"T,"):
            self.tele += 1
            if self.tele < 4 or self.tele % 50 == 0:
                self.out.append(b)
        else:
            self.out.append(b)
        return True

class StopClock(fwplant.FakeClock):
    # raises KeyboardInterrupt (Ctrl-C) once virtual time passes stop_us; stalls once at stall_us
    def __init__(self, plant, m, stop_us=-1, stall_us=-1, stall_ms=0):
        fwplant.FakeClock.__init__(self, plant, m)
        self.stop_us = stop_us
        self.stall_us = stall_us
        self.stall_ms = stall_ms
    def sleep_us(self, n):
        fwplant.FakeClock.sleep_us(self, n)
        if self.stall_us >= 0 and self.us >= self.stall_us:
            self.stall_us = -1
            for _ in range(self.stall_ms):   # the loop is stuck: time passes, timer callbacks run
                fwplant.FakeClock.sleep_us(self, 1000)
        if self.stop_us >= 0 and self.us >= self.stop_us:
            raise KeyboardInterrupt

def make(obj=3000, stop_us=-1, stall_us=-1, stall_ms=0):
    from softhand_fw import app, profiles
    import json as j
    with open(CAL) as f:
        c = j.load(f)
    plant = fwplant.Plant(c)
    for f in plant.fingers:
        f.obj_cdeg = obj
    prof = profiles.PROFILES["pico"]
    m = fwplant.FakeMachine(plant, prof, True)
    clk = StopClock(plant, m, stop_us, stall_us, stall_ms)
    ctl = app.build(prof, clk, CAL, m)
    return plant, m, clk, ctl

def press(plant, t_ms, dur_ms, bounce=0):
    # a press at t_ms lasting dur_ms; bounce: that many 2 ms chatter edges at both ends
    s = []
    t = t_ms * 1000
    for k in range(bounce):
        s += [(t + k * 2000, 0), (t + k * 2000 + 1000, 1)]
    t += bounce * 2000
    s.append((t, 0))
    e = t + dur_ms * 1000
    for k in range(bounce):
        s += [(e + k * 2000, 1), (e + k * 2000 + 1000, 0)]
    s.append((e + bounce * 2000, 1))
    plant.schedule += s

def run(ctl, ser, wd=True):
    try:
        ctl.run(serial=ser, watchdog=wd)
    except KeyboardInterrupt:
        return 1
    return 0

# ---- A: press -> grasp cup preset -> hold 30 s (host attaches, reads telemetry, vanishes) -> press -> release
plant, m, clk, ctl = make(3000, stop_us=45000000)
press(plant, 500, 150, bounce=3)                      # bouncy short press: exactly one grasp
press(plant, 40000, 120, bounce=3)                    # second press: release
samples = {}
def sample_at(t_ms, key):
    samples.setdefault(key, None)
ser = Ser(clk, [(12000000, b"tele 100\n"), (13000000, b"status\n"), (13500000, b"target 600 600 1200\n")],
          gone_at=15000000)
log = []
orig_step = ctl.step
def step(now):
    orig_step(now)
    t = clk.us // 1000
    if t % 1000 == 0:
        log.append((t, ctl.hand.state, [f.state for f in ctl.hand.fingers], [f.fc_mN for f in plant.fingers],
                    ctl.led.mask, m.wdt_expired))
ctl.step = step
kbi = run(ctl, ser)
R["A"] = {"kbi": kbi, "log": log, "presses": ctl.button.presses, "tele": ser.tele, "dropped": ser.dropped,
          "tele_dropped": ctl.tele_dropped,
          "out": [b.decode() for b in ser.out], "duties_end": m.duties(), "wdt_expired": m.wdt_expired,
          "max_fc": [f.max_fc_mN for f in plant.fingers], "overruns": ctl.overruns, "steps": ctl.steps,
          "feeds": ctl.wd.feeds, "clean": ctl.wd.clean}
# after Ctrl-C the timer keeps feeding: 10 s more of virtual time, no watchdog reset
for _ in range(10000):
    clk.us += 1000
    m.tick(clk.us)
R["A"]["wdt_after_ctrl_c"] = m.wdt_expired

# ---- B: long press cycles presets; the next grasp uses the new one -----------------------------------
plant, m, clk, ctl = make(3000, stop_us=20000000)
press(plant, 300, 1300)                     # long press: plastic_cup -> paper_cup
press(plant, 2500, 1200, bounce=2)          # long press: paper_cup -> eggshell
press(plant, 5000, 1100)                    # long press: eggshell -> auto (issue 16)
press(plant, 7000, 1200)                    # -> plastic_cup
press(plant, 9000, 1200)                    # -> paper_cup
press(plant, 11000, 100)                    # short: grasp paper_cup 1/1/2 N
ser = Ser(clk)
snapb = {}
orig_step_b = ctl.step
def step_b(now):
    orig_step_b(now)
    if clk.us >= 19500000 and not snapb:
        snapb["states"] = [f.state for f in ctl.hand.fingers]
ctl.step = step_b
run(ctl, ser)
evs = [json.loads(b[3:]) for b in ser.out if b.startswith(b"EV ")]
R["B"] = {"presets": [e["preset"] for e in evs if e.get("ev") == "preset"],
          "buttons": [(e["press"], e["action"]) for e in evs if e.get("ev") == "button"],
          "targets": [f.target_mN for f in ctl.hand.fingers], "preset_idx": ctl.hand.preset_idx,
          "states": snapb["states"], "fc": [f.fc_mN for f in plant.fingers]}

# ---- C: a loop stalled on purpose: the watchdog stops being fed and resets the board ------------------
plant, m, clk, ctl = make(3000, stop_us=9000000, stall_us=6000000, stall_ms=5000)
press(plant, 300, 100)
ser = Ser(clk)
feeds_before = [0]
kbi = run(ctl, ser)
R["C"] = {"wdt_expired": m.wdt_expired, "timeout_ms": m.wdt.timeout_ms, "feeds": ctl.wd.feeds}

# ---- D: commands while holding; host never attached in E; no host-timeout release -----------------
plant, m, clk, ctl = make(3000, stop_us=70000000)
press(plant, 300, 100)
ser = Ser(clk, gone_at=0)                   # no host at all
snap = {}
orig_step_e = ctl.step
def step_e(now):
    orig_step_e(now)
    if clk.us >= 69000000 and not snap:   # just before the test's Ctrl-C at 70 s
        snap["states"] = [f.state for f in ctl.hand.fingers]
        snap["statuses"] = [f.status for f in ctl.hand.fingers]
        snap["fc"] = [f.fc_mN for f in plant.fingers]
        snap["t_s"] = clk.us // 1000000
ctl.step = step_e
run(ctl, ser)
snap["wdt"] = m.wdt_expired
R["E"] = snap
print(json.dumps(R))
"""


@pytest.fixture(scope="module")
def res(tmp_path_factory):
    import fwplant
    from softhand_shared import calib

    d = tmp_path_factory.mktemp("sa")
    lib = fwplant.compile_mpy(d / "lib")
    (d / "calib.json").write_text(calib.dumps(fwplant.test_calibration()))
    out = run_vm("CAL = %r\n" % str(d / "calib.json") + SCRIPT, path=[lib], heapsize="1m", timeout=200)
    return json.loads(out.strip().splitlines()[-1])


def _at(log, t_ms):
    for row in log:
        if row[0] >= t_ms:
            return row
    raise AssertionError("no log row at %d ms" % t_ms)


def test_press_grasps_cup_holds_and_press_releases(res):
    a = res["A"]
    assert a["presses"] == 2  # two bouncy presses, counted once each
    t, hand, states, fc, led, wdt = _at(a["log"], 11000)
    assert states == [2, 2, 2] and hand == 2  # grasped with the preset ...
    assert abs(fc[0] - 500) < 120 and abs(fc[2] - 1000) < 150  # ... plastic cup 0.5/0.5/1.0 N
    t, hand, states, fc, led, wdt = _at(a["log"], 39000)  # 30 s later, host gone since 15 s
    assert states == [2, 2, 2] and min(fc) > 400  # still held
    assert led == 0xFFFFF  # LED: holding = solid on
    t, hand, states, fc, led, wdt = _at(a["log"], 42000)  # second press at 40 s: released
    assert states == [0, 0, 0] or states == [3, 3, 3]
    assert a["duties_end"] == [0, 0, 0]
    assert max(a["max_fc"]) < 1600  # never crushed
    buttons = [json.loads(o[3:]) for o in a["out"] if o.startswith("EV ") and '"button"' in o]
    # the release press came after the host vanished: its EV line was dropped, not waited for
    assert [(b["press"], b["action"]) for b in buttons] == [("short", "grasp")]


def test_host_attaches_reads_telemetry_and_vanishes(res):
    from softhand_shared import teledecode as TD

    a = res["A"]
    recs = [TD.decode_telemetry(o) for o in a["out"] if o.startswith("T,")]
    assert recs and a["tele"] > 250  # ~100 Hz from 12 s to 15 s
    assert all(r["hand_state"] == 2 for r in recs)
    assert [r["seq"] for r in recs[:3]] == [0, 1, 2]
    replies = [o for o in a["out"] if o.startswith(("OK", "ERR"))]
    assert replies[0].startswith("OK tele") and replies[1].startswith("OK status")
    assert replies[2].startswith("OK target")  # commands accepted while holding
    assert a["tele_dropped"] > 0  # the vanished host's records were dropped ...
    t, hand, states, fc, led, wdt = _at(a["log"], 30000)
    assert states == [2, 2, 2] and abs(fc[2] - 1200) < 200  # ... and the cup stays held, new target
    assert wdt == 0 and a["wdt_expired"] == 0


def test_ctrl_c_vents_and_watchdog_keeps_quiet(res):
    a = res["A"]
    assert a["kbi"] == 1 and a["duties_end"] == [0, 0, 0]
    assert a["clean"] == 1 and a["feeds"] > 100
    assert a["wdt_after_ctrl_c"] == 0  # REPL stays: no reset after a clean exit


def test_long_press_cycles_presets_next_grasp_uses_it(res):
    b = res["B"]
    assert b["presets"] == ["paper_cup", "eggshell", "auto", "plastic_cup", "paper_cup"]
    assert [tuple(x) for x in b["buttons"]] == [("long", "next_preset")] * 5 + [("short", "grasp")]
    assert b["targets"] == [1000, 1000, 2000] and b["preset_idx"] == 1
    assert b["states"] == [2, 2, 2]


def test_stalled_loop_is_reset_by_watchdog(res):
    c = res["C"]
    assert c["wdt_expired"] == 1
    assert c["timeout_ms"] == 2000


def test_no_host_never_releases(res):
    e = res["E"]
    assert e["t_s"] >= 69
    assert e["states"] == [2, 2, 2] and e["wdt"] == 0
    assert min(e["fc"]) > 350


SAFE_BOOT = r"""
import sys
class Pin:
    IN = 0; OUT = 1; PULL_UP = 1; PULL_DOWN = 2
    made = []
    def __init__(self, i, mode=-1, pull=-1, value=None):
        self.i = i
        Pin.made.append((i, mode, value))
    def value(self, v=None):
        if v is None:
            return 0 if (self.i == 15 and HELD) else 1
class M:
    pass
M.Pin = Pin
sys.modules["machine"] = M
class FakeApp:
    called = 0
    @staticmethod
    def main(profile=None):
        FakeApp.called += 1
import softhand_fw
sys.modules["softhand_fw.app"] = FakeApp
softhand_fw.app = FakeApp
exec(open(%(boot)r).read(), {"__name__": "__main__"})
vented = sorted(i for i, mode, v in Pin.made if mode == Pin.OUT and v == 0)
exec(open(%(main)r).read(), {"__name__": "__main__"})
print("RESULT", vented, FakeApp.called)
"""


@pytest.mark.parametrize("held", [True, False])
def test_boot_vents_and_safe_boot_skips_controller(held):
    code = ("HELD = %r\n" % held) + SAFE_BOOT % {"boot": str(BOARD / "boot.py"), "main": str(BOARD / "main.py")}
    out = run_vm(code, timeout=30)
    line = [l for l in out.splitlines() if l.startswith("RESULT")][0]
    vented, called = line[7:].rsplit(" ", 1)
    assert vented.strip() == "[10, 11, 12]"  # pico valve pins driven low by boot.py
    if held:
        assert "safe boot" in out and called == "0"  # controller not started, REPL free
    else:
        assert "safe boot" not in out and called == "1"
