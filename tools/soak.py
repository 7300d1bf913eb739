#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Soak test: thousands of grasp/release cycles of the real firmware on the MicroPython VM (issue 7 "Load").

The firmware (.mpy, as deployed) runs against tests/fwplant (integer plant, virtual clock) in one VM process
with the board's 128 KB heap budget... plus the plant (``--heap``, default 256k: the plant and this driver
are not on a board). Every cycle: a fresh object (rigid / medium / soft, contact angle 10..60 deg; one cycle
in 50 has no object), a grasp (preset or random per-finger forces 200..1500 mN, sometimes a target change
while holding), hold, release, until every finger is IDLE again. Checked per cycle and reported:

- no heap growth: ``gc.mem_free()`` after ``gc.collect()`` every ``--sample`` cycles; the spread after the
  first sample must stay within ``--heap-tol`` bytes and the last sample may not be below the first;
- zero allocation in the control step: every ``Controller.step`` runs under ``micropython.heap_lock()``;
- no missed control deadline: each step's own duration in real time (utime.ticks_us on the VM) against
  CONTROL_PERIOD_US = 5000 us, as a histogram; on a shared host the wall clock includes OS preemption,
  so the checks are: median step < 1000 us (a fifth of the period) and 90 % of the steps within the
  period (a step that really cost more than the period would put every step above it); the maximum and
  the histogram are reported;
- no stuck state: the grasp reaches force control on every used finger (FORCE, not LOST; NO_OBJECT with
  no object) within 20 s of virtual time, the release reaches IDLE within 2 s, and no fault trips on a
  healthy hand. How many grasps were also HOLDING at target when released is reported.

Usage: ``python tools/soak.py [--cycles 10000] [--seed 1] [--json]``; exit 0 when every check passed.
``make soak`` runs the full 10,000 cycles; tests/test_rel_soak.py runs 200 of them in ``make test``.
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "board"), str(ROOT / "shared"), str(ROOT / "host")]

