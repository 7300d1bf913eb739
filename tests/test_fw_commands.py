# SPDX-License-Identifier: MIT
"""Every host command of DESIGN "Wire protocol" against the real controller: OK replies with their JSON,
clear ERR replies (code and message), and refused commands change nothing (the whole status, params and
valve duties compared before and after). Runs on CPython for speed; the same script's replies are then
compared byte for byte with the MicroPython VM's."""

import json

import pytest

from vmrun import run_vm

pytestmark = pytest.mark.xdist_group("fw_commands")


def _rig(tmp_path, calib_obj=None, name="calib.json"):
    import fwplant
    from softhand_shared import calib

    p = tmp_path / name
    if calib_obj is not False:
        p.write_text(calib.dumps(calib_obj or fwplant.test_calibration()))
    return fwplant.Rig(str(p))


def _ok(reply, cmd):
    assert reply.startswith("OK %s {" % cmd), reply
    assert reply.endswith("}\n")
    return json.loads(reply.split(" ", 2)[2])


def _err(reply, cmd, code):
    parts = reply.rstrip("\n").split(" ", 3)
    assert parts[0] == "ERR" and parts[1] == cmd and parts[2] == code, reply
    assert len(parts) == 4 and parts[3], reply  # a message
    return parts[3]


def _snapshot(r):
    s = json.loads(r.cmd("status").split(" ", 2)[2])
    for k in ("steps", "max_step_us"):
        s.pop(k)
    for f in s["fingers"]:  # measurements move with sensor noise; everything a command could change stays
        for k in ("angle_cdeg", "fm_mN", "fi_mN", "fc_mN"):
            f.pop(k)
    return s, r.cmd("params"), r.duties(), r.ctl.tele_hz, r.ctl.hand.calib_checksum


INVALID = [
    ("", "?", "parse"),
    ("   ", "?", "parse"),
    ("grasp  plastic_cup", "?", "parse"),
    ("hello\x01", "?", "parse"),
    ("x" * 200, "?", "parse"),
    ("frobnicate", "?", "unknown"),
    ("HELLO", "?", "unknown"),
    ("hello 1", "hello", "arity"),
    ("grasp", "grasp", "arity"),
    ("grasp 1 2", "grasp", "arity"),
    ("grasp 1 2 3 4", "grasp", "arity"),
    ("grasp mug", "grasp", "range"),
    ("grasp 500 500 -1", "grasp", "range"),
    ("grasp 500 500 99999", "grasp", "range"),
    ("grasp 0 0 0", "grasp", "range"),
    ("grasp 1e3 1 1", "grasp", "parse"),
    ("grasp 0x10 1 1", "grasp", "parse"),
    ("target 1 1 1", "target", "state"),
    ("target 1 1", "target", "arity"),
    ("tele", "tele", "arity"),
    ("tele 1001", "tele", "range"),
    ("tele -1", "tele", "range"),
    ("tele fast", "tele", "parse"),
    ("set kp", "set", "arity"),
    ("set kp 999999", "set", "range"),
    ("set nosuch 1", "set", "range"),
    ("set kp +5", "set", "parse"),
    ("get nosuch", "get", "range"),
    ("sweep 4 1", "sweep", "range"),
    ("sweep all 0", "sweep", "range"),
    ("sweep 1", "sweep", "arity"),
    ("duty 0 100", "duty", "range"),
    ("duty 1 70000", "duty", "range"),
    ("duty 1", "duty", "arity"),
    ("calib", "calib", "arity"),
    ("calib frob", "calib", "unknown"),
    ("calib data 00", "calib", "state"),
    ("calib commit", "calib", "state"),
    ("calib begin 0 00000000", "calib", "range"),
    ("calib begin 10 xyz", "calib", "parse"),
    ("calib begin 99999 00000000", "calib", "range"),
    ("release now", "release", "arity"),
    ("vent 1", "vent", "arity"),
    ("clear x", "clear", "arity"),
]


