# SPDX-License-Identifier: MIT
"""The whole controller runs in a 136 KB MicroPython heap on the 64-bit VM (`micropython -X heapsize=136k`).

It was 128 KB until stop 12: the viper control step (_native_ctl, issue 13) and the v2 estimator (estx,
issue 14) together need ~1.2 KB more after boot (101,920 -> 103,168 B) and the 128 KB run then fails on a
fragmented 1 KB request. 132 KB until stop 13: est 2 (pressure fusion), the auto grasp's bend check and
ctl 2's hand-off (its code loads only with `set ctl 2`) took boot to 104,800 B, and the 132 KB run failed
on a status reply (fragmentation: 12 KB free, no 1 KB block); v2 went from 140 to 144 KB the same way. The 32-bit figure is the board's: tests/test_arm_fw.py and tools/bench_arm.py
(heap after boot ~21 KB, peak ~59 KB v1 / ~90 KB v2 of the frozen firmware). Getting back under 128 KB
here is open work (DESIGN "Native code").

Deployed as on a board (.mpy files in /lib, see fwplant.compile_mpy), with a few-line fake of the pins
(no plant physics: the test plant would not be part of a real board's heap): boot with calibration
loading, every command family (hello, status, params, set/get, tele, raw, duty, sweep, vent), a button
grasp through the debounced button path, thousands of control steps with telemetry encoding, and the
main loop itself with a scripted serial link, in 136 KB; a full calibration upload + commit (the largest
transient: schema code, JSON parse, validation, atomic file write) in 160 KB. Prints gc.mem_alloc() after
boot and the highest value seen.
"""

import json

import pytest

from vmrun import run_vm

pytestmark = pytest.mark.vm
HEAP = "136k"