VM_SCRIPT = r"""
import gc, json, micropython
import utime
import fwplant
from softhand_shared import calib
from softhand_fw import config
CAL = %(cal)r
PROGRESS = %(progress)r
CYCLES = %(cycles)d
SAMPLE = %(sample)d
f = open(CAL, "w"); f.write(calib.dumps(fwplant.test_calibration())); f.close()
rig = fwplant.Rig(CAL)
ctl = rig.ctl
rng = [%(seed)d * 2654435761 & 0xFFFFFFFF or 1]
def rnd(n):
    x = rng[0]
    x ^= (x << 13) & 0xFFFFFFFF
    x ^= x >> 17
    x ^= (x << 5) & 0xFFFFFFFF
    rng[0] = x
    return x %% n
STIFF = (150, 600, 5000)   # mN per deg: soft (a sponge ball), medium, rigid (a spray can)
NB = 64
hist = [0] * 7       # step time buckets: <250, <500, <1000, <2000, <5000, <10000, >=10000 us
EDGES = (250, 500, 1000, 2000, 5000, 10000)
stats = {"cycles": 0, "steps": 0, "held": 0, "at_target": 0, "no_object": 0, "target_changes": 0, "faults": 0,
         "stuck": 0, "max_step_us": 0, "late_steps": 0, "max_grasp_ms": 0, "max_release_ms": 0,
         "objects": [0, 0, 0], "custom": 0}
mem = [0] * (CYCLES // SAMPLE + 1)
n_mem = 0
problems = [None] * 8     # the first few, preallocated: the soak itself must not grow the heap
n_prob = 0
def problem(text):
    global n_prob
    if n_prob < len(problems):
        problems[n_prob] = text
    n_prob += 1
def step():
    t0 = utime.ticks_us()
    micropython.heap_lock()
    try:
        rig.step()
    finally:
        micropython.heap_unlock()
    d = utime.ticks_diff(utime.ticks_us(), t0)
    if d > stats["max_step_us"]:
        stats["max_step_us"] = d
    if d > config.CONTROL_PERIOD_US:
        stats["late_steps"] += 1
    i = 0
    while i < 6 and d >= EDGES[i]:
        i += 1
    hist[i] += 1
    stats["steps"] += 1
def until(cond, limit_ms):
    t = 0
    while not cond():
        if t >= limit_ms:
            return -1
        step()
        t += 5
    return t
h = ctl.hand
def holding():
    # every used finger has contact and is controlled (FORCE, not LOST); HOLDING counted separately
    n = 0
    for f in h.fingers:
        if f.state == 1:
            return False
        if f.state == 2:
            if f.status == 5:
                return False
            n += 1
    return n > 0
def idle():
    return h.state == 0
def no_obj():
    return h.no_object() and h.state in (0, 3)
for c in range(CYCLES):
    obj = rnd(50) != 0
    k = rnd(3)
    for pf in rig.plant.fingers:
        pf.obj_cdeg = (1000 + rnd(5000)) if obj else -1
        pf.obj_k = STIFF[k]
    if obj:
        stats["objects"][k] += 1
    if rnd(3) == 0:
        a = 200 + rnd(1300); b = 200 + rnd(1300)
        line = "grasp %%d %%d %%d" %% (a, b, a + b if a + b < 4900 else 4900)
        stats["custom"] += 1
    else:
        line = "grasp " + ("plastic_cup", "paper_cup", "eggshell")[rnd(3)]
    r = ctl.handle_line(line.encode())
    if not r.startswith(b"OK"):
        problem("cycle %%d: %%s -> %%s" %% (c, line, r)); break
    t = until(holding if obj else no_obj, 20000)
    if t < 0:
        stats["stuck"] += 1
        problem("cycle %%d: grasp stuck (%%s, obj %%s k %%d) states %%s statuses %%s fault %%d" %% (
            c, line, obj, STIFF[k], [f.state for f in h.fingers], [f.status for f in h.fingers], h.fault_code))
        ctl.handle_line(b"clear")
    else:
        if t > stats["max_grasp_ms"]:
            stats["max_grasp_ms"] = t
        if obj:
            stats["held"] += 1
            for _ in range(40 + rnd(160)):
                step()
            if h.holding():
                stats["at_target"] += 1
            if rnd(4) == 0:
                tg = [max(100, x - 100 + rnd(200)) for x in h.targets]
                if ctl.handle_line(("target %%d %%d %%d" %% (tg[0], tg[1], tg[2])).encode()).startswith(b"OK"):
                    stats["target_changes"] += 1
                    for _ in range(100):
                        step()
        else:
            stats["no_object"] += 1
    if h.fault_code:
        stats["faults"] += 1
        problem("cycle %%d: fault %%d finger %%d" %% (c, h.fault_code, h.fault_finger))
        ctl.handle_line(b"clear")
    ctl.handle_line(b"release")
    t = until(idle, 2000)
    if t < 0:
        stats["stuck"] += 1
        problem("cycle %%d: release stuck, states %%s" %% (c, [f.state for f in h.fingers]))
    elif t > stats["max_release_ms"]:
        stats["max_release_ms"] = t
    ctl.drain_events()
    stats["cycles"] += 1
    if c %% SAMPLE == SAMPLE - 1:
        gc.collect()
        mem[n_mem] = gc.mem_free()
        n_mem += 1
        if PROGRESS:        # after the sample: the file object is garbage before the next one
            pf = open(PROGRESS, "a")
            pf.write("%%d cycles, mem_free %%d, held %%d, stuck %%d, faults %%d, steps %%d, hist %%s\n" %% (
                c + 1, mem[n_mem - 1], stats["held"], stats["stuck"], stats["faults"], stats["steps"], hist))
            pf.close()
    if n_prob > 20:
        break
st = json.loads(ctl.handle_line(b"status")[10:])
stats["fw_steps"] = st["steps"]
stats["step_us_hist"] = hist
stats["problems"] = n_prob
print("RESULT " + json.dumps({"stats": stats, "mem_free": mem[:n_mem], "problems": [p for p in problems if p]}))
"""