@pytest.mark.parametrize("line,cmd,code", INVALID)
def test_invalid_command_is_refused_and_changes_nothing(tmp_path, line, cmd, code):
    r = _rig(tmp_path)
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    r.run_ms(50)
    before = _snapshot(r)
    reply = r.ctl.handle_line(line.encode()).decode()
    _err(reply, cmd, code)
    r.ctl.step(r.clk.ticks_us())  # the next step sees nothing new either
    after = _snapshot(r)
    assert before == after


def test_invalid_while_holding_changes_nothing(tmp_path):
    r = _rig(tmp_path)
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    _ok(r.cmd("grasp plastic_cup"), "grasp")
    r.run_ms(8000)
    assert r.states() == [2, 2, 2]
    t0 = [f.target_mN for f in r.ctl.hand.fingers]
    for line, cmd, code in [
        ("grasp paper_cup", "grasp", "state"),
        ("target 500 0 1000", "target", "range"),
        ("target 500 500 9000", "target", "range"),
        ("duty 1 100", "duty", "state"),
        ("sweep all 1", "sweep", "state"),
        ("target 1 2", "target", "arity"),
    ]:
        _err(r.cmd(line), cmd, code)
        assert [f.target_mN for f in r.ctl.hand.fingers] == t0 and r.states() == [2, 2, 2]


def test_every_command_ok(tmp_path):
    import fwplant
    from softhand_shared import calib

    r = _rig(tmp_path)
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    h = _ok(r.cmd("hello"), "hello")
    assert h["proto"] == 1 and h["calib"] is True and h["board"] == "pico" and h["tele_hz"] == 0
    st = _ok(r.cmd("status"), "status")
    assert st["state"] == "IDLE" and st["fault"] == "NONE" and st["preset"] == "plastic_cup"
    assert len(st["fingers"]) == 3 and st["fingers"][0]["threshold_mN"] == 300
    p = _ok(r.cmd("params"), "params")
    assert p["kp"] == [6554, 0, 20000] and p["ki"][0] == 983
    assert _ok(r.cmd("set th2 450"), "set") == {"th2": 450}
    assert _ok(r.cmd("get th2"), "get") == {"th2": 450}
    assert r.ctl.hand.fingers[1].threshold_mN() == 450
    assert _ok(r.cmd("tele 100"), "tele") == {"hz": 100}
    raw = _ok(r.cmd("raw"), "raw")
    assert len(raw["bend"]) == 3 and all(20000 < v < 50000 for v in raw["bend"]) and raw["samples"] == 16
    assert len(raw["press"]) == 3
    g = _ok(r.cmd("grasp 400 400 800"), "grasp")
    assert g == {"targets": [400, 400, 800], "preset": "custom", "balanced": True}
    r.run_ms(9000)
    assert r.states() == [2, 2, 2]
    t = _ok(r.cmd("target 300 500 900"), "target")
    assert t["balanced"] is False
    assert [f.target_mN for f in r.ctl.hand.fingers] == [300, 500, 900]
    _ok(r.cmd("release"), "release")
    r.run_ms(1200)
    assert r.states() == [0, 0, 0] and r.duties() == [0, 0, 0]
    _ok(r.cmd("grasp eggshell"), "grasp")
    assert [f.target_mN for f in r.ctl.hand.fingers] == [1000, 1000, 2000]
    _ok(r.cmd("vent"), "vent")
    assert r.duties() == [0, 0, 0]
    r.run_ms(1200)
    sw = _ok(r.cmd("sweep 2 1"), "sweep")
    assert sw["fingers"] == [2] and sw["cycles"] == 1 and sw["duration_ms"] > 9000
    r.run_ms(sw["duration_ms"] + 100)
    assert any(e.get("ev") == "sweep_done" and e["finger"] == 2 for e in r.events())
    d = _ok(r.cmd("duty 3 30000"), "duty")
    r.step()
    assert d == {"finger": 3, "duty_u16": 30000} and r.duties()[2] == 30000 and r.states()[2] == 6
    _ok(r.cmd("duty 3 0"), "duty")
    r.step()
    assert r.duties()[2] == 0 and r.states()[2] == 0
    # faults: clear
    r.plant.fingers[0].bend_override = 0
    r.run_ms(100)
    assert _ok(r.cmd("status"), "status")["fault"] == "ADC_RAIL"
    r.plant.fingers[0].bend_override = -1
    assert _ok(r.cmd("clear"), "clear") == {"cleared": "ADC_RAIL"}
    # calibration upload: begin / data / commit / show / abort
    new = fwplant.test_calibration(thresholds=(350, 360, 370), preset="paper_cup")
    text = calib.dumps(new).encode()
    _ok(r.cmd("calib begin %d %s" % (len(text), calib.crc32_hex(text))), "calib")
    hx = text.hex()
    for k in range(0, len(hx), 128):
        _ok(r.cmd("calib data " + hx[k : k + 128]), "calib")
    c = _ok(r.cmd("calib commit"), "calib")
    assert c["checksum"] == new["checksum"] and c["preset"] == "paper_cup"
    assert [f.threshold_mN() for f in r.ctl.hand.fingers] == [350, 450, 370]  # th2 override still set
    sh = _ok(r.cmd("calib show"), "calib")
    assert sh["valid"] and sh["source"] == "main" and sh["calibration"]["checksum"] == new["checksum"]
    _ok(r.cmd("calib begin 10 00000000"), "calib")
    assert _ok(r.cmd("calib abort"), "calib") == {"aborted": True}