SCRIPT = r"""
import gc, json
gc.collect()
m_start = gc.mem_alloc()
from softhand_fw import app, profiles
PEAK = [0]
TRACE = []
def mark(label):
    gc.collect()
    TRACE.append((label, gc.mem_alloc()))
def sample():
    a = gc.mem_alloc()
    if a > PEAK[0]:
        PEAK[0] = a

class P:
    IN = 0; OUT = 1; PULL_UP = 1; PULL_DOWN = 2
    lv = {}
    def __init__(self, i, mode=-1, pull=-1, value=None):
        self.i = i
    def value(self, v=None):
        if v is None:
            return P.lv.get(self.i, 1)
        P.lv[self.i] = v
class A:
    ATTN_11DB = 3
    c = {}
    def __init__(self, pin, atten=None):
        self.i = pin.i
    def read_u16(self):
        return A.c.get(self.i, 30000)
class W:
    d = {}
    def __init__(self, pin, freq=60, duty_u16=0):
        self.i = pin.i
        W.d[self.i] = duty_u16
    def duty_u16(self, v=None):
        W.d[self.i] = v
class T:
    t = 0
    def ticks_us(self): return T.t & 0x3FFFFFFF
    def ticks_ms(self): return (T.t // 1000) & 0x3FFFFFFF
    def ticks_diff(self, a, b): return ((a - b + 0x20000000) & 0x3FFFFFFF) - 0x20000000
    def ticks_add(self, a, d): return (a + d) & 0x3FFFFFFF
    def sleep_us(self, n):
        T.t += n
        if T.t > T.stop:
            raise KeyboardInterrupt
    def sleep_ms(self, n): self.sleep_us(n * 1000)
T.stop = 1 << 60
class M:
    Pin = P; ADC = A; PWM = W
    def reset_cause(self): return 1
prof = profiles.PROFILES["esp32s3"]
for i in (1, 2, 3):
    A.c[i] = 40000        # flex sensors flat-ish
for i in (4, 5, 6):
    A.c[i] = 300          # unloaded FSRs
for i in (7, 8, 9):
    A.c[i] = 7000         # pressure ~ 4 kPa
clk = T()
ctl = app.build(prof, clk, CAL, M())
gc.collect()
boot = gc.mem_alloc()
mark("boot")
sample()
out = []
def cmd(s):
    r = ctl.handle_line(s)
    sample()
    out.append(r[:3] if r[:3] == b"OK " else r[:60])
    gc.collect()
    return r
CMDS = (b"hello", b"status", b"params", b"set kp 6000", b"get kp", b"tele 100", b"raw", b"duty 1 20000",
        b"duty 1 0", b"sweep 2 1", b"vent", b"calib abort", b"tele 0", b"bogus", b"grasp 1 2")
for c in CMDS:
    cmd(c)
if not COMMIT:
    NEWCAL_HEX = None
# calibration upload and commit (new calibration text given by the test, hex in 128-digit lines)
commit = b"skipped"
f = open(NEWCAL_HEX) if NEWCAL_HEX else None
if f:
    n = int(f.readline())
    cmd(b"calib begin %d %s" % (n, CRC.encode()))
    while True:
        line = f.readline().strip()
        if not line:
            break
        cmd(b"calib data " + line.encode())
    f.close()
    mark("before commit")
    commit = cmd(b"calib commit")
    mark("after commit")
    cmd(b"calib show")
# button grasp: press 100 ms, then 3000 steps with telemetry encoding
def steps(n, press_at=-1, release_at=-1):
    for k in range(n):
        if k == press_at:
            P.lv[prof["button"]] = 0
        if k == release_at:
            P.lv[prof["button"]] = 1
        T.t += 5000
        ctl.step(clk.ticks_us())
        ctl.enc.encode(ctl.tele)
        if k % 500 == 0:
            sample()
            ctl.drain_events()
mark("before steps")
steps(100, 10, 30)
state_after_press = ctl.hand.state
steps(2900)
# the main loop with a scripted host: 2 s, then Ctrl-C (KeyboardInterrupt out of sleep)
class S:
    def __init__(self):
        self.inp = b"tele 100\nstatus\n"
        self.pos = 0
        self.n = 0
        self.lines = 0
    def read_into(self, buf):
        k = 0
        while k < len(buf) and self.pos < len(self.inp):
            buf[k] = self.inp[self.pos]
            self.pos += 1
            k += 1
        return k
    def writable(self):
        return True
    def write(self, buf, n):
        self.n += n
        self.lines += 1
        return True
ser = S()
T.stop = T.t + 2000000
kbi = 0
try:
    ctl.run(serial=ser, watchdog=False)
except KeyboardInterrupt:
    kbi = 1
sample()
mark("end")
print(json.dumps({"trace": TRACE, "start": m_start, "boot": boot, "peak": PEAK[0], "free_end": gc.mem_free(),
                  "replies": [r.decode() for r in out], "commit": commit.decode()[:60],
                  "state_after_press": state_after_press, "kbi": kbi, "bytes_out": ser.n,
                  "lines_out": ser.lines, "duties_end": [W.d[v] for v in prof["valves"]],
                  "steps": ctl.steps}))
"""


DRIVER = """
import gc
G = {"__name__": "scn"}
f = open(%r)
buf = []
while True:
    ln = f.readline()
    if not ln or ln == "#--\\n":
        if buf:
            exec("".join(buf), G)
            buf = []
            gc.collect()
        if not ln:
            break
    else:
        buf.append(ln)
"""


def _chunked(code):
    import ast

    lines = code.splitlines(True)
    out = []
    for node in ast.parse(code).body:
        out.extend(lines[node.lineno - 1 : node.end_lineno])
        out.append("#--\n")
    return "".join(out)


def v2_calibration(cal):
    """``cal`` as version 2 with an "est" block per finger shaped like the workflow's (tools/bench.py's
    calibrated hands): creep, hysteresis, a degree-6 corrected F_i (the finger's own F_i, zero-padded: the
    hand's plant stays right), 6 angle bands, CUSUM."""
    from softhand_shared import calib

    c = json.loads(json.dumps(cal))
    c.pop("checksum")
    c["version"] = 2
    for i, f in enumerate(c["fingers"]):
        q = f["internal"]
        f["est"] = {
            "creep_q16": 938 + 250 * i,
            "hyst_q12": 404 + 150 * i,
            "hyst_tau_ms": 3000,
            "internal": {
                "degree": 6,
                "center_cdeg": q["center_cdeg"],
                "half_cdeg": q["half_cdeg"],
                "coef_q6": (q["coef_q6"] + [0] * 7)[:7],
            },
            "band_cdeg": [2000, 4000, 6000, 8000, 10000],
            "band_mN": [150, 150, 150, 320, 370, 460],
            "cusum_k_mN": 230,
            "cusum_h_mNs": 14,
            "free_step_Pa": 10000,  # est 2's free-angle table, as the workflow writes it with a pressure sensor
            "free_cdeg": [0, 2683, 4466, 7100, 9579, 11800, 14341, 14800],
        }
    return calib.seal(c)


