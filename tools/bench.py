#!/usr/bin/env python3
"""`make bench`: measure the controller on the board's VM and the hand in the simulator; write BENCHMARKS.md.

Usage: python tools/bench.py [--out BENCHMARKS.md] [--quick] [--only SECTIONS] [--firmware-rev REV]
                             [--tele-seconds S] [--jobs 2] [--workdir DIR] [--json FILE]

Sections (issue 6): cost (callgrind instruction counts per stage, fixed point vs a float baseline, bytes
allocated per step), memory (heap after boot and peak during a grasp vs 128 KB), accuracy (fixed point vs
float64 for calibrations fitted from simulated sweeps), telemetry (highest loss-free record rate through
the virtual board and the host link), sim (thesis chapter 5 protocols with true and estimated forces).
Every figure in the output comes from this run; each baseline is measured in the same run. A section
that cannot run says "not measured: <reason>" instead of a figure. --quick is the test suite's size
(1 sweep, 1 attempt, 2 s telemetry); it exercises the same code paths.

--firmware-rev REV measures the firmware (board/ and shared/) of a git revision (extracted with
git archive) instead of the working tree; the simulator and host code are the working tree's.
"""
import argparse
import datetime
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT / "tools", ROOT / "host", ROOT / "shared", ROOT / "board"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

SECTIONS = ("cost", "memory", "accuracy", "telemetry", "sim")
BUDGET_BYTES = 128 * 1024


# ------------------------------------------------------------------------------------------ helpers
def fmt(v, nd=0, unit=""):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if nd == 0:
        s = "{:,}".format(int(round(v)))
    else:
        s = ("%%.%df" % nd) % v
    return s + unit