def test_calib_upload_errors_keep_old(tmp_path):
    import fwplant
    from softhand_shared import calib

    r = _rig(tmp_path)
    old = r.ctl.hand.calib_checksum
    new = fwplant.test_calibration(thresholds=(350, 360, 370))
    text = calib.dumps(new).encode()
    # wrong crc
    _ok(r.cmd("calib begin %d %s" % (len(text), "deadbeef")), "calib")
    _ok(r.cmd("calib data " + text.hex()[:128]), "calib")
    _err(r.cmd("calib commit"), "calib", "range")  # incomplete
    _err(r.cmd("calib data zz"), "calib", "parse")
    _err(r.cmd("calib data 0"), "calib", "parse")
    _err(r.cmd("calib data " + "00" * 65), "calib", "range")  # > 128 hex digits
    hx = text.hex()
    for k in range(128, len(hx), 128):
        _ok(r.cmd("calib data " + hx[k : k + 128]), "calib")
    _err(r.cmd("calib data 00"), "calib", "range")  # more than announced
    _err(r.cmd("calib commit"), "calib", "calib")  # crc mismatch
    # valid crc, invalid content
    bad = text.replace(b'"plastic_cup"', b'"plastic_cuq"')
    _ok(r.cmd("calib begin %d %s" % (len(bad), calib.crc32_hex(bad))), "calib")
    _ok(r.cmd("calib data " + bad.hex()[:128]), "calib")
    for k in range(128, len(bad.hex()), 128):
        r.cmd("calib data " + bad.hex()[k : k + 128])
    msg = _err(r.cmd("calib commit"), "calib", "calib")
    assert "checksum" in msg or "preset" in msg
    assert r.ctl.hand.calib_checksum == old and r.ctl.hand.calib_ok
    # busy while grasping
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    _ok(r.cmd("grasp plastic_cup"), "grasp")
    _ok(r.cmd("calib begin %d %s" % (len(text), calib.crc32_hex(text))), "calib")
    for k in range(0, len(hx), 128):
        _ok(r.cmd("calib data " + hx[k : k + 128]), "calib")
    _err(r.cmd("calib commit"), "calib", "busy")
    assert r.ctl.hand.calib_checksum == old


