# SPDX-License-Identifier: MIT
"""Benchmark driver that runs ON the MicroPython VM: ``micropython ctlbench.py CONFIG.json``.

MICROPYPATH: tools/bench_vm, host/softhand_sim/vm (the simulator's fake machine/time + plant), board/, shared/.
The firmware is built exactly as main.py builds it (app.build) on the simulator's fake ``machine`` (the
"esp32s3" profile by default: native ADC, so no mux settle sleep runs inside the step and the plant can
be frozen for instruction counting). The FLOAT baseline (float_ctl.FController) reads the same hal
objects. CONFIG keys: task ("live" | "cost" | "mem"), mode ("fixed" | "float"), stage, n, calib (path),
plant_seed, seed, object, profile, targets_mN, repo_board, warm_steps, codes/ns (frozen ADC state),
heap_lock_steps. Prints one JSON line prefixed "BENCH ".

Tasks:
- live: the plant runs (time.sleep_us(5000) between steps, as the main loop does); after warm_steps of a
  grasp, n steps are measured: bytes allocated inside step + telemetry encode only (gc.mem_alloc before
  and after each, GC disabled around it and collected between steps, so the plant's own float
  allocations in sleep_us are not counted), then, fixed point only, heap_lock_steps steps with the heap
  locked around the step (any allocation raises MemoryError). Prints the plant's ADC state for "cost".
- cost: ADC codes frozen at that state (the plant is never integrated: no sleep is called), a grasp
  warmed up into FORCE, then ``n`` iterations of one stage; tools/bench.py runs it under callgrind for n
  and 2n and differences the counts (setup cancels), minus the same for stage "empty".
- mem: heap after boot (app.build + calibration loaded) and the highest gc.mem_alloc() seen during a
  live grasp, the simulator's own share measured before the firmware is imported.
"""

import gc
import json
import sys

gc.collect()
cfg_path = sys.argv[1] if len(sys.argv) > 1 else "bench.json"
with open(cfg_path) as _f:
    CFG = json.load(_f)
del _f
MODE = CFG.get("mode", "fixed")
TASK = CFG.get("task", "cost")
PROF = CFG.get("profile", "esp32s3")
MASK = 0x3FFFFFFF

import simvm_world  # noqa: E402

W = simvm_world.setup(
    {
        "profile": PROF,
        "repo_board": CFG.get("repo_board", ""),
        "plant_seed": CFG.get("plant_seed", 1),
        "seed": CFG.get("seed", 1),
        "object": CFG.get("object", "rigid"),
    }
)
import machine  # noqa: E402
import time  # noqa: E402

gc.collect()
SIM_BYTES = gc.mem_alloc()  # the simulator's share (world, plant, fakes) before any firmware code
PEAK = [0]


def sample():
    a = gc.mem_alloc()
    if a > PEAK[0]:
        PEAK[0] = a


from softhand_fw import app, hal_machine  # noqa: E402

ctl = app.build(PROF, hal_machine.Clock(time), CFG["calib"], machine)
gc.collect()
BOOT_BYTES = gc.mem_alloc()
sample()
if not ctl.hand.calib_ok:
    print("BENCH " + json.dumps({"error": "calibration refused: " + ctl.hand.calib_reason}))
    raise SystemExit(3)
tgt = CFG.get("targets_mN", [2000, 2000, 4000])
if MODE == "float":
    import float_ctl

    with open(CFG["calib"]) as _f:
        _cal = json.load(_f)
    runner = float_ctl.FController(ctl, _cal)
    del _cal, _f
    runner.hand.grasp(tgt[0] / 1000.0, tgt[1] / 1000.0, tgt[2] / 1000.0)
elif TASK == "mem":
    runner = ctl  # mem() grasps through the command path
else:
    runner = ctl
    r = ctl.hand.grasp_forces(tgt[0], tgt[1], tgt[2])
    if r:
        print("BENCH " + json.dumps({"error": "grasp refused %d" % r}))
        raise SystemExit(3)
gc.collect()
step = runner.step
tele = runner.tele
encode = ctl.enc.encode
hand = runner.hand
fingers = hand.fingers


def states():
    return [f.state for f in fingers]