def run(cycles=10000, seed=1, sample=None, heap="256k", timeout=None, workdir=None, progress=None):
    """Run the soak on the VM; returns the result dict (stats, mem_free samples, problems, verdict)."""
    import fwplant
    from vmrun import run_vm

    sample = sample or max(1, min(100, cycles // 20))
    tmp = Path(workdir or tempfile.mkdtemp(prefix="softhand-soak-"))
    lib = fwplant.compile_mpy(tmp / "lib")
    code = VM_SCRIPT % {
        "cal": str(tmp / "calib.json"),
        "cycles": cycles,
        "seed": seed,
        "sample": sample,
        "progress": str(progress) if progress else "",
    }
    t0 = time.monotonic()
    out = run_vm(code, path=[lib], heapsize=heap, timeout=timeout or max(120, cycles * 2))
    res = json.loads(out.split("RESULT ", 1)[1])
    res["wall_s"] = round(time.monotonic() - t0, 1)
    res["seed"] = seed
    return res


def verdict(res, heap_tol=1024, timing=True):
    """List of failed checks (empty = pass). ``timing=False`` leaves out the wall-clock step-time checks
    (make test: a test judges no speed; the soak and the bench do)."""
    s = res["stats"]
    bad = []
    mem = res["mem_free"]
    if len(mem) >= 2:
        spread = max(mem[1:]) - min(mem[1:]) if len(mem) > 2 else 0
        if spread > heap_tol:
            bad.append("heap: mem_free spread %d B after warm-up (tolerance %d)" % (spread, heap_tol))
        if mem[-1] < mem[0] - heap_tol:
            bad.append("heap: mem_free fell from %d to %d B" % (mem[0], mem[-1]))
    # Wall-clock step times on a shared host include OS preemption (other processes), which no firmware
    # can avoid; a step that really costs more than the period would put (nearly) every step above it.
    # So: the median step must cost under a fifth of the period and 90 % of the steps must fit in it.
    h = s["step_us_hist"]
    n = sum(h)
    below_1ms = h[0] + h[1] + h[2]
    below_5ms = below_1ms + h[3] + h[4]
    if timing and below_1ms * 2 < n:
        bad.append("median control step >= 1000 us (histogram %s)" % h)
    if timing and below_5ms * 10 < n * 9:
        bad.append("more than 10 %% of the control steps over 5000 us (histogram %s)" % h)
    if s["stuck"]:
        bad.append("%d stuck grasps/releases" % s["stuck"])
    if s["faults"]:
        bad.append("%d faults on a healthy hand" % s["faults"])
    if res["problems"]:
        bad.append("problems: %s" % "; ".join(res["problems"][:5]))
    return bad


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--heap", default="256k")
    ap.add_argument("--heap-tol", type=int, default=1024, help="bytes of mem_free spread allowed")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--progress", metavar="FILE", help="append a line per heap sample to FILE while running")
    a = ap.parse_args(argv)
    res = run(a.cycles, a.seed, heap=a.heap, progress=a.progress)
    bad = verdict(res, a.heap_tol)
    res["failed"] = bad
    if a.json:
        print(json.dumps(res))
    else:
        s = res["stats"]
        print(
            "soak: %d cycles (%d held, %d of them at target: soft/medium/rigid %s, %d no-object, %d custom targets, %d target "
            "changes), %d control steps in %.0f s wall"
            % (
                s["cycles"],
                s["held"],
                s["at_target"],
                s["objects"],
                s["no_object"],
                s["custom"],
                s["target_changes"],
                s["steps"],
                res["wall_s"],
            )
        )
        print(
            "  step time max %d us (budget 5000), late steps %d, histogram <250/<500/<1k/<2k/<5k/<10k/more us: %s;"
            " grasp <= %d ms, release <= %d ms (virtual)"
            % (s["max_step_us"], s["late_steps"], s["step_us_hist"], s["max_grasp_ms"], s["max_release_ms"])
        )
        m = res["mem_free"]
        print(
            "  gc.mem_free after collect: first %d, min %d, max %d, last %d (%d samples)"
            % (m[0], min(m), max(m), m[-1], len(m))
            if m
            else "  no heap samples"
        )
        print(
            "  faults %d, stuck %d -> %s" % (s["faults"], s["stuck"], "PASS" if not bad else "FAIL: " + "; ".join(bad))
        )
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