def test_no_calibration_refusals(tmp_path):
    r = _rig(tmp_path, False)
    msg = _err(r.cmd("grasp plastic_cup"), "grasp", "calib")
    assert "missing" in msg
    _err(r.cmd("target 1 1 1"), "target", "calib")
    assert _ok(r.cmd("status"), "status")["fault"] == "CALIB"
    _ok(r.cmd("duty 1 20000"), "duty")  # open-loop calibration tools still work
    _ok(r.cmd("raw"), "raw")


SCRIPT_LINES = [
    "hello",
    "status",
    "params",
    "grasp plastic_cup",
    "bogus",
    "grasp 1 2",
    "tele 5000",
    "set kp 7000",
    "get kp",
    "target 600 600 1200",
    "release",
    "sweep 1 1",
    "vent",
    "duty 2 20000",
    "clear",
    "calib begin 5 00000000",
    "calib data 0011223344",
    "calib commit",
    "calib abort",
    "x" * 170,
]


def test_replies_identical_on_cpython_and_vm(tmp_path):
    import fwplant
    from softhand_shared import calib

    (tmp_path / "calib.json").write_text(calib.dumps(fwplant.test_calibration()))
    r = fwplant.Rig(str(tmp_path / "calib.json"))
    want = []
    for line in SCRIPT_LINES:
        want.append(r.cmd(line))
        r.run_ms(100)
    code = r"""
import fwplant, json
r = fwplant.Rig(%r)
out = []
for line in %r:
    out.append(r.cmd(line))
    r.run_ms(100)
print(json.dumps(out))
""" % (str(tmp_path / "calib.json"), SCRIPT_LINES)
    from vmrun import ROOT

    got = json.loads(run_vm(code, path=[ROOT / "tests"], heapsize="1m", timeout=120).strip().splitlines()[-1])

    def norm(s):  # key order of JSON objects differs between the two json modules; compare parsed
        if s.startswith("OK "):
            a, b, c = s.split(" ", 2)
            return (a, b, json.loads(c))
        return s

    assert [norm(s) for s in got] == [norm(s) for s in want]


def test_a_failing_command_or_full_heap_does_not_stop_the_hand(tmp_path):
    """Host I/O is best effort: an exception inside a command becomes ERR io, a MemoryError while writing
    events is absorbed; the main loop keeps controlling (it would otherwise vent and drop the object)."""
    import fwplant

    r = _rig(tmp_path)
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    _ok(r.cmd("grasp plastic_cup"), "grasp")
    r.run_ms(6000)
    r.ctl.handle_line(b"hello")  # loads commands.py

    def boom(name, args):
        raise RuntimeError("bug")

    r.ctl.cmds.dispatch = boom
    _err(r.cmd("status"), "status", "io")
    assert r.states() == [2, 2, 2]

    class Ser:
        n = 0

        def read_into(self, buf):
            return 0

        def writable(self):
            return True

        def write(self, buf, nbytes):
            Ser.n += 1
            if bytes(buf[:3]) == b"EV ":
                raise MemoryError("heap full")
            return True

    clk = r.clk
    stop = clk.us + 3000000

    class StopClock(fwplant.FakeClock):
        def sleep_us(self, n):
            fwplant.FakeClock.sleep_us(self, n)
            if self.us >= stop:
                raise KeyboardInterrupt

    sc = StopClock(r.plant, r.m)
    sc.us = clk.us
    r.ctl.clock = sc
    r.ctl.board.clock = sc
    r.ctl.hand.push_ev(1, 1, 2, 3)  # an event to write: its write fails
    states = []
    orig = r.ctl.step

    def step(now):
        orig(now)
        states.append(tuple(f.state for f in r.ctl.hand.fingers))

    r.ctl.step = step
    with pytest.raises(KeyboardInterrupt):
        r.ctl.run(serial=Ser(), watchdog=False)
    assert r.ctl.io_errors >= 1 and len(states) > 500
    assert states[-1] == (2, 2, 2)  # held until the Ctrl-C ...
    assert r.duties() == [0, 0, 0]  # ... which vents