def live():
    n = CFG.get("n", 2000)
    warm = CFG.get("warm_steps", 600)
    sleep_us = time.sleep_us
    ticks_us = time.ticks_us
    for _ in range(warm):
        sleep_us(5000)
        step(ticks_us())
        encode(tele)
        sample()
    st_warm = states()
    tot = 0
    worst = 0
    gc.disable()
    try:
        for k in range(n):
            sleep_us(5000)  # the plant integrates here (allocates floats: not counted)
            if k % 20 == 0:
                sample()
            gc.collect()
            now = ticks_us()
            a0 = gc.mem_alloc()
            step(now)
            encode(tele)
            d = gc.mem_alloc() - a0
            tot += d
            if d > worst:
                worst = d
    finally:
        gc.enable()
    locked = 0
    lock_err = None
    nl = CFG.get("heap_lock_steps", 0) if MODE == "fixed" else 0
    if nl:
        import micropython

        gc.collect()
        try:
            for k in range(nl):
                sleep_us(5000)
                now = ticks_us()
                micropython.heap_lock()
                try:
                    step(now)
                    encode(tele)
                finally:
                    micropython.heap_unlock()
                locked += 1
        except MemoryError as e:
            lock_err = "MemoryError after %d locked steps: %s" % (locked, e)
    sample()
    codes = [W.codes[i] for i in range(len(W.codes))]
    print(
        "BENCH "
        + json.dumps(
            {
                "mode": MODE,
                "steps": n,
                "bytes_total": tot,
                "bytes_per_step": tot / n,
                "worst_step_bytes": worst,
                "heap_locked_steps": locked,
                "heap_lock_error": lock_err,
                "states_warm": st_warm,
                "states_end": states(),
                "codes": codes,
                "ns": W.ns,
                "fc_mN": [
                    getattr(f.est, "fc_mN", None) if MODE == "fixed" else int(f.est.fc_N * 1000) for f in fingers
                ],
                "sim_bytes": SIM_BYTES,
                "boot_bytes": BOOT_BYTES,
                "peak_bytes": PEAK[0],
            }
        )
    )


def cost():
    codes = CFG["codes"]
    W.ns = CFG.get("ns", W.ns)
    now = 0
    # first the same bend with unloaded FSRs (codes 3..5 = 0): the contact detector measures F_c from its
    # lowest value of the approach (contact.py), so a force that is there from the first step is never
    # contact; the grasp must see it arrive to switch to FORCE
    for i in range(len(codes)):
        W.codes[i] = 0 if 3 <= i <= 5 else codes[i]
    for _ in range(20):
        now = (now + 5000) & MASK
        step(now)
    for i in range(len(codes)):
        W.codes[i] = codes[i]
    for _ in range(CFG.get("warm_steps", 200)):  # frozen plant: never sleeps, time passed in
        now = (now + 5000) & MASK
        step(now)
        encode(tele)
    stage = CFG["stage"]
    n = CFG["n"]
    r = range(n)
    f0, f1, f2 = fingers
    s0, s1, s2 = f0.sense, f1.sense, f2.sense
    e0, e1, e2 = f0.est, f1.est, f2.est
    if MODE == "float":
        import float_ctl

        fill = float_ctl.fill
    else:
        from softhand_fw import telemetry

        fill = telemetry.fill
    gc.collect()
    if stage == "empty":
        for _ in r:
            pass
    elif stage == "adc":
        b0, b1, b2 = s0.bend_in.read_u16, s1.bend_in.read_u16, s2.bend_in.read_u16
        c0, c1, c2 = s0.force_in.read_u16, s1.force_in.read_u16, s2.force_in.read_u16
        if s0.press_in is not None:
            p0, p1, p2 = s0.press_in.read_u16, s1.press_in.read_u16, s2.press_in.read_u16
            for _ in r:
                b0()
                c0()
                p0()
                b1()
                c1()
                p1()
                b2()
                c2()
                p2()  # noqa: E702
        else:
            for _ in r:
                b0()
                c0()
                b1()
                c1()
                b2()
                c2()  # noqa: E702
    elif stage == "sensing":
        r0, r1, r2 = s0.read, s1.read, s2.read
        for _ in r:
            r0()
            r1()
            r2()  # noqa: E702
    elif stage == "estimation":
        u0, u1, u2 = e0.update, e1.update, e2.update
        if MODE == "float":
            for _ in r:
                u0(s0.angle_deg, s0.fm_N)
                u1(s1.angle_deg, s1.fm_N)
                u2(s2.angle_deg, s2.fm_N)  # noqa: E702
        else:
            for _ in r:
                u0(s0.angle_cdeg, s0.fm_mN)
                u1(s1.angle_cdeg, s1.fm_mN)
                u2(s2.angle_cdeg, s2.fm_mN)  # noqa: E702
    elif stage == "fill":
        for _ in r:
            fill(tele, hand, 0, now)
    elif stage == "encode":
        for _ in r:
            encode(tele)
    elif stage == "step":
        for _ in r:
            now = (now + 5000) & MASK
            step(now)
    elif stage in ("control", "stubs"):
        # control measured directly: the step with every finger's sensing and estimation replaced by
        # no-op stubs (their outputs stay at the last real values); "stubs" is the cost of those 6 calls
        def _read():
            pass

        def _update(a, b):
            pass

        for s in (s0, s1, s2):
            s.read = _read
        for e in (e0, e1, e2):
            e.update = _update
        if stage == "control":
            for _ in r:
                now = (now + 5000) & MASK
                step(now)
        else:
            r0, r1, r2 = s0.read, s1.read, s2.read
            u0, u1, u2 = e0.update, e1.update, e2.update
            for _ in r:
                r0()
                u0(1, 2)
                r1()
                u1(1, 2)
                r2()
                u2(1, 2)  # noqa: E702
    elif stage == "total":
        for _ in r:
            now = (now + 5000) & MASK
            step(now)
            encode(tele)
    else:
        raise ValueError("unknown stage " + stage)
    print("BENCH " + json.dumps({"mode": MODE, "stage": stage, "n": n, "states": states()}))


