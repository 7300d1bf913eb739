#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The firmware on a 32-bit ARM MicroPython: instructions per step and per stage, heap, overruns (issue 13).

    .venv/bin/python tools/bench_arm.py [--repo DIR] [--quick] [--json FILE] [--overrun-seconds S]

Builds (or reuses, tools/arm/build.py) MicroPython's qemu port for QEMU's ``microbit`` Cortex-M0 (ARMv6-M,
the RP2040's instruction set, soft float) with the firmware of ``--repo`` (default this checkout) frozen
in and the native emitter on, and measures there:

- cost: ``-icount shift=0`` (one instruction = 1 ns of guest time). ``time.ticks_us()`` advances one unit
  per ``instr_per_tick`` instructions, MEASURED in the same run with an asm_thumb loop of exactly two
  instructions per iteration (QEMU 7.2's nRF51 SysTick runs at 16 MHz while the port assumes 25 MHz, so one
  "microsecond" is 1562.5 instructions there, not 1000). The rig: fwplant's plant and fake ``machine``,
  ``app.build()`` on the esp32s3 pin layout without pressure sensors (native ADC: no mux settle sleep
  inside the step), a grasp with fingers 1 and 2 on an object and finger 3 still approaching; then every
  ADC input is frozen at the code it read last and each stage runs ``n`` times (an empty loop subtracted).
  Stages: adc (the 6 fake ADC reads alone: a Python method here, a C call on a board), sensing (3
  ``Sensing.read``, incl. those reads), estimation (3 ``Estimator.update``), control (the step with sensing
  and estimation stubbed out, minus the stubs' call cost), fill (telemetry record, part of the step),
  step (``Controller.step``), encode (the telemetry line, CRC in viper), total (step + encode).
  RP2040 time = instructions x CPI / 125 MHz, CPI 1.5 assumed (code runs from flash through the XIP cache;
  1-2 is the plausible range).
- memory: gc.mem_alloc() above what the plant and fakes hold, after boot (app.build with the calibration
  loaded from littlefs) and the highest seen: commands, a live grasp with telemetry encoding, a calibration
  upload + commit (calstore's atomic write on littlefs in RAM), ``calib show``.
- overruns: ``Controller.run()`` itself (the main loop, 200 Hz, telemetry at 100 Hz over the UART) for
  ``--overrun-seconds`` of the firmware's clock at ``-icount shift=4``: one ticks_us unit is then 97.7
  instructions, i.e. an RP2040 at 125 MHz with CPI 1.28. Prints the loop's overrun count, steps and
  max_step_us. ADC codes frozen in the holding state and the targets set to the forces they read (the test
  plant costs ~100k instructions per simulated ms on this VM; a board's ADC read is C; a PI winding up
  against a frozen force would trip the leak diagnostic); if a finger leaves FORCE, the step is printed. The
  serial link is the REPL's UART.

Counts are exact for one build; between builds freezing different code they move by a few per cent
(MicroPython's map lookup cache is indexed by qstr number, which the frozen names shift).

Every figure is measured in this run; the calibration is fwplant.test_calibration() (the example
calibration with 300 mN thresholds) unless ``--calib``. ``measure()`` returns (figures dict, markdown) for
tools/bench.py.
"""

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT / "tools" / "arm", ROOT / "tests", ROOT / "shared"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import build as arm_build  # noqa: E402  (tools/arm/build.py)
import qemu  # noqa: E402  (tools/arm/qemu.py)

F_HZ = 125_000_000
CPI = 1.5
PERIOD_US = 5000
TARGETS_MN = (2000, 2000, 4000)
OVERRUN_SHIFT = 4
RAMDISK_BYTES = 32768


def calib_text(path=None):
    if path:
        return Path(path).read_text()
    import fwplant
    from softhand_shared import calib

    return calib.dumps(fwplant.test_calibration())


def ramdisk_addr(info):
    """Free SRAM for the RAM disk: above .bss, below the C stack (checked against the ELF's symbols)."""
    addr = (info["ebss"] + 1023) & ~1023
    if addr + RAMDISK_BYTES > info["estack"] - info["stack_bytes"] - 1024:
        raise RuntimeError("no room for a %d-byte RAM disk between .bss and the stack" % RAMDISK_BYTES)
    return addr


def prelude(info, cal):
    """Guest code: littlefs on the RAM disk, the calibration written to /calib.json."""
    return (
        "import armfs, armbench, gc, json, micropython\n"
        "armfs.mount(%d, %d)\n"
        "with open('/calib.json', 'w') as _f:\n    _f.write(%r)\n"
        "del _f\n" % (ramdisk_addr(info), RAMDISK_BYTES, cal)
    )


GRASP = r"""  # (objs, targets x3, warm steps)
rig = armbench.Rig("/calib.json", "esp32s3", False)
pl = rig.plant.fingers
for i in range(3):
    pl[i].obj_cdeg = %r[i]
r = rig.cmd(b"grasp %d %d %d")
assert r.startswith(b"OK"), r
rig.live(%d, collect_every=0)
"""

COST = (
    GRASP
    + r"""
K = armbench.instr_per_tick()
states = rig.states()
codes = rig.freeze()
st = rig.stages(%d, %r)
loops = armbench.emitter_loops(%d)
print("ARM " + json.dumps({"instr_per_tick": K, "loops": loops, "states": states, "codes": codes, "ticks": st, "n": %d,
                           "states_end": rig.states(), "fc_mN": [f.est.fc_mN for f in rig.fingers],
                           "estx": rig.fingers[0].est.model.x is not None, "est": rig.fingers[0].params.est,
                           "det": rig.fingers[0].params.det}))
"""
)

MEM = r"""
rig = armbench.Rig("/calib.json", "esp32s3", False)
boot = rig.boot
pl = rig.plant.fingers
for f in pl:
    f.obj_cdeg = 3000
for c in (b"hello", b"status", b"params", b"tele 100", b"grasp %d %d %d"):
    r = rig.cmd(c)
    assert r.startswith(b"OK"), r
rig.live(%d, collect_every=20)
for c in (b"status", b"target 1500 1500 3000", b"release"):
    r = rig.cmd(c)
    assert r.startswith(b"OK"), r
rig.live(200, collect_every=20)
peak_run = rig.peak
TEXT = %r
import binascii
r = rig.cmd(b"calib begin %%d %%s" %% (len(TEXT), b"%s"))
assert r.startswith(b"OK"), r
for i in range(0, len(TEXT), 64):
    r = rig.cmd(b"calib data " + binascii.hexlify(TEXT[i:i + 64]))
    assert r.startswith(b"OK"), r
r = rig.cmd(b"calib commit")
assert r.startswith(b"OK"), r
commit_reply = r[:40].decode()
r = rig.cmd(b"calib show")
assert r.startswith(b"OK"), r
import os
files = sorted(os.listdir("/"))
gc.collect()
print("ARM " + json.dumps({"boot_bytes": boot, "peak_run_bytes": peak_run, "peak_bytes": rig.peak,
                           "peak_what": rig.peak_what, "end_bytes": gc.mem_alloc() - rig.m0,
                           "rig_bytes": rig.m0, "free_bytes": gc.mem_free(), "files": files,
                           "commit": commit_reply, "calib_source": rig.ctl.hand.calib_source}))
"""

RUN = (
    GRASP
    + r"""
codes = rig.freeze()              # the plant stops: the test plant is not 32-bit-cheap (~100k instructions
rig.live(20, collect_every=0)     # per simulated ms here), a board's ADC read is C
# hold exactly what the frozen codes read, so the PI does not wind up against a force that cannot change
# (the leak and duty diagnostics would trip on that after a while)
r = rig.cmd(b"target %%d %%d %%d" %% tuple(f.est.fc_mN for f in rig.fingers))
assert r.startswith(b"OK"), r
rig.live(20, collect_every=0)
states = rig.states()
from softhand_fw import hal_machine
import time
ctl = rig.ctl
ctl.clock = hal_machine.Clock(time)   # the firmware's own clock from here: QEMU's guest time
ctl.started = 0
ctl.set_tele(100)
class StopRun(Exception):
    pass
ticks, tdiff = time.ticks_us, time.ticks_diff
END = time.ticks_add(ticks(), %d)
fingers = rig.fingers
FIRST = [-1, None]                # the first loop step where a finger left FORCE, and the fault codes then
AT_END = [None, None]
class Ser(hal_machine.Serial):
    # called once per loop iteration (Controller.run -> poll_serial)
    def read_into(self, buf):
        if FIRST[0] < 0:
            for f in fingers:
                if f.state != 2:
                    FIRST[0] = ctl.steps - steps0
                    FIRST[1] = [g.fault_code for g in fingers]
        if tdiff(ticks(), END) >= 0:
            AT_END[0] = rig.states()      # before run()'s finally vents the hand
            AT_END[1] = [g.fault_code for g in fingers]
            raise StopRun
        return hal_machine.Serial.read_into(self, buf)
    def writable(self):       # the qemu port's poll never reports stdout writable; its UART always takes data
        return True
steps0 = ctl.steps
print("RUNSTART")
try:
    ctl.run(Ser(), watchdog=False)
except StopRun:
    pass
print()
print("ARM " + json.dumps({"steps": ctl.steps - steps0, "overruns": ctl.overruns, "max_step_us": ctl.max_step_us,
                           "tele_dropped": ctl.tele_dropped, "seq": ctl.seq, "states": states,
                           "states_end": AT_END[0], "faults": AT_END[1], "left_force_at_step": FIRST[0],
                           "faults_then": FIRST[1]}))
"""
)


def _arm_json(out):
    for line in out.splitlines():
        if line.startswith("ARM "):
            return json.loads(line[4:])
    raise RuntimeError("no ARM record in the guest's output:\n" + out[-3000:])


# the hand when measured: fingers 1 and 2 on an object at 30 deg, finger 3's object at 60 deg so it is still
# approaching when they hold (the case), or all three holding (a state frozen codes keep for long)
SCENARIOS = {
    "2 FORCE + 1 APPROACH": ((3000, 3000, 6000), 700, ("empty", "step", "encode", "total")),
    "3 FORCE (holding)": ((3000, 3000, 3000), 900, None),
}


def run_cost(info, cal, n=200, scenario="3 FORCE (holding)", timeout=600):
    objs, warm, stages = SCENARIOS[scenario]
    code = prelude(info, cal) + COST % ((objs,) + TARGETS_MN + (warm, n, stages, 100 * n, n))
    r = _arm_json(qemu.run(info, code, timeout=timeout, icount_shift=0))
    k = r["instr_per_tick"]
    t = r["ticks"]
    e = t["empty"]

    def per(st, minus=None):
        v = t[st] - e
        if minus:
            v -= t[minus] - e
        return v * k / r["n"]

    ins = {st: per(st) for st in t if st not in ("empty", "control", "stubs")}
    if "control" in t:
        ins["control"] = per("control", "stubs")
    r["instr"] = ins
    r["scenario"] = scenario
    lp = r["loops"]
    r["loop_instr"] = {m: (lp["%s_%d" % (m, lp["n"])] - lp["%s_0" % m]) * k / lp["n"] for m in ("bytecode", "viper")}
    return r


def run_mem(info, cal, warm=600, timeout=600, icount_shift=0):
    import zlib

    text = cal.encode()
    crc = "%08x" % (zlib.crc32(text) & 0xFFFFFFFF)
    code = prelude(info, cal) + MEM % (TARGETS_MN + (warm, text, crc))
    return _arm_json(qemu.run(info, code, timeout=timeout, icount_shift=icount_shift))


def run_overruns(info, cal, seconds=60.0, timeout=1200):
    objs, warm, _ = SCENARIOS["3 FORCE (holding)"]
    code = prelude(info, cal) + RUN % ((objs,) + TARGETS_MN + (warm, int(seconds * 1e6)))
    lines = [0]

    def progress(d):
        lines[0] += d.count(b"\n")

    t0 = time.monotonic()
    with qemu.Board(info, icount_shift=OVERRUN_SHIFT) as b:
        out = b.exec(code, timeout=timeout, progress=progress)
    r = _arm_json(out)
    r["tele_lines"] = sum(1 for ln in out.splitlines() if ln.startswith("T") or ln.startswith("$"))
    r["uart_lines"] = lines[0]
    r["seconds"] = seconds
    r["host_s"] = time.monotonic() - t0
    r["icount_shift"] = OVERRUN_SHIFT
    return r


def state_names(states):
    from softhand_shared import protocol as P

    names = {getattr(P, k): k[6:] for k in dir(P) if k.startswith("STATE_")}
    return [names.get(s, str(s)) for s in states]


def measure(repo=None, quick=False, overrun_seconds=None, calib=None, log=print):
    """Figures (dict) and markdown for the ARM section; raises arm_build.BuildError if it cannot build."""
    t0 = time.monotonic()
    info = arm_build.build(repo)
    cal = calib_text(calib)
    fig = {
        "build_key": info["key"],
        "repo": info["repo"],
        "cpi": CPI,
        "f_hz": F_HZ,
        "build_s": round(time.monotonic() - t0, 1),
    }
    log("ARM: cost (icount shift=0)...")
    fig["cost"] = run_cost(info, cal, n=50 if quick else 200)
    fig["cost_issue"] = run_cost(info, cal, n=20 if quick else 40, scenario="2 FORCE + 1 APPROACH")
    log("ARM: memory...")
    fig["memory"] = run_mem(info, cal, warm=200 if quick else 600)
    secs = overrun_seconds if overrun_seconds is not None else (2.0 if quick else 60.0)
    if secs > 0:
        log("ARM: main loop %.0f s at 200 Hz (icount shift=%d)..." % (secs, OVERRUN_SHIFT))
        fig["overruns"] = run_overruns(info, cal, secs)
    return fig, markdown(fig)


def _us(instr):
    return instr * CPI / F_HZ * 1e6


def markdown(fig):
    c = fig["cost"]
    ins = c["instr"]
    L = [
        "## 32-bit ARM reference (QEMU Cortex-M0, ARMv6-M)",
        "",
        "MicroPython qemu port (BOARD=MICROBIT, native emitter on, firmware frozen; build %s), "
        "`-icount shift=0`: %.1f instructions per ticks_us unit, measured with an asm_thumb loop. "
        "Calibration: %s (est %d, det %d). "
        "Hand state when measured: %s (ADC codes frozen there; %s after the stages). RP2040 time at 125 MHz with CPI %.1f; the "
        "5 ms period has %s cycles."
        % (
            fig["build_key"],
            c["instr_per_tick"],
            "v2, estx loaded" if c.get("estx") else "v1 (no estx: est and det have no effect)",
            c.get("est", -1),
            c.get("det", -1),
            ", ".join(state_names(c["states"])),
            ", ".join(state_names(c["states_end"])),
            CPI,
            "{:,}".format(F_HZ * PERIOD_US // 1000000),
        ),
        "",
        "| stage | ARMv6-M instructions | RP2040 us (CPI %.1f) | share of 5 ms |" % CPI,
        "|---|---:|---:|---:|",
    ]
    rows = [
        ("adc", "fake ADC reads (6, Python here; C on a board)"),
        ("sensing", "sensing (3 fingers, incl. ADC)"),
        ("estimation", "estimation (3 fingers)"),
        ("control", "control (contact, PI, valves, button, LED, record)"),
        ("fill", "telemetry record fill (part of step)"),
        ("step", "**whole-hand step**"),
        ("encode", "telemetry line encoding"),
        ("total", "**step + telemetry line**"),
    ]
    for k, label in rows:
        v = ins[k]
        L.append(
            "| %s | %s | %.0f | %.1f %% |" % (label, "{:,}".format(int(round(v))), _us(v), 100 * _us(v) / PERIOD_US)
        )
    li = c["loop_instr"]
    L += [
        "",
        "Integer loop `x = (x + i * 3) & 0xFFFF`: %.0f instructions per iteration as bytecode, %.0f as "
        "frozen viper (%.0fx)." % (li["bytecode"], li["viper"], li["bytecode"] / li["viper"]),
    ]
    ci = fig.get("cost_issue")
    if ci:
        L += [
            "",
            "%s (the issue's case: %s -> %s over the %d measured steps): step **%s**, telemetry line %s, "
            "step + line **%s** instructions (%.0f us at CPI %.1f)."
            % (
                ci["scenario"],
                ", ".join(state_names(ci["states"])),
                ", ".join(state_names(ci["states_end"])),
                ci["n"],
                "{:,}".format(int(round(ci["instr"]["step"]))),
                "{:,}".format(int(round(ci["instr"]["encode"]))),
                "{:,}".format(int(round(ci["instr"]["total"]))),
                _us(ci["instr"]["total"]),
                CPI,
            ),
        ]
    target = 120000
    L += [
        "",
        "Target (issue 13): step + telemetry <= %s instructions: %s (%s)."
        % (
            "{:,}".format(target),
            "met" if ins["total"] <= target else "**MISSED**",
            "{:,}".format(int(round(ins["total"]))),
        ),
    ]
    m = fig.get("memory")
    if m:
        L += [
            "",
            "Heap (gc.mem_alloc above the test plant's %s bytes; %s bytes free at the end): after boot "
            "**%s** bytes, peak **%s** bytes (at `%s`; %s before the calibration upload). Calibration "
            "commit: `%s`, files %s."
            % (
                "{:,}".format(m["rig_bytes"]),
                "{:,}".format(m["free_bytes"]),
                "{:,}".format(m["boot_bytes"]),
                "{:,}".format(m["peak_bytes"]),
                m["peak_what"],
                "{:,}".format(m["peak_run_bytes"]),
                m["commit"],
                ", ".join(m["files"]),
            ),
        ]
    o = fig.get("overruns")
    if o:
        L += [
            "",
            "Main loop (`Controller.run`, 200 Hz, telemetry 100 Hz) for %.0f s of firmware time at "
            "`-icount shift=%d` (RP2040 at 125 MHz with CPI 1.28): **%s overruns** in %s steps (%s were due), "
            "longest step %s us, %s telemetry records sent (%s dropped); hand %s at the start, %s at the end "
            "(fault codes %s); %.0f s of host time."
            % (
                o["seconds"],
                o["icount_shift"],
                "{:,}".format(o["overruns"]),
                "{:,}".format(o["steps"]),
                "{:,}".format(int(o["seconds"] * 1e6 // PERIOD_US)),
                "{:,}".format(o["max_step_us"]),
                "{:,}".format(o["seq"]),
                "{:,}".format(o["tele_dropped"]),
                ", ".join(state_names(o["states"])),
                ", ".join(state_names(o["states_end"])),
                o.get("faults"),
                o["host_s"],
            ),
            "ADC codes frozen in the holding state, targets set to the forces they read; %s."
            % (
                "the hand held in FORCE throughout"
                if o["left_force_at_step"] < 0
                else "a finger left FORCE at loop step %d (fault codes %s), so later steps cost less"
                % (o["left_force_at_step"], o["faults_then"])
            ),
        ]
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repo", "--board-dir", dest="repo", help="firmware checkout to measure (default this one)")
    ap.add_argument("--quick", action="store_true", help="small sizes (the test suite's): 50 iterations, 2 s loop")
    ap.add_argument("--overrun-seconds", type=float, help="main-loop run length (default 60; 0 skips it)")
    ap.add_argument("--calib", help="calibration JSON file (default fwplant.test_calibration())")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)
    try:
        fig, md = measure(a.repo, a.quick, a.overrun_seconds, a.calib, log=lambda s: print(s, file=sys.stderr))
    except arm_build.BuildError as e:
        print("bench_arm: not measured: %s" % e, file=sys.stderr)
        return 2
    if a.json:
        Path(a.json).write_text(json.dumps(fig, indent=1))
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