def fmt_s(v):
    """A settling time in s, or "never" when the signal did not stay in the band before the window ended."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "never"
    return "%.2f" % v


def verdict(ok):
    return "met" if ok else "**MISSED**"


def table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


def git_rev():
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "board", "shared", "host", "tools"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (rev or "unknown") + ("+uncommitted changes" if rev and dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def firmware_dirs(rev, workdir):
    """(board_dir, shared_dir) of the working tree, or of git revision ``rev`` extracted into workdir."""
    if not rev:
        return ROOT / "board", ROOT / "shared"
    dest = Path(workdir) / ("fw-" + rev.replace("/", "_"))
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    arch = subprocess.run(["git", "archive", rev, "board", "shared"], cwd=ROOT, capture_output=True, timeout=60)
    if arch.returncode != 0:
        raise SystemExit("git archive %s failed: %s" % (rev, arch.stderr.decode()[-300:]))
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch.stdout, check=True, timeout=60)
    return dest / "board", dest / "shared"


def build_lib(board_dir, shared_dir, dest):
    """The deployed file set (.mpy packages, as `softhand deploy` lays out a board's flash) in ``dest``."""
    from softhand import deploy
    from softhand.sim import scenario as S
    dest = Path(dest)
    work = Path(tempfile.mkdtemp(prefix="bench-mpy-"))
    try:
        files = deploy.plan_files(Path(board_dir), Path(shared_dir), mpy_opts=deploy.mpy_options(S._vm_mpy_version()),
                                  workdir=work)
        for remote, local in files.items():
            out = dest / remote.lstrip("/")
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(local, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return dest


class Ctx:
    def __init__(self, args):
        self.args = args
        self.quick = args.quick
        self.work = Path(args.workdir)
        self.results = {}
        self.timings = {}
        self._sb = None
        self.board_dir, self.shared_dir = firmware_dirs(args.firmware_rev, self.work)

    def simbench(self):
        if self._sb is None:
            from softhand.sim import scenario as S
            import bench_sim
            # scenarios build their flash from these folders (vmproc reads them at call time)
            S.vmproc.REPO_BOARD = Path(self.board_dir)
            S.vmproc.REPO_SHARED = Path(self.shared_dir)
            self._sb = bench_sim.SimBench(self.work / "sim")
        return self._sb

    def plant_seeds(self):
        return [1] if self.quick else [1, 2, 3, 4]


# ------------------------------------------------------------------------------------------ sections
def _vm_setup(ctx):
    """Calibration of plant 1 as a file, and the deployed .mpy firmware on the VM's path (as on a board)."""
    import bench_vmcost as V
    from softhand.sim import vmproc
    sb = ctx.simbench()
    sb.calibrate(1)
    cal = ctx.work / "cal1.json"
    cal.write_text(json.dumps(sb.cals[1]))
    lib = ctx.work / "vmflash"
    if not lib.exists():
        build_lib(ctx.board_dir, ctx.shared_dir, lib)
    V.BOARD = V.SHARED = lib / "lib"
    V.SIMVM_MPY = vmproc.mpy_cache()
    V.REPO_BOARD_SRC = Path(ctx.board_dir)    # the world reads the profile table from source
    return V, cal, lib


def section_cost(ctx):
    V, cal, lib = _vm_setup(ctx)
    n_live = 200 if ctx.quick else 2000
    live = V.run_live(cal, ctx.work / "live", n=n_live, warm_steps=600 if not ctx.quick else 300,
                      heap_lock_steps=200 if ctx.quick else 10000)
    n = 20 if ctx.quick else 500
    if ctx.quick:
        cg = V.callgrind_costs(cal, live["fixed"], ctx.work / "callgrind", n=n, jobs=ctx.args.jobs,
                               stages_fixed=("empty", "total"), stages_float=("total",))
    else:
        cg = V.callgrind_costs(cal, live["fixed"], ctx.work / "callgrind", n=n, jobs=ctx.args.jobs)
    ctx.results["cost"] = {"live": live, "callgrind": cg}
    fx, fl = cg["fixed"], cg["float"]
    rows = []
    names = (("sensing", "sensing (3 fingers: bend + FSR + pressure counts -> angle, F_m)"),
             ("estimation", "estimation (median + IIR, F_i polynomial, F_c)"),
             ("control", "control (contact, PI, valve, limits, diagnostics, state machine, button, LED)"),
             ("fill", "telemetry record fill"),
             ("encode", "telemetry line encode (same encoder in both)"),
             ("rest", "unattributed: whole step minus the four stages above"),
             ("step", "whole control step (Controller.step)"),
             ("total", "step + telemetry line"))
    for k, label in names:
        if k not in fx or k not in fl:
            continue
        ratio = fx[k] / fl[k] if fl.get(k) else float("nan")
        rows.append((label, fmt(fx[k]), fmt(fl[k]), fmt(ratio, 2)))
    if "adc" in fx:
        rows.append(("of which fake ADC reads (simulator's read_u16, C on a board)", fmt(fx["adc"]), fmt(fl["adc"]), ""))
    lf, lfl = live["fixed"], live["float"]
    cheaper = fx["total"] < fl["total"]
    txt = [
        "## 1. Control-step cost on the MicroPython VM\n",
        "Instructions per control step of the whole hand (3 fingers, holding a rigid object in FORCE), counted by "
        "`valgrind --tool=callgrind --toggle-collect=micropython_unix_main` on the real VM (unix port). Each stage "
        "ran for n = %d and 2n iterations in separate runs; the difference cancels start-up, imports and warm-up, "
        "and the same difference of an empty loop (%s instructions per iteration) is subtracted. Profile esp32s3 "
        "(native ADC: no mux settle sleep in the step). Control is the step with each finger's sensing and "
        "estimation replaced by no-op stubs, minus the stub calls and the record fill. ADC counts frozen at the simulator's state after %d steps "
        "of a live grasp (the plant is not integrated inside the counted loops; per-read ADC noise still drawn). "
        "Baseline: tools/bench_vm/float_ctl.py, the same math in floats with the same structure, on the same "
        "hal objects, measured in the same run.\n" % (cg["n"], fmt(cg["empty_per_iter"], 1), 600 if not ctx.quick else 300),
        table(("stage", "fixed point (instr/step)", "float baseline (instr/step)", "fixed / float"), rows),
        "",
        "Target: fixed-point step cheaper than the float baseline: %s (step + telemetry %s vs %s instructions)."
        % (verdict(cheaper), fmt(fx["total"]), fmt(fl["total"])),
        "",
        "Bytes allocated per step (gc.mem_alloc() before/after each step + telemetry encode, GC disabled around "
        "it, %d steps while the simulator's plant runs between steps; profile esp32s3, grasp 2/2/4 N on a rigid "
        "object):\n" % lf["steps"],
        table(("implementation", "bytes/step", "worst step (bytes)", "heap_lock() steps", "target 0 B/step"),
              [("fixed point (firmware)", fmt(lf["bytes_per_step"], 1), fmt(lf["worst_step_bytes"]),
                "%d%s" % (lf["heap_locked_steps"], (" (" + lf["heap_lock_error"] + ")") if lf["heap_lock_error"] else " passed"),
                verdict(lf["bytes_total"] == 0 and not lf["heap_lock_error"])),
               ("float baseline", fmt(lfl["bytes_per_step"], 1), fmt(lfl["worst_step_bytes"]), "n/a (allocates)",
                verdict(lfl["bytes_total"] == 0))]),
    ]
    ctx.results["targets"]["alloc"] = (lf["bytes_total"] == 0 and not lf["heap_lock_error"],
                                       "%s B/step (float baseline %s B/step)" % (fmt(lf["bytes_per_step"], 1),
                                                                                 fmt(lfl["bytes_per_step"], 1)))
    ctx.results["targets"]["cheaper"] = (cheaper, "%s vs %s instr/step (%.2fx)" % (
        fmt(fx["total"]), fmt(fl["total"]), fx["total"] / fl["total"]))
    return "\n".join(txt)


def section_memory(ctx):
    V, cal, lib = _vm_setup(ctx)
    kw = dict(profile="pico", n=200 if ctx.quick else 1000, warm_steps=300 if ctx.quick else 600)
    big = V.run_mem(cal, ctx.work / "mem", heapsize="512k", **kw)
    sim = big["sim_bytes"]
    fw_boot = big["boot_bytes"] - sim
    fw_live = big["live_peak_bytes"] - sim
    fw_cmd = big["cmd_peak_bytes"] - sim
    fw_peak = max(fw_live, fw_cmd)
    # the same run with the firmware's share of the heap limited to the 128 KB budget
    heap_k = (sim + BUDGET_BYTES + 1023) // 1024
    try:
        tight = V.run_mem(cal, ctx.work / "mem128", heapsize="%dk" % heap_k, **kw)
        tight_txt = "completed (%s bytes free at the end)" % fmt(tight["free_bytes"])
        tight_ok = True
    except Exception as e:       # MemoryError inside the VM -> RuntimeError here
        msg = str(e)
        tight_txt = "FAILED: " + (msg[msg.find("MemoryError"):][:120] if "MemoryError" in msg else msg[:160])
        tight_ok = False
    ctx.results["memory"] = {"run": big, "fw_boot": fw_boot, "fw_peak": fw_peak, "heap_k": heap_k,
                             "tight_ok": tight_ok}
    rows = [("after boot (app.build, calibration loaded), collected", fmt(fw_boot), fmt(100.0 * fw_boot / BUDGET_BYTES, 1) + " %"),
            ("peak live heap during the grasp (collected every step)", fmt(fw_live), fmt(100.0 * fw_live / BUDGET_BYTES, 1) + " %"),
            ("peak including a command's garbage (%s)" % big["cmd_peak_what"], fmt(fw_cmd),
             fmt(100.0 * fw_cmd / BUDGET_BYTES, 1) + " %")]
    txt = [
        "## 2. Memory (MicroPython heap)\n",
        "The firmware as deployed (.mpy, pico profile with its mux) on the simulator's fake machine, in one VM "
        "with the simulator. The simulator's own share (world, plant, fakes and this benchmark's script: %s bytes) "
        "is measured before the firmware is imported and subtracted. Grasp 2/2/4 N on a rigid object through the "
        "command path (hello, status, params, tele 100, grasp, target, release), %d control steps with telemetry "
        "encoding and event formatting.\n" % (fmt(sim), big["steps"]),
        table(("firmware heap", "bytes", "of 128 KB"), rows),
        "",
        "Run again with `-X heapsize=%dk` (= the simulator's share + 128 KB for the firmware): %s. "
        "Target: fits 128 KB: %s." % (heap_k, tight_txt, verdict(fw_peak <= BUDGET_BYTES and tight_ok)),
    ]
    return "\n".join(txt)


def section_accuracy(ctx):
    import bench_acc
    sb = ctx.simbench()
    rows = []
    worst = {"fi": 0.0, "fc": 0.0}
    for ps in ctx.plant_seeds():
        sb.calibrate(ps)
        for r in bench_acc.calibration_accuracy(sb.cals[ps], sb.sweep_csv(ps)):
            rows.append((ps, r["finger"], r["degree"], "%.2f..%.2f" % r["range_deg"], r["n_cdeg"],
                         fmt(r["fi_worst_mN"], 3), fmt(r["fi_arith_worst_mN"], 3), fmt(r["fi_counts_worst_mN"], 3),
                         fmt(r["fm_worst_mN"], 3), fmt(r["fc_worst_mN"], 3)))
            worst["fi"] = max(worst["fi"], r["fi_worst_mN"])
            worst["fc"] = max(worst["fc"], r["fc_worst_mN"])
    ctx.results["accuracy"] = {"rows": rows, "worst": worst}
    txt = [
        "## 3. Fixed-point accuracy against float64\n",
        "Calibrations fitted (softhand.calibrate.fit_file) from a simulated free-space sweep of each hand (plant "
        "seed). F_i: the board's integer Horner (softhand_shared.fixedpoint.eval_poly_mN) at every centidegree "
        "of the calibrated range against float64 of the unquantised least-squares fit (\"total\") and of the q6 "
        "coefficients (\"arithmetic\"). From raw counts: every bend count whose angle is in the range (angle, "
        "then F_i) and every FSR count up to 5 N (F_m), integer path vs float64 of the same formulas; F_c = F_m - F_i "
        "worst over the full cross product. Issue 2 asks F_i within 1 mN.\n",
        table(("plant", "finger", "degree", "range (deg)", "cdeg points", "F_i total (mN)", "F_i arithmetic (mN)",
               "F_i from bend counts (mN)", "F_m from FSR counts (mN)", "F_c worst (mN)"), rows),
        "",
        "Worst F_i error %s mN (target <= 1 mN: %s); worst F_c error from raw counts %s mN."
        % (fmt(worst["fi"], 3), verdict(worst["fi"] <= 1.0), fmt(worst["fc"], 3)),
    ]
    return "\n".join(txt)


def section_telemetry(ctx):
    import bench_tele
    sb = ctx.simbench()
    secs = ctx.args.tele_seconds if ctx.args.tele_seconds else (2.0 if ctx.quick else 60.0)
    rates = (100, 1000) if ctx.quick else (100, 200, 500, 1000)
    res = bench_tele.telemetry_rates(sb.flash_tpl, ctx.work / "tele", rates=rates, seconds=secs, heapsize=sb.heap)
    ctx.results["telemetry"] = res
    rows = []
    best = None
    for r in res["rows"]:
        ok = r["lost"] == 0 and r["resets"] == 0 and r["records"] > 0
        full = ok and r["board_hz"] >= 0.97 * r["requested_hz"]
        if ok and (best is None or r["board_hz"] > best):
            best = r["board_hz"]
        rows.append((r["requested_hz"], fmt(r["delivered_hz"], 1), fmt(r["board_hz"], 1), r["records"],
                     r["gaps"], r["crc_errors"] + r["bad_lines"], r["resets"], r["overruns"],
                     "yes" if full else ("no loss, but below the requested rate" if ok else "**records lost**")))
    txt = [
        "## 4. Telemetry throughput\n",
        "The virtual board (`softhand sim`'s VirtualBoard, real time, pico profile, heap %s) on its pseudo-terminal, "
        "read by the host link `softhand.link.Board.records` (what `softhand monitor` records with), %s s per "
        "rate. Lost = seq gaps + CRC/undecodable lines. Delivered = records per wall second; board = records per "
        "second of the board's own t_ms. The firmware sends at most one record per 5 ms control step.\n"
        % (sb.heap, fmt(secs, 0)),
        table(("requested Hz", "delivered Hz", "board Hz", "records", "seq gaps", "bad lines", "resets",
               "overruns", "sustained"), rows),
        "",
        "Highest loss-free rate: %s records/s (aim 1 kHz: %s)." % (fmt(best, 1),
                                                                  verdict(best is not None and best >= 970)),
    ]
    return "\n".join(txt)


def _mean(v):
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return sum(v) / len(v) if v else float("nan")


def _max(v):
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return max(v) if v else float("nan")


def section_sim(ctx):
    import bench_sim as B
    sb = ctx.simbench()
    q = ctx.quick
    seeds = ctx.plant_seeds()
    for ps in seeds:
        sb.calibrate(ps)
    out = ["## 5. The simulated hand against the thesis (chapter 5)\n",
           "Headless scenarios: the deployed firmware (.mpy) on the MicroPython VM with the simulator's plant "
           "(heap %s), in virtual time. TRUE forces from the simulator's truth log (every %d ms), the board's "
           "estimates from its 200 Hz telemetry; the clocks are aligned on the first valve pulse. Calibrations: "
           "a simulated free-space sweep of each hand fitted by softhand.calibrate (plant seeds %s). Plant "
           "parameters are the simulator's own; nothing is tuned here.\n" % (sb.heap, B.TRUTH_MS, seeds)]
    res = {}
    # 5a contact detection
    t0 = time.monotonic()
    cd = B.contact_detection(sb, [(ps, 1 + ps) for ps in seeds])
    res["contact"] = cd
    rows = [(r["plant_seed"], r["finger"], fmt(r["delay_ms"], 0), fmt(r["true_force_at_detect_n"], 3),
             fmt(r["est_fc_at_detect_n"], 3), fmt(r["duty_pct_at_detect"], 1)) for r in cd]
    worst_delay = _max([r["delay_ms"] for r in cd])
    missing = sum(1 for r in cd if r["delay_ms"] is None)
    ok_delay = missing == 0 and worst_delay <= 100.0
    out += ["### 5a. Contact detection at the thesis ramp (+2 % duty / 200 ms from 0, rigid can touched near 40 % duty)\n",
            table(("plant", "finger", "delay touch -> detection (ms)", "true force at detection (N)",
                   "board F_c at detection (N)", "duty at detection (%)"), rows), "",
            "Thesis: ~400 ms. Worst delay %s ms, mean %s ms%s. Target <= 100 ms: %s."
            % (fmt(worst_delay), fmt(_mean([r["delay_ms"] for r in cd])),
               (" (%d fingers never detected contact)" % missing) if missing else "", verdict(ok_delay)), ""]
    ctx.results["targets"]["contact"] = (ok_delay, "worst %s ms" % fmt(worst_delay))
    # 5b free space
    chunks = [(1, 101)] if q else [(seeds[k % len(seeds)], 101 + k) for k in range(4)]
    per = 1 if q else 25
    fs = B.free_space(sb, chunks, per)
    res["free"] = fs
    n_att = sum(c["attempts"] for c in fs)
    n_sched = sum(c["scheduled"] for c in fs)
    n_false = sum(sum(c["false"]) for c in fs)
    n_fing = sum(sum(1 for x in c["no_object"]) * c["attempts"] for c in fs)
    n_noobj = sum(sum(c["no_object"]) for c in fs)
    rows = [(c["plant_seed"], c["seed"], "%d/%d" % (c["attempts"], c["scheduled"]), "/".join(str(x) for x in c["false"]),
             "/".join(str(x) for x in c["no_object"]),
             ", ".join("%s x%d" % kv for kv in sorted(c["faults"].items())) or "none",
             ("%d: %s" % (c["refused"], "; ".join(c["refused_why"]))) if c["refused"] else "0") for c in fs]
    out += ["### 5b. False contact detections in free space\n",
            "Each attempt: `clear`, `grasp 1000 1000 2000` with no object, the thesis ramp to maximum closure "
            "(90 %%), NO_OBJECT after 1 s at the top, `release`; %d attempts scheduled (x 3 fingers) over %d runs "
            "with different noise seeds; attempts = grasps the board accepted.\n" % (n_sched, len(fs)),
            table(("plant", "seed", "attempts accepted", "false detections f1/f2/f3", "NO_OBJECT reports f1/f2/f3",
                   "faults latched", "grasps refused"), rows), "",
            "False detections: %d in %d approaches (%d finger-approaches; %d ended NO_OBJECT as they should). "
            "Target 0 in 100 sweeps: %s%s." % (n_false, n_att, n_fing, n_noobj,
                                               verdict(n_false == 0 and n_att >= 100),
                                               "" if n_att >= 100 else " (only %d attempts in this run)" % n_att), ""]
    ctx.results["targets"]["false"] = (n_false == 0 and n_att >= 100, "%d false in %d approaches" % (n_false, n_att))
    # 5c estimation error
    angles = (55.0,) if q else (35.0, 55.0, 75.0)
    targets = (2000,) if q else (2000, 4000)
    ee = B.estimation_error(sb, 1, angles, targets, hold_s=3.0 if q else 6.0)
    res["estimation"] = ee
    rows = [(fmt(r["angle_deg"], 0), fmt(r["target_n"], 1), r["finger"], fmt(r["angle_at_hold_deg"], 1),
             fmt(r["mean_true_n"], 3), fmt(r["mean_err_n"], 3), fmt(r["rms_err_n"], 3), fmt(r["max_abs_err_n"], 3))
            for r in ee]
    out += ["### 5c. Contact-force estimation error (board F_c - true force) while holding\n",
            "Rigid object with its contact angle set per run (finger configurations), all fingers at the target, "
            "last 3 s of the hold (plant 1).\n",
            table(("contact angle (deg)", "target (N)", "finger", "finger angle at hold (deg)", "true force (N)",
                   "mean error (N)", "RMS error (N)", "max |error| (N)"), rows), "",
            "Thesis: 0.1-0.5 N. Worst mean |error| %s N; worst RMS %s N."
            % (fmt(_max([abs(r["mean_err_n"]) for r in ee]), 3), fmt(_max([r["rms_err_n"] for r in ee]), 3)), ""]
    # 5d one finger
    of = B.one_finger(sb, 1, targets_mN=(2500,) if q else (2500, 4000),
                      gains=({"Kp 10 Ki 1.5": B.GAINS["Kp 10 Ki 1.5"]} if q else B.GAINS))
    res["one_finger"] = of
    thesis = {("Kp 20 Ki 3", 2.5): 0.48, ("Kp 20 Ki 3", 4.0): 0.6, ("Kp 10 Ki 1.5", 2.5): 0.13, ("Kp 10 Ki 1.5", 4.0): 0.3}
    rows = []
    for r in of:
        rows.append((r["gains"], fmt(r["target_n"], 1), fmt(thesis.get((r["gains"], r["target_n"])), 2),
                     fmt(r.get("rmse_true_from_contact_n"), 3), fmt(r.get("rmse_est_from_contact_n"), 3),
                     fmt(r.get("rmse_true_hold_n"), 3), fmt(r.get("rmse_est_hold_n"), 3), fmt(r.get("holding_s"), 1),
                     fmt(r.get("rmse_true_last3_n"), 3), fmt_s(r.get("settling_true_s")), fmt_s(r.get("settling_est_s")), fmt(r.get("max_true_n"), 2),
                     verdict((r.get("rmse_true_hold_n") or 9) <= 0.1)))
    out += ["### 5d. One finger, 2.5 N and 4 N targets, both thesis gain sets (finger 1 against the can)\n",
            "20 s runs. RMSE against the target from contact detection to the end (as the thesis), while the board "
            "reports HOLDING (status 3: |error| within max(0.1 N, 10 %) for 100 ms), and over the last 3 s; "
            "settling = time from detection until the force's 100 ms moving average stays within max(0.1 N, 5 %) "
            "of the target to the end.\n",
            table(("gains", "target (N)", "thesis RMSE (N)", "true RMSE from contact (N)", "board-estimate RMSE (N)",
                   "true RMSE while HOLDING (N)", "estimate RMSE while HOLDING (N)", "time HOLDING (s)",
                   "true RMSE last 3 s (N)", "settling true (s)", "settling estimate (s)",
                   "max true force (N)",
                   "holding RMSE <= 0.1 N"), rows), ""]
    # 5e three fingers
    st = B.three_finger_step(sb, 1)
    res["step"] = st
    thesis_set = (0.4, 1.0, 0.8)
    thesis_rmse = (0.134, 0.359, 0.194)
    rows = []
    for r, ol, ts, tr in zip(st["closed"], st["open"], thesis_set, thesis_rmse):
        rows.append((r["finger"], fmt(ts, 1), fmt_s(r.get("settle_up_s")), fmt_s(r.get("settle_down_s")),
                     fmt_s(r.get("settle_up_est_s")), fmt_s(r.get("settle_down_est_s")),
                     fmt_s(ol["settle_up_s"]), fmt_s(ol["settle_down_s"]), fmt(tr, 3), fmt(r.get("rmse_true_n"), 3),
                     fmt(r.get("rmse_est_n"), 3), fmt(r.get("rmse_true_hold_n"), 3), fmt(r.get("holding_s"), 1),
                     fmt(r.get("rmse_true_last3_n"), 3)))
    sets = [r.get("settle_down_s") for r in st["closed"]] + [r.get("settle_up_s") for r in st["closed"]]
    never = any(v is None or math.isnan(v) for v in sets)
    worst_set = float("inf") if never else _max(sets)
    holds = ([r.get("rmse_true_hold_n") for r in st["closed"]] +
             [r.get("rmse_true_hold_n") for r in of if r["gains"] == "Kp 10 Ki 1.5"])
    never_held = any(v is None or math.isnan(v) for v in holds)
    worst_hold = float("inf") if never_held else _max(holds)
    out += ["### 5e. Three fingers, step reference 0 -> 3 -> 2 N (thesis fig. 5.20), and the open-loop bound\n",
            "Closed loop: `grasp 3000 3000 3000` (the thesis ramp until contact, then PI), `target 2000 2000 2000` "
            "at %g s, %g s run. Settling: the 100 ms moving average of the force (true, and the board's "
            "estimate) within 0.15 N of 3 N (from detection) / 0.1 N of 2 N (from the change) until the phase "
            "ends; \"never\" = not within the band before the phase ended. Open loop on the same plant and seeds: "
            "the valve duty stepped straight to the duties the closed loop ended at in each phase (%s), no ramp, "
            "no feedback; settling to its own final force (0 -> u3 counted from the command, free travel "
            "included).\n"
            % (st["t_change"], st["dur"],
               ", ".join("f%d %d->%d" % (o["finger"], o["duty_u16"][0], o["duty_u16"][1]) for o in st["open"])),
            table(("finger", "thesis settling (s)", "true 0->3 N (s)", "true 3->2 N (s)", "estimate 0->3 N (s)",
                   "estimate 3->2 N (s)",
                   "open loop 0->u3 (s)", "open loop u3->u2 (s)", "thesis RMSE (N)", "true RMSE (N)",
                   "estimate RMSE (N)", "true RMSE while HOLDING 2 N (N)", "time HOLDING (s)",
                   "true RMSE last 3 s (N)"), rows), "",
            "Minimum-time open loop (the physical bound): every valve at full duty (90 %) until that finger's "
            "true force reaches 3 N, then straight to its holding duty; times from the first touch:\n",
            table(("finger", "touch -> 3 N at full duty (s)", "settling within 0.15 N of its final force (100 ms average, s)",
                   "final force (N)"),
                  [(m["finger"], fmt(m["rise_s"], 3), fmt_s(m["settle_s"]), fmt(m["final_n"], 2))
                   for m in st.get("min_time", [])]), "",
            "Target settling <= 300 ms: %s (worst %s). Target true-force RMSE while holding <= 0.1 N: %s (worst %s; "
            "three fingers and the Kp 10 Ki 1.5 single finger)." % (
                verdict(worst_set <= 0.3), "never (true force, some finger)" if never else fmt(worst_set, 2) + " s",
                verdict(worst_hold <= 0.1), "never HOLDING for some finger" if never_held else fmt(worst_hold, 3) + " N"), ""]
    ctx.results["targets"]["settling"] = (worst_set <= 0.3, "three-finger step, true force: worst %s" % (
        "never within the band for some finger" if never else fmt(worst_set, 2) + " s"))
    ctx.results["targets"]["rmse"] = (worst_hold <= 0.1, "while the board reports HOLDING: " + (
        "never HOLDING for some finger" if never_held else "worst %s N" % fmt(worst_hold, 3)))
    # 5f grasp trials
    cups = ("plastic_cup", "paper_cup")
    levels = [B.BEST_LEVEL["plastic_cup"], B.BEST_LEVEL["paper_cup"]] if q else list(range(len(B.THESIS_LEVELS)))
    att = 1 if q else 10
    gt = B.grasp_trials(sb, cups, sorted(set(levels)), att, seeds)
    res["grasps"] = gt
    grasp_ok = True
    for cup in cups:
        rows = []
        for li in sorted(set(levels)):
            rs = [g for g in gt if g["cup"] == cup and g["level"] == li]
            dr = sum(1 for g in rs if g["dropped"])
            de = sum(1 for g in rs if g["deformed"])
            good = sum(1 for g in rs if not g["dropped"] and not g["deformed"])
            th = B.THESIS_TABLE[cup][li]
            lv = B.THESIS_LEVELS[li]
            best = li == B.BEST_LEVEL[cup]
            if best and good != len(rs):
                grasp_ok = False
            rows.append(("%g/%g/%g" % tuple(x / 1000.0 for x in lv) + (" (thesis best)" if best else ""),
                         "%d/%d" % (dr, len(rs)), "%d/10" % th[0], "%d/%d" % (de, len(rs)), "%d/10" % th[1],
                         "%d/%d" % (good, len(rs)) + ((" " + verdict(good == len(rs) and len(rs) >= 10)) if best else ""),
                         fmt(_max([max(g["max_true_force_n"]) for g in rs]), 2)))
        out += ["### 5f. Grasp trials, %s (thesis table %s)\n" % (cup.replace("_", " "), "5.1" if cup == "plastic_cup" else "5.2"),
                "Grasp at the targets, lift 30 cm at 6 s, rotate +90 deg at 8 s, -90 deg at 10 s, back at 12 s; "
                "%d attempt(s) per level, seeds varied per attempt (object instance and noise), hands cycling over "
                "plant seeds %s.\n" % (att, seeds),
                table(("targets F1/F2/F3 (N)", "dropped", "thesis dropped", "deformed", "thesis deformed",
                       "held intact", "max true force (N)"), rows), ""]
    ctx.results["targets"]["grasps"] = (grasp_ok and att >= 10, "see 5f" + ("" if att >= 10 else " (1 attempt per level in this run)"))
    out.append("Simulator runs: %d scenarios; calibration sweeps: %s." % (
        sb.n, "; ".join("plant %d: degrees %s, sweep speed-up %sx%s" % (
            ps, "/".join(str(v) for v in sb.cal_info[ps]["degrees"].values()), sb.cal_info[ps].get("sweep_speedup"),
            (", failed first: " + " | ".join(sb.cal_info[ps]["failed_attempts"])) if sb.cal_info[ps]["failed_attempts"] else "")
            for ps in sorted(sb.cal_info))))
    ctx.results["sim"] = res
    return "\n".join(out)


TARGETS = (("alloc", "allocation 0 bytes per control step"),
           ("cheaper", "fixed-point step cheaper than the float baseline"),
           ("contact", "contact detected within 100 ms at the thesis ramp"),
           ("false", "0 false contact detections in 100 free-space sweeps"),
           ("settling", "settling within 300 ms"),
           ("rmse", "true-force RMSE while holding <= 0.1 N"),
           ("grasps", "10/10 grasps, neither drop nor deformation, at the thesis's best force, both cups"))

FUNCS = {"cost": section_cost, "memory": section_memory, "accuracy": section_accuracy,
         "telemetry": section_telemetry, "sim": section_sim}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="BENCHMARKS.md")
    ap.add_argument("--json", default=None, help="also write every raw figure as JSON here")
    ap.add_argument("--quick", action="store_true", help="small sizes (the test suite's)")
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated: " + ",".join(SECTIONS))
    ap.add_argument("--firmware-rev", default=None)
    ap.add_argument("--tele-seconds", type=float, default=None)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    for s in only:
        if s not in SECTIONS:
            ap.error("unknown section %r" % s)
    tmp = None
    if not args.workdir:
        tmp = tempfile.mkdtemp(prefix="softhand-bench-")
        args.workdir = tmp
    t_all = time.monotonic()
    load0 = os.getloadavg()[0]
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    ctx = Ctx(args)
    ctx.results["targets"] = {}
    parts = []
    try:
        for s in SECTIONS:
            if s not in only:
                continue
            t0 = time.monotonic()
            print("bench: %s ..." % s, file=sys.stderr, flush=True)
            try:
                parts.append(FUNCS[s](ctx))
            except Exception as e:
                traceback.print_exc()
                parts.append("## %s\n\nnot measured: %s: %s\n" % (s, type(e).__name__, str(e)[:600]))
            ctx.timings[s] = time.monotonic() - t0
            print("bench: %s done in %.0f s" % (s, ctx.timings[s]), file=sys.stderr, flush=True)
    finally:
        if tmp and not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    total = time.monotonic() - t_all
    load1 = os.getloadavg()[0]
    tg = ctx.results["targets"]
    trows = []
    for key, label in TARGETS:
        if key in tg:
            ok, fig = tg[key]
            trows.append((label, fig, verdict(ok)))
        else:
            trows.append((label, "not measured (section not run or failed)", "not measured"))
    head = ["# Benchmarks\n",
            "Generated by `make bench` (`tools/bench.py%s`) on %s; firmware %s%s; %s, %d CPUs, Python %s. "
            "Total wall time %.0f s (%s); load average %.1f at the start, %.1f at the end (other work on the "
            "machine slows the wall-clock figures and the real-time telemetry test; instruction counts and "
            "virtual-time results do not depend on it). Every figure below comes from this run; none is typed in."
            % (" --quick" if args.quick else "", started,
               ("git " + args.firmware_rev) if args.firmware_rev else "working tree",
               "" if args.firmware_rev else " at " + git_rev(), platform.machine(), os.cpu_count() or 0,
               platform.python_version(), total, ", ".join("%s %.0f s" % kv for kv in ctx.timings.items()),
               load0, load1),
            "" if not args.quick else "\n**Quick mode** (test sizes): the figures are not the benchmark's.\n",
            "## Targets\n", table(("target", "figure", "verdict"), trows), ""]
    text = "\n".join(head + parts) + "\n"
    Path(args.out).write_text(text)
    if args.json:
        Path(args.json).write_text(json.dumps(ctx.results, indent=1, default=str))
    print(text)
    print("bench: wrote %s in %.0f s" % (args.out, total), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