def mem():
    """Live heap of the firmware (the simulator's share is subtracted by the host): after boot, at every
    step of a grasp (gc.collect() first: the plant's float garbage is not the firmware's), and after each
    host command (collected before, not after: the command's garbage counts, an upper bound of its peak)."""
    import micropython

    live_peak = [BOOT_BYTES]
    cmd_peak = [0, ""]

    def cmd(line):
        gc.collect()
        r = ctl.handle_line(line)
        a = gc.mem_alloc()
        if a > cmd_peak[0]:
            cmd_peak[0] = a
            cmd_peak[1] = line.decode()
        if not r.startswith(b"OK"):
            raise RuntimeError("command %s: %s" % (line, r))
        return r

    def collect_sample():
        gc.collect()
        a = gc.mem_alloc()
        if a > live_peak[0]:
            live_peak[0] = a

    for c in (b"hello", b"status", b"params", b"tele 100", b"grasp %d %d %d" % (tgt[0], tgt[1], tgt[2])):
        cmd(c)
    sleep_us = time.sleep_us
    ticks_us = time.ticks_us
    nsteps = CFG.get("warm_steps", 600) + CFG.get("n", 1000)
    for k in range(nsteps):
        sleep_us(5000)
        step(ticks_us())
        encode(tele)
        if k % 50 == 0:
            gc.collect()
            ctl.drain_events()
            a = gc.mem_alloc()
            if a > cmd_peak[0]:
                cmd_peak[0] = a
                cmd_peak[1] = "events"
        collect_sample()
    for c in (b"status", b"target 1500 1500 3000", b"status", b"release"):
        cmd(c)
    gc.collect()
    print(
        "BENCH "
        + json.dumps(
            {
                "sim_bytes": SIM_BYTES,
                "boot_bytes": BOOT_BYTES,
                "live_peak_bytes": live_peak[0],
                "cmd_peak_bytes": cmd_peak[0],
                "cmd_peak_what": cmd_peak[1],
                "end_bytes": gc.mem_alloc(),
                "free_bytes": gc.mem_free(),
                "steps": nsteps,
                "states_end": states(),
            }
        )
    )
    print("MEMINFO")
    micropython.mem_info()


if TASK == "live":
    live()
elif TASK == "cost":
    cost()
elif TASK == "mem":
    mem()
else:
    raise ValueError("unknown task " + TASK)