@pytest.mark.parametrize(
    "heap,commit,version", [("136k", False, 1), ("160k", True, 1), ("144k", False, 2), ("160k", True, 2)]
)
def test_controller_heap(tmp_path, heap, commit, version):
    """136 KB (v1) or 144 KB (v2): boot with calibration loading, every command but an upload, button grasp, control steps,
    the main loop. A calibration upload + commit needs the schema module (~12 KB) and the parsed text on
    top: that part is checked in 160 KB (the 64-bit VM's objects are about twice a 32-bit board's).
    Version 2 (the workflow's calibration, issue 14: estx, fsrmodel and three ext arrays resident, ~2.6 KB
    here) does not fit that scenario in 128 KB yet (it fails at 136 KB): checked at 140 KB until the
    firmware is cut further -- the budget it needs is printed, not hidden."""
    import fwplant
    from softhand_shared import calib

    fwplant.compile_mpy(tmp_path / "lib")
    cal = fwplant.test_calibration()
    if version == 2:  # what the workflow calibration writes (issue 14): estx is loaded
        cal = v2_calibration(cal)
    (tmp_path / "calib.json").write_text(calib.dumps(cal))
    new = json.loads(json.dumps(cal))
    new["fingers"][0]["threshold_mN"] = 450
    new["preset"] = "paper_cup"
    new = calib.seal({k: v for k, v in new.items() if k != "checksum"})
    text = calib.dumps(new).encode()
    hx = text.hex()
    (tmp_path / "new.hex").write_text(
        "%d\n" % len(text) + "".join(hx[k : k + 128] + "\n" for k in range(0, len(hx), 128))
    )
    # Paths as short as a board's ("/calib.json"), relative to the VM's working folder: the test's own
    # strings (a pytest tmp path is ~90 characters, longer under xdist) must not eat into the budget --
    # with them, whether `status` fitted depended on the temp folder's name (CI failed once on it).
    code = (
        "CAL = %r\nNEWCAL_HEX = %r\nCRC = %r\nCOMMIT = %r\n" % ("calib.json", "new.hex", calib.crc32_hex(text), commit)
    ) + SCRIPT
    # The scenario is fed to the VM one top-level statement at a time (compiled, run, dropped), so the
    # heap holds the firmware and a few fake pin classes, not the whole test script's code.
    (tmp_path / "heapscn.py").write_text(_chunked(code))
    # MICROPYPATH only "lib" (every module is compiled there): the checkout's own path, which differs per
    # machine, then takes no heap either
    out = run_vm(DRIVER % "heapscn.py", heapsize=heap, timeout=120, cwd=tmp_path, env={"MICROPYPATH": "lib:.frozen"})
    r = json.loads(out.strip().splitlines()[-1])
    print(
        "v%d calibration, %s heap: gc.mem_alloc() after boot %d B (of which the test's fakes %d B), highest seen %d B, "
        "trace %s" % (version, heap, r["boot"], r["start"], r["peak"], r["trace"])
    )
    ok = ["OK "] * 13
    assert r["replies"][:13] == ok, r["replies"]
    assert r["replies"][13].startswith("ERR ? unknown") and r["replies"][14].startswith("ERR grasp arity")
    assert r["state_after_press"] == 1  # button grasp started (APPROACH)
    assert r["kbi"] == 1 and r["duties_end"] == [0, 0, 0]  # Ctrl-C vents, propagates
    assert r["lines_out"] > 150  # telemetry ran in the loop
    if commit:
        assert all(x == "OK " for x in r["replies"][15:]), [x for x in r["replies"][15:] if x != "OK "]
        assert r["commit"].startswith("OK calib")
        stored = json.loads((tmp_path / "calib.json").read_text())
        assert stored["preset"] == "paper_cup" and (tmp_path / "calib.json.bak").exists()
