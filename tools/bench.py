#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""`make bench`: measure the controller on the board's VM and the hand in the simulator; write BENCHMARKS.md
and BENCHMARKS.json (every figure, the seeds, the commit).

Usage: python tools/bench.py [--out BENCHMARKS.md] [--json FILE] [--quick] [--only SECTIONS] [--seed N]
                             [--hands N] [--methods thesis,ctl=1] [--cal-speed 1] [--cal-jobs 4]
                             [--firmware-rev REV] [--tele-seconds S] [--jobs N] [--workdir DIR]

Sections (the SECTIONS list below; a new one is one line there): calibration (every hand calibrated by the
user's workflow, softhand.workflow, FSR gain against the simulator's truth), cost (callgrind instruction
counts per stage, fixed point vs a float baseline, bytes allocated per step), memory (heap after boot and
peak during a grasp vs 128 KB), accuracy (fixed point vs float64 for those calibrations), telemetry
(highest loss-free record rate through the virtual board and the host link while the hand holds an
object), sim (thesis chapter 5 protocols with true and estimated forces, on 8 hands, per method), auto (one
button press with `auto` on six objects with lift and rotation, and the classifier's confusion table).

Seeds: the hands are plant seeds 1..--hands; every object and noise seed of every attempt is drawn from
--seed (bench_sim.SeedPlan), printed in the report; a rerun with another --seed gives new instances.
Methods: --methods runs the quality protocols once per named firmware method (a list of `set KEY VALUE`
commands sent after calibration, bench_sim.METHODS) on the same attempts, side by side; a key the
firmware does not know fails the run.

Every figure in the output comes from this run; each baseline is measured in the same run. A section
that cannot run says "not measured: <reason>" instead of a figure. --quick is the test suite's size
(1 hand, 1 sweep cycle, 1 attempt, 2 s telemetry); it exercises the same code paths.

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
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "board", "shared", "host", "tools"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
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


_ADAPT_CODE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from softhand_shared import calib, protocol
obj = json.loads(sys.stdin.read())
note = None
if obj.get("preset") not in protocol.PRESET_NAMES:
    note = "button preset %r (unknown to this firmware) -> %r" % (obj.get("preset"), protocol.PRESET_NAMES[0])
    obj = calib.seal(dict(obj, preset=protocol.PRESET_NAMES[0]))
calib.validate(obj)
print(json.dumps({"cal": obj, "note": note}))
"""


def calibration_adapter(shared_dir):
    """For --firmware-rev: cal -> (cal, note). Today's workflow names a button preset an older firmware may
    not know (issue 16's `auto`), and that firmware then refuses every grasp; the calibration is checked by
    the older firmware's own calib module (a subprocess with its shared/ first on the path), and an unknown
    button preset becomes that firmware's first one and the calibration is resealed. Sensor constants,
    polynomials and thresholds stay as measured; anything else the older firmware refuses stops the run."""

    def adapt(cal):
        p = subprocess.run(
            [sys.executable, "-c", _ADAPT_CODE, str(shared_dir)],
            input=json.dumps(cal),
            capture_output=True,
            text=True,
            timeout=60,
        )
        if p.returncode != 0:
            raise RuntimeError(
                "the calibration is not valid for the firmware in %s: %s" % (shared_dir, p.stderr[-600:])
            )
        out = json.loads(p.stdout)
        return out["cal"], out["note"]

    return adapt


def build_lib(board_dir, shared_dir, dest):
    """The deployed file set (.mpy packages, as `softhand deploy` lays out a board's flash) in ``dest``."""
    from softhand import deploy
    from softhand_sim import scenario as S

    dest = Path(dest)
    work = Path(tempfile.mkdtemp(prefix="bench-mpy-"))
    try:
        files = deploy.plan_files(
            Path(board_dir), Path(shared_dir), mpy_opts=deploy.mpy_options(S.vm_mpy_version()), workdir=work
        )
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
        import bench_sim

        self.methods = bench_sim.parse_methods(args.methods)
        self.seed = args.seed

    def simbench(self):
        if self._sb is None:
            from softhand_sim import scenario as S
            import bench_sim

            # scenarios build their flash from these folders (vmproc reads them at call time)
            S.vmproc.REPO_BOARD = Path(self.board_dir)
            S.vmproc.REPO_SHARED = Path(self.shared_dir)
            self._sb = bench_sim.SimBench(
                self.work / "sim",
                cal_speed=self.args.cal_speed,
                cal_cycles=1 if self.quick else 2,
                cal_quick=self.quick,
                master_seed=self.seed,
                cal_jobs=self.args.cal_jobs,
                cal_kind=self.args.calibration,
                jobs=self.args.jobs,
            )
            if self.args.firmware_rev:
                self._sb.cal_adapt = calibration_adapter(self.shared_dir)
        return self._sb

    def plant_seeds(self):
        """The hands: plant seeds 1..--hands (the same hands every run, so runs compare; their object and
        noise seeds come from --seed)."""
        return list(range(1, 1 + (self.args.hands or (1 if self.quick else 8))))


# ------------------------------------------------------------------------------------------ sections
def _vm_setup(ctx):
    """Calibration of plant 1 as a file, and the deployed .mpy firmware on the VM's path (as on a board)."""
    import bench_vmcost as V
    from softhand_sim import vmproc

    sb = ctx.simbench()
    cal = ctx.work / "cal1.json"
    cal.write_text(json.dumps(sb.firmware_calibration(1)))
    lib = ctx.work / "vmflash"
    if not lib.exists():
        build_lib(ctx.board_dir, ctx.shared_dir, lib)
    V.BOARD = V.SHARED = lib / "lib"
    V.SIMVM_MPY = vmproc.mpy_cache()
    V.REPO_BOARD_SRC = Path(ctx.board_dir)  # the world reads the profile table from source
    return V, cal, lib


def section_cost(ctx):
    V, cal, lib = _vm_setup(ctx)
    n_live = 200 if ctx.quick else 2000
    live = V.run_live(
        cal,
        ctx.work / "live",
        n=n_live,
        warm_steps=600 if not ctx.quick else 300,
        heap_lock_steps=200 if ctx.quick else 10000,
    )
    n = 20 if ctx.quick else 500
    if ctx.quick:
        cg = V.callgrind_costs(
            cal,
            live["fixed"],
            ctx.work / "callgrind",
            n=n,
            jobs=ctx.args.jobs,
            stages_fixed=("empty", "sensing", "estimation", "total"),
            stages_float=("sensing", "estimation", "total"),
        )
    else:
        cg = V.callgrind_costs(cal, live["fixed"], ctx.work / "callgrind", n=n, jobs=ctx.args.jobs)
    ctx.results["cost"] = {"live": live, "callgrind": cg}
    fx, fl = cg["fixed"], cg["float"]
    rows = []
    # (stage, label, does the float baseline do the same work?) The baseline implements sensing and
    # estimation completely (the same formulas); its control has contact, PI, valve and limits but not the
    # firmware's diagnostics (sensor-open/rail/stall checks), event queue, telemetry decimation, button
    # events and LED patterns, so control / step / total are NOT like for like: shown, not judged.
    names = (
        ("sensing", "sensing (3 fingers: bend + FSR + pressure counts -> angle, F_m)", True),
        ("estimation", "estimation (median + IIR, F_i polynomial, F_c)", True),
        (
            "control",
            "control (fixed: contact, PI, valve, limits, diagnostics, events, state machine, button, "
            "LED; float: contact, PI, valve, limits only)",
            False,
        ),
        ("fill", "telemetry record fill", True),
        ("encode", "telemetry line encode (same encoder in both)", True),
        ("rest", "unattributed: whole step minus the four stages above", False),
        ("step", "whole control step (Controller.step)", False),
        ("total", "step + telemetry line", False),
    )
    for k, label, same in names:
        if k not in fx or k not in fl:
            continue
        ratio = fx[k] / fl[k] if fl.get(k) else float("nan")
        rows.append(
            (label, fmt(fx[k]), fmt(fl[k]), fmt(ratio, 2), "yes" if same else "no: the fixed-point step does more")
        )
    both = [k for k, _, same in names if same and k in fx and k in fl and k != "encode"]
    fx_b = sum(fx[k] for k in both)
    fl_b = sum(fl[k] for k in both)
    if "adc" in fx:
        rows.append(
            ("of which fake ADC reads (simulator's read_u16, C on a board)", fmt(fx["adc"]), fmt(fl["adc"]), "")
        )
    lf, lfl = live["fixed"], live["float"]
    cheaper = fx_b < fl_b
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
        "hal objects, measured in the same run. The comparison is judged only on the stages both implement "
        '(column "same work"): the baseline has no diagnostics, event queue, telemetry decimation, button '
        "events or LED patterns.\n" % (cg["n"], fmt(cg["empty_per_iter"], 1), 600 if not ctx.quick else 300),
        table(("stage", "fixed point (instr/step)", "float baseline (instr/step)", "fixed / float", "same work"), rows),
        "",
        "Target: fixed point cheaper than the float baseline on the stages both implement (%s): %s (%s vs %s "
        "instructions per step)." % (" + ".join(both), verdict(cheaper), fmt(fx_b), fmt(fl_b)),
        "",
        "Caveat: these are x86-64 instruction counts of the unix port, where a float operation is one FPU "
        "instruction inside MicroPython's boxed-float code. An RP2040 (Cortex-M0+) has no FPU: every float "
        "add/multiply there is a software library call of tens of instructions, so the float baseline would "
        "cost relatively MORE on the board than this table shows (see the ARM reference section, when run).",
        "",
        "Bytes allocated per step (gc.mem_alloc() before/after each step + telemetry encode, GC disabled around "
        "it, %d steps while the simulator's plant runs between steps; profile esp32s3, grasp 2/2/4 N on a rigid "
        "object):\n" % lf["steps"],
        table(
            ("implementation", "bytes/step", "worst step (bytes)", "heap_lock() steps", "target 0 B/step"),
            [
                (
                    "fixed point (firmware)",
                    fmt(lf["bytes_per_step"], 1),
                    fmt(lf["worst_step_bytes"]),
                    "%d%s"
                    % (
                        lf["heap_locked_steps"],
                        (" (" + lf["heap_lock_error"] + ")") if lf["heap_lock_error"] else " passed",
                    ),
                    verdict(lf["bytes_total"] == 0 and not lf["heap_lock_error"]),
                ),
                (
                    "float baseline",
                    fmt(lfl["bytes_per_step"], 1),
                    fmt(lfl["worst_step_bytes"]),
                    "n/a (allocates)",
                    verdict(lfl["bytes_total"] == 0),
                ),
            ],
        ),
    ]
    ctx.results["targets"]["alloc"] = (
        lf["bytes_total"] == 0 and not lf["heap_lock_error"],
        "%s B/step (float baseline %s B/step)" % (fmt(lf["bytes_per_step"], 1), fmt(lfl["bytes_per_step"], 1)),
    )
    ctx.results["targets"]["cheaper"] = (
        cheaper,
        "stages both implement (%s): %s vs %s instr/step (%.2fx; x86, "
        "no FPU on an RP2040)" % ("+".join(both), fmt(fx_b), fmt(fl_b), fx_b / fl_b if fl_b else float("nan")),
    )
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
    except Exception as e:  # MemoryError inside the VM -> RuntimeError here
        msg = str(e)
        tight_txt = "FAILED: " + (msg[msg.find("MemoryError") :][:120] if "MemoryError" in msg else msg[:160])
        tight_ok = False
    ctx.results["memory"] = {"run": big, "fw_boot": fw_boot, "fw_peak": fw_peak, "heap_k": heap_k, "tight_ok": tight_ok}
    rows = [
        (
            "after boot (app.build, calibration loaded), collected",
            fmt(fw_boot),
            fmt(100.0 * fw_boot / BUDGET_BYTES, 1) + " %",
        ),
        (
            "peak live heap during the grasp (collected every step)",
            fmt(fw_live),
            fmt(100.0 * fw_live / BUDGET_BYTES, 1) + " %",
        ),
        (
            "peak including a command's garbage (%s)" % big["cmd_peak_what"],
            fmt(fw_cmd),
            fmt(100.0 * fw_cmd / BUDGET_BYTES, 1) + " %",
        ),
    ]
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
    sb.calibrate_all(ctx.plant_seeds())
    for ps in ctx.plant_seeds():
        for r in bench_acc.calibration_accuracy(sb.cals[ps], sb.sweep_csv(ps)):
            rows.append(
                (
                    ps,
                    r["finger"],
                    r["degree"],
                    "%.2f..%.2f" % r["range_deg"],
                    r["n_cdeg"],
                    fmt(r["fi_worst_mN"], 3),
                    fmt(r["fi_arith_worst_mN"], 3),
                    fmt(r["fi_counts_worst_mN"], 3),
                    fmt(r["fm_worst_mN"], 3),
                    fmt(r["fc_worst_mN"], 3),
                )
            )
            worst["fi"] = max(worst["fi"], r["fi_worst_mN"])
            worst["fc"] = max(worst["fc"], r["fc_worst_mN"])
    ctx.results["accuracy"] = {"rows": rows, "worst": worst}
    txt = [
        "## 3. Fixed-point accuracy against float64\n",
        "Calibrations of section 0 (the user's workflow, one per hand: plant seed). F_i: the board's integer Horner (softhand_shared.fixedpoint.eval_poly_mN) at every centidegree "
        'of the calibrated range against float64 of the unquantised least-squares fit ("total") and of the q6 '
        'coefficients ("arithmetic"). From raw counts: every bend count whose angle is in the range (angle, '
        "then F_i) and every FSR count up to 5 N (F_m), integer path vs float64 of the same formulas; F_c = F_m - F_i "
        "worst over the full cross product. Issue 2 asks F_i within 1 mN.\n",
        table(
            (
                "plant",
                "finger",
                "degree",
                "range (deg)",
                "cdeg points",
                "F_i total (mN)",
                "F_i arithmetic (mN)",
                "F_i from bend counts (mN)",
                "F_m from FSR counts (mN)",
                "F_c worst (mN)",
            ),
            rows,
        ),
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
    res = bench_tele.telemetry_rates(
        sb.flash_tpl,
        ctx.work / "tele",
        rates=rates,
        seconds=secs,
        heapsize=sb.heap,
        calibration=sb.calibrate(1),
        plant_seed=1,
        seed=ctx.seed,
    )
    ctx.results["telemetry"] = res
    rows = []
    best = None
    for r in res["rows"]:
        ok = r["lost"] == 0 and r["resets"] == 0 and r["records"] > 0
        full = ok and r["board_hz"] >= 0.97 * r["requested_hz"]
        if ok and (best is None or r["board_hz"] > best):
            best = r["board_hz"]
        rows.append(
            (
                r["requested_hz"],
                fmt(r["delivered_hz"], 1),
                fmt(r["board_hz"], 1),
                r["records"],
                r["longest_record_bytes"],
                r["gaps"],
                r["crc_errors"] + r["bad_lines"],
                r["fw_tele_dropped"],
                r["resets"],
                r["overruns"],
                "yes" if r["all_holding"] else "**no**",
                "yes" if full else ("no loss, but below the requested rate" if ok else "**records lost**"),
            )
        )
    txt = [
        "## 4. Telemetry throughput\n",
        "The virtual board (`softhand sim`'s VirtualBoard, real time, pico profile, heap %s) on its pseudo-terminal, "
        "read by the host link `softhand.link.Board.records` (what `softhand monitor` records with), %s s per "
        "rate, while the hand HOLDS a rigid can at %s N (plant 1, its workflow calibration; every finger "
        "HOLDING %s s after the grasp): every field is live, so the records are the longest the firmware sends. "
        "Lost = seq gaps + CRC/undecodable lines + the firmware's own `tele_dropped` (records it could not "
        "write to a full USB buffer: they get no seq, so the host would never see a gap). Delivered = records "
        "per wall second; board = records per second of the board's own t_ms. The firmware sends at most one "
        "record per 5 ms control step.\n"
        % (
            sb.heap,
            fmt(secs, 0),
            "/".join("%g" % (t / 1000.0) for t in res["targets_mN"]),
            res["hold"].get("holding_after_s"),
        ),
        table(
            (
                "requested Hz",
                "delivered Hz",
                "board Hz",
                "records",
                "longest record (bytes)",
                "seq gaps",
                "bad lines",
                "firmware tele_dropped",
                "resets",
                "overruns",
                "all fingers still HOLDING",
                "sustained",
            ),
            rows,
        ),
        "",
        "Highest loss-free rate: %s records/s (aim 1 kHz: %s)."
        % (fmt(best, 1), verdict(best is not None and best >= 970)),
    ]
    return "\n".join(txt)


def _mean(v):
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return sum(v) / len(v) if v else float("nan")


def _max(v):
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return max(v) if v else float("nan")


def _ok(v):
    return v is not None and not (isinstance(v, float) and math.isnan(v))


def mean_worst(rows, key, absval=False, higher_is_worse=True, missing_is_worst=True):
    """(mean, worst value, worst row, n missing) of rows[key]; a missing value (None/nan: never detected,
    never settled) counts as the worst when missing_is_worst."""
    vals = [(abs(r[key]) if absval else r[key], r) for r in rows if _ok(r.get(key))]
    miss = [r for r in rows if not _ok(r.get(key))]
    mean = sum(v for v, _ in vals) / len(vals) if vals else float("nan")
    if miss and missing_is_worst:
        return mean, None, miss[0], len(miss)
    if not vals:
        return mean, None, None, len(miss)
    v, r = (max if higher_is_worse else min)(vals, key=lambda x: x[0])
    return mean, v, r, len(miss)


def where(r, *extra):
    """ "plant 3, seed 12345[, finger 2]" of a result row."""
    if r is None:
        return ""
    out = ["plant %s" % r.get("plant_seed"), "seed %s" % r.get("seed")]
    for k in extra:
        if k in r:
            out.append("%s %s" % (k.replace("_", " "), r[k]))
    return ", ".join(out)


def mw_cells(rows, key, nd=3, absval=False, fmt_fn=None, *extra):
    """Two table cells: mean, and worst with where it happened ("never" for a missing value)."""
    mean, v, r, miss = mean_worst(rows, key, absval=absval)
    f = fmt_fn or (lambda x: fmt(x, nd))
    if r is None:
        return f(mean), "n/a"
    worst = ("never (%d of %d)" % (miss, len(rows))) if v is None else f(v)
    return f(mean), "%s (%s)" % (worst, where(r, *extra))


def section_calibration(ctx):
    from softhand import calibrate, workflow

    sb = ctx.simbench()
    seeds = ctx.plant_seeds()
    sb.calibrate_all(seeds)
    rows = []
    worst_cal = worst_nom = 0.0
    for ps in seeds:
        ci = sb.cal_info[ps]
        for g in ci["fsr_gain"]:
            rows.append(
                (
                    ps,
                    ci["seed"],
                    g["finger"],
                    fmt(g["true_mN_per_uS"], 3),
                    fmt(g["calibrated_mN_per_uS"], 3),
                    fmt(g["calibrated_err_pct"], 2),
                    fmt(g["nominal_mN_per_uS"], 3),
                    fmt(g["nominal_err_pct"], 2),
                    ci["degrees"].get(str(g["finger"]), "?"),
                )
            )
            worst_cal = max(worst_cal, abs(g["calibrated_err_pct"]))
            worst_nom = max(worst_nom, abs(g["nominal_err_pct"]))
    info_rows = [
        (
            ps,
            sb.cal_info[ps]["seed"],
            fmt(sb.cal_info[ps]["seconds"], 0),
            sb.cal_info[ps]["rows"],
            sb.cal_info[ps]["sweep_gaps"],
            sb.cal_info[ps]["checksum"],
            " | ".join(sb.cal_info[ps]["failed_attempts"]) or "none",
        )
        for ps in seeds
    ]
    ctx.results["calibration"] = {str(ps): sb.cal_info[ps] for ps in seeds}
    ctx.results["calibration_worst_pct"] = {"calibrated": worst_cal, "nominal": worst_nom}
    auto = (
        (
            "**`--calibration auto`**: these hands were NOT calibrated by the workflow described next but by "
            'the former headless sweep fitted on NOMINAL sensor constants (the "before" way), so their FSR '
            "gain is the nominal constant.\n\n"
        )
        if sb.cal_kind == "auto"
        else ""
    )
    return "\n".join(
        [
            "## 0. Calibration of every hand (the user's workflow)\n",
            auto + "Every hand (plant seed) is calibrated the way a user calibrates one: `softhand.workflow` (what "
            "`softhand demo` runs) on a virtual board of that hand in real time (speed %g): deploy with mpremote, "
            "bend two-point capture on the world's jig (0 and 90 deg), FSR capture with no load and the thesis's "
            "108.2 g battery once and twice (%s readings per point), a %d-cycle free-space sweep of every finger "
            "recorded over the host link, BIC fit with the plausibility check, flash. Every quality figure of "
            "sections 3 and 5 uses these calibrations. FSR gain against the simulator's truth (the plant's part "
            "gain, which no user sees), and the nominal constant an uncalibrated board uses:\n"
            % (sb.cal_speed, workflow.FORCE_SAMPLES_QUICK if sb.cal_quick else calibrate.FORCE_SAMPLES, sb.cal_cycles),
            table(
                (
                    "plant",
                    "noise seed",
                    "finger",
                    "true FSR gain (mN/uS)",
                    "calibrated (mN/uS)",
                    "calibrated error (%)",
                    "nominal (mN/uS)",
                    "nominal error (%)",
                    "F_i degree",
                ),
                rows,
            ),
            "",
            "Worst |FSR gain error|: calibrated %s %%, nominal %s %%.\n" % (fmt(worst_cal, 2), fmt(worst_nom, 2)),
            table(
                (
                    "plant",
                    "noise seed",
                    "wall s",
                    "sweep rows",
                    "sweep seq gaps",
                    "checksum",
                    "failed attempts (repeated)",
                ),
                info_rows,
            ),
            "",
        ]
    )


def section_sim(ctx):
    import bench_sim as B

    sb = ctx.simbench()
    q = ctx.quick
    seeds = ctx.plant_seeds()
    sb.calibrate_all(seeds)
    plan = sb.plan
    methods = ctx.methods
    mnames = [m for m, _ in methods]
    out = [
        "## 5. The simulated hand against the thesis (chapter 5)\n",
        "Headless scenarios: the deployed firmware (.mpy) on the MicroPython VM with the simulator's plant "
        "(heap %s), in virtual time. TRUE forces from the simulator's truth log (every %d ms), the board's "
        "estimates from its 200 Hz telemetry; the clocks are aligned on the first valve pulse. Hands: plant "
        "seeds %s, each calibrated by the user's workflow (section 0). Object and noise seeds of every "
        "attempt are drawn from the master seed %d (`--seed`); every method runs the same attempts. "
        "Methods (firmware `set` commands after calibration): %s. Mean over the attempts, and the worst "
        "with the hand and seed that gave it. Plant parameters are the simulator's own; nothing is tuned "
        "here.\n"
        % (
            sb.heap,
            B.TRUTH_MS,
            seeds,
            plan.master,
            "; ".join(
                "**%s** = %s" % (m, ", ".join("`set %s %d`" % kv for kv in sets) or "firmware defaults")
                for m, sets in methods
            ),
        ),
    ]
    for ps in seeds:
        sb.firmware_calibration(ps)
    if sb.cal_notes:
        out.append(
            "Firmware %s gets each calibration checked by its own calib module; changed for it: %s.\n"
            % (ctx.args.firmware_rev, "; ".join("hand %d: %s" % kv for kv in sorted(sb.cal_notes.items())))
        )
    res = {m: {} for m in mnames}
    tg = ctx.results["targets"]

    def target(key, m, ok, fig):
        tg.setdefault(key, {})[m] = (ok, fig)

    cost = {}
    last = [time.monotonic(), sb.virtual_s, sb.vm_cpu_s]

    def mark(name):
        now = [time.monotonic(), sb.virtual_s, sb.vm_cpu_s]
        cost[name] = {"wall_s": now[0] - last[0], "virtual_s": now[1] - last[1], "vm_cpu_s": now[2] - last[2]}
        last[:] = now

    # 5a contact detection: one approach per hand
    jobs = list(zip(seeds, plan.draw("contact", len(seeds))))
    rows = []
    for m, sets in methods:
        cd = B.contact_detection(sb, jobs, method=sets)
        res[m]["contact"] = cd
        mean, v, r, miss = mean_worst(cd, "delay_ms")
        ok = miss == 0 and v is not None and v <= 100.0
        target(
            "contact",
            m,
            ok,
            ("worst %s ms" % fmt(v))
            if v is not None
            else "never detected on %d of %d finger approaches" % (miss, len(cd)),
        )
        rows.append(
            (m, len(cd))
            + mw_cells(cd, "delay_ms", 0, False, None, "finger")
            + (miss,)
            + mw_cells(cd, "true_force_at_detect_n", 3, False, None, "finger")
            + (fmt(_mean([x["duty_pct_at_detect"] for x in cd]), 1), verdict(ok))
        )
    mark("5a contact")
    out += [
        "### 5a. Contact detection at the thesis ramp (+2 % duty / 200 ms from 0, rigid can touched near 40 % duty)\n",
        "One approach per hand (`grasp 1000 1000 2000`), all three fingers.\n",
        table(
            (
                "method",
                "finger approaches",
                "mean delay touch -> detection (ms)",
                "worst delay (ms)",
                "never detected",
                "mean true force at detection (N)",
                "worst true force at detection (N)",
                "mean duty at detection (%)",
                "target <= 100 ms",
            ),
            rows,
        ),
        "",
        "Thesis: ~400 ms.",
        "",
    ]
    # 5b free space: >= 100 approaches over all hands
    per = 1 if q else -(-100 // len(seeds))
    chunks = list(zip(seeds, plan.draw("free", len(seeds))))
    rows = []
    for m, sets in methods:
        fs = B.free_space(sb, chunks, per, method=sets)
        res[m]["free"] = fs
        n_att = sum(c["attempts"] for c in fs)
        n_false = sum(sum(c["false"]) for c in fs)
        n_noobj = sum(sum(c["no_object"]) for c in fs)
        worst = max(fs, key=lambda c: sum(c["false"]))
        faults = {}
        for c in fs:
            for k, n in c["faults"].items():
                faults[k] = faults.get(k, 0) + n
        ok = n_false == 0 and n_att >= 100
        target("false", m, ok, "%d false in %d approaches" % (n_false, n_att))
        rows.append(
            (
                m,
                "%d/%d" % (n_att, sum(c["scheduled"] for c in fs)),
                n_false,
                "%d (%s)" % (sum(worst["false"]), where(worst)),
                "%d of %d" % (n_noobj, 3 * n_att),
                ", ".join("%s x%d" % kv for kv in sorted(faults.items())) or "none",
                sum(c["refused"] for c in fs),
                verdict(ok) + ("" if n_att >= 100 else " (only %d attempts)" % n_att),
            )
        )
    mark("5b free space")
    out += [
        "### 5b. False contact detections in free space\n",
        "Each attempt: `clear`, `grasp 1000 1000 2000` with no object, the thesis ramp to maximum closure "
        "(90 %%), NO_OBJECT after 1 s at the top, `release`; %d attempts per hand, every hand, one noise "
        "seed per hand; attempts = grasps the board accepted.\n" % per,
        table(
            (
                "method",
                "attempts accepted",
                "false detections",
                "worst hand (false detections)",
                "finger-approaches ending NO_OBJECT",
                "faults latched",
                "grasps refused",
                "target 0 in 100",
            ),
            rows,
        ),
        "",
    ]
    # 5c estimation error
    angles = (55.0,) if q else (35.0, 55.0, 75.0)
    targets = (2000,) if q else (2000, 4000)
    hands = seeds[:1] if q else seeds
    # every hand at every target; the contact angle cycles over the configurations (each one on several
    # hands), which keeps 8 hands within the bench's time budget
    combos = [
        (ps, angles[(k * len(targets) + j) % len(angles)], t)
        for k, ps in enumerate(hands)
        for j, t in enumerate(targets)
    ]
    jobs = [(ps, s, a, t) for (ps, a, t), s in zip(combos, plan.draw("estimation", len(combos)))]
    rows = []
    for m, sets in methods:
        ee = B.estimation_error(sb, jobs, hold_s=3.0 if q else 6.0, method=sets)
        res[m]["estimation"] = ee
        for t in targets:
            sub = [r for r in ee if r["target_n"] == t / 1000.0]
            rows.append(
                (m, fmt(t / 1000.0, 1), len(sub))
                + mw_cells(sub, "mean_err_n", 3, True, None, "angle_deg", "finger")
                + mw_cells(sub, "rms_err_n", 3, False, None, "angle_deg", "finger")
                + mw_cells(sub, "max_abs_err_n", 3, False, None, "angle_deg", "finger")
            )
    mark("5c estimation")
    out += [
        "### 5c. Contact-force estimation error (board F_c - true force) while holding\n",
        "Rigid object with its contact angle set per run (%s deg: finger configurations, cycling over the "
        "hands and targets), all fingers at the target, last 3 s of the hold, on %d hand(s).\n"
        % ("/".join("%g" % a for a in angles), len(hands)),
        table(
            (
                "method",
                "target (N)",
                "finger runs",
                "mean |mean error| (N)",
                "worst |mean error| (N)",
                "mean RMS error (N)",
                "worst RMS error (N)",
                "mean max |error| (N)",
                "worst max |error| (N)",
            ),
            rows,
        ),
        "",
        "Thesis: 0.1-0.5 N.",
        "",
    ]
    # 5d one finger
    gains = {"Kp 10 Ki 1.5": B.GAINS["Kp 10 Ki 1.5"]} if q else B.GAINS
    t1 = (2500,) if q else (2500, 4000)
    combos = [(ps, g, t) for ps in hands for g in gains for t in t1]
    jobs = [(ps, s, g, t) for (ps, g, t), s in zip(combos, plan.draw("one_finger", len(combos)))]
    thesis = {
        ("Kp 20 Ki 3", 2.5): 0.48,
        ("Kp 20 Ki 3", 4.0): 0.6,
        ("Kp 10 Ki 1.5", 2.5): 0.13,
        ("Kp 10 Ki 1.5", 4.0): 0.3,
    }
    rows = []
    hold_rows = {m: [] for m in mnames}
    for m, sets in methods:
        of = B.one_finger(sb, jobs, gains=gains, method=sets)
        res[m]["one_finger"] = of
        for g in gains:
            for t in t1:
                sub = [r for r in of if r["gains"] == g and r["target_n"] == t / 1000.0]
                if g == "Kp 10 Ki 1.5":
                    hold_rows[m] += [dict(r, finger=1) for r in sub]
                rows.append(
                    (m, g, fmt(t / 1000.0, 1), fmt(thesis.get((g, t / 1000.0)), 2), len(sub))
                    + mw_cells(sub, "rmse_true_from_contact_n", 3)
                    + mw_cells(sub, "rmse_true_hold_n", 3)
                    + (fmt(_mean([r.get("holding_s") for r in sub]), 1),)
                    + mw_cells(sub, "rmse_true_last3_n", 3)
                    + mw_cells(sub, "settling_true_s", 2)
                    + mw_cells(sub, "max_true_n", 2)
                )
    mark("5d one finger")
    out += [
        "### 5d. One finger, 2.5 N and 4 N targets, both thesis gain sets (finger 1 against the can)\n",
        "20 s runs. RMSE of the TRUE force against the target from contact detection to the end (as the "
        "thesis), while the board reports HOLDING (status 3: |error| within max(0.1 N, 10 %) for 100 ms), and "
        "over the last 3 s; settling = time from detection until the force's 100 ms moving average stays "
        'within max(0.1 N, 5 %) of the target to the end ("never": it did not).\n',
        table(
            (
                "method",
                "gains",
                "target (N)",
                "thesis RMSE (N)",
                "runs",
                "mean RMSE from contact (N)",
                "worst",
                "mean RMSE while HOLDING (N)",
                "worst",
                "mean time HOLDING (s)",
                "mean RMSE last 3 s (N)",
                "worst",
                "mean settling (s)",
                "worst",
                "mean max force (N)",
                "worst",
            ),
            rows,
        ),
        "",
    ]
    # 5e three fingers
    jobs = list(zip(hands, plan.draw("step", len(hands))))
    rows = []
    baseline = None
    for k, (m, sets) in enumerate(methods):
        sts = B.three_finger_steps(sb, jobs, method=sets, open_loop=(k == 0))
        res[m]["step"] = sts
        if k == 0:
            baseline = sts
        closed = [r for st in sts for r in st["closed"]]
        for f in (1, 2, 3):
            sub = [r for r in closed if r["finger"] == f]
            rows.append(
                (m, f, fmt((0.4, 1.0, 0.8)[f - 1], 1))
                + mw_cells(sub, "settle_up_s", 2)
                + mw_cells(sub, "settle_down_s", 2)
                + (fmt((0.134, 0.359, 0.194)[f - 1], 3),)
                + mw_cells(sub, "rmse_true_n", 3)
                + mw_cells(sub, "rmse_true_hold_n", 3)
                + mw_cells(sub, "rmse_true_last3_n", 3)
            )
        sets_ = [r.get("settle_down_s") for r in closed] + [r.get("settle_up_s") for r in closed]
        never = any(not _ok(v) for v in sets_)
        worst_set = float("inf") if never else _max(sets_)
        holds = [dict(r) for r in closed] + hold_rows[m]
        hmean, hv, hr, hmiss = mean_worst(holds, "rmse_true_hold_n")
        target(
            "settling",
            m,
            worst_set <= 0.3,
            "worst %s" % ("never within the band (some finger)" if never else fmt(worst_set, 2) + " s"),
        )
        target(
            "rmse",
            m,
            hv is not None and hv <= 0.1,
            "worst %s (%s)" % ("never HOLDING" if hv is None else fmt(hv, 3) + " N", where(hr, "finger")),
        )
    mark("5e step")
    ol = [dict(o, seed=st["seed"]) for st in baseline for o in st["open"]]
    mt = [dict(o, seed=st["seed"]) for st in baseline for o in st["min_time"]]
    orows = []
    for f in (1, 2, 3):
        so = [o for o in ol if o["finger"] == f]
        sm = [o for o in mt if o["finger"] == f]
        orows.append(
            (f,)
            + mw_cells(so, "settle_up_s", 2)
            + mw_cells(so, "settle_down_s", 2)
            + mw_cells(sm, "rise_s", 3)
            + mw_cells(sm, "settle_s", 2)
        )
    out += [
        "### 5e. Three fingers, step reference 0 -> 3 -> 2 N (thesis fig. 5.20), and the open-loop bound\n",
        "Closed loop: `grasp 3000 3000 3000` (the thesis ramp until contact, then the force controller), "
        "`target 2000 2000 2000` at 10 s, 20 s run, every hand. Settling: the 100 ms moving average of the "
        "TRUE force within 0.15 N of 3 N (from detection) / 0.1 N of 2 N (from the change) until the phase "
        'ends; "never" = not within the band before the phase ended.\n',
        table(
            (
                "method",
                "finger",
                "thesis settling (s)",
                "mean 0->3 N (s)",
                "worst",
                "mean 3->2 N (s)",
                "worst",
                "thesis RMSE (N)",
                "mean RMSE (N)",
                "worst",
                "mean RMSE while HOLDING 2 N (N)",
                "worst",
                "mean RMSE last 3 s (N)",
                "worst",
            ),
            rows,
        ),
        "",
        "The plant's bound, on the same hands and seeds (method-independent, run once): open loop = the valve "
        "duty stepped straight to the duties the %s closed loop ended at in each phase (no ramp, no feedback), "
        "settling to its own final force (0 -> u3 counted from the command, free travel included); minimum "
        "time = every valve at full duty (90 %%) until that finger's true force reaches 3 N, then straight to "
        "its holding duty, times from the first touch.\n" % mnames[0],
        table(
            (
                "finger",
                "open loop 0->u3 mean (s)",
                "worst",
                "open loop u3->u2 mean (s)",
                "worst",
                "touch -> 3 N at full duty mean (s)",
                "worst",
                "min-time settling mean (s)",
                "worst",
            ),
            orows,
        ),
        "",
    ]
    # 5f grasp trials
    cups = ("plastic_cup", "paper_cup")
    levels = sorted(set([B.BEST_LEVEL["plastic_cup"], B.BEST_LEVEL["paper_cup"]] if q else range(len(B.THESIS_LEVELS))))
    att = 1 if q else 10
    gseeds = plan.draw("grasps", len(cups) * len(levels) * att)
    for m, sets in methods:
        res[m]["grasps"] = B.grasp_trials(sb, cups, levels, att, seeds, seeds=gseeds, method=sets)
    mark("5f grasps")
    for cup in cups:
        rows = []
        for li in levels:
            lv = B.THESIS_LEVELS[li]
            th = B.THESIS_TABLE[cup][li]
            best = li == B.BEST_LEVEL[cup]
            row = ["%g/%g/%g" % tuple(x / 1000.0 for x in lv) + (" (thesis best)" if best else ""), "%d/10, %d/10" % th]
            for m in mnames:
                rs = [g for g in res[m]["grasps"] if g["cup"] == cup and g["level"] == li]
                dr = sum(1 for g in rs if g["dropped"])
                de = sum(1 for g in rs if g["deformed"])
                good = len(rs) - sum(1 for g in rs if g["dropped"] or g["deformed"])
                bad = [g for g in rs if g["dropped"] or g["deformed"]]
                cell = "%d/%d, %d/%d, **%d/%d**" % (dr, len(rs), de, len(rs), good, len(rs))
                if bad:
                    cell += " (first failure: %s)" % where(bad[0])
                row.append(cell)
                row.append(fmt(_max([max(g["max_true_force_n"]) for g in rs]), 2))
            rows.append(tuple(row))
        head = ["targets F1/F2/F3 (N)", "thesis dropped, deformed"]
        for m in mnames:
            head += ["%s: dropped, deformed, held intact" % m, "%s: worst max true force (N)" % m]
        out += [
            "### 5f. Grasp trials, %s (thesis table %s)\n"
            % (cup.replace("_", " "), "5.1" if cup == "plastic_cup" else "5.2"),
            "Grasp at the targets, lift 30 cm at 6 s, rotate +90 deg at 8 s, -90 deg at 10 s, back at 12 s; "
            "%d attempt(s) per level, object instance and noise seed drawn per attempt (the same for every "
            "method), hands cycling over plant seeds %s.\n" % (att, seeds),
            table(head, rows),
            "",
        ]
    for m in mnames:
        ok = att >= 10
        figs = []
        for cup in cups:
            rs = [g for g in res[m]["grasps"] if g["cup"] == cup and g["level"] == B.BEST_LEVEL[cup]]
            good = sum(1 for g in rs if not (g["dropped"] or g["deformed"]))
            figs.append("%s %d/%d intact" % (cup.replace("_", " "), good, len(rs)))
            if good != len(rs):
                ok = False
        target(
            "grasps",
            m,
            ok,
            "at the thesis's best level: "
            + ", ".join(figs)
            + ("" if att >= 10 else " (1 attempt per level in this run)"),
        )
    out.append(
        "Simulator runs: %d scenarios, %.0f virtual s in %.0f s of VM CPU time "
        "(%.1fx real time per core; printed, not judged)."
        % (sb.n, sb.virtual_s, sb.vm_cpu_s, sb.virtual_s / sb.vm_cpu_s if sb.vm_cpu_s else float("nan"))
    )
    ctx.results["sim_cost"] = {
        "scenarios": sb.n,
        "virtual_s": sb.virtual_s,
        "vm_cpu_s": sb.vm_cpu_s,
        "vm_wall_s": sb.vm_wall_s,
        "protocols": cost,
    }
    out.append(
        "\nPer protocol (all methods): "
        + "; ".join(
            "%s %.0f s wall, %.0f virtual s, %.0f VM CPU s" % (k, v["wall_s"], v["virtual_s"], v["vm_cpu_s"])
            for k, v in cost.items()
        )
        + "."
    )
    ctx.results["sim"] = res
    return "\n".join(out)


TARGETS = (
    ("alloc", "allocation 0 bytes per control step"),
    ("cheaper", "fixed-point step cheaper than the float baseline"),
    ("contact", "contact detected within 100 ms at the thesis ramp"),
    ("false", "0 false contact detections in 100 free-space sweeps"),
    ("settling", "settling within 300 ms"),
    ("rmse", "true-force RMSE while holding <= 0.1 N"),
    ("grasps", "10/10 grasps, neither drop nor deformation, at the thesis's best force, both cups"),
    ("arm_step", "step + telemetry line <= 120,000 ARMv6-M instructions (issue 13)"),
    (
        "auto_grasp",
        "one button press with auto: can, hat, egg, plastic cup 10/10, paper cup >= 9/10, air none (issue 16)",
    ),
    ("auto_classify", "auto classification >= 95 % correct over >= 100 grasps (issue 16)"),
    ("auto_guard", "no auto grasp ends above its crush guard (issue 16)"),
)


def section_arm(ctx):
    """The 32-bit ARM reference (tools/bench_arm.py, QEMU Cortex-M0): its own figures and markdown."""
    try:
        import bench_arm
    except ImportError as e:
        return "## 32-bit ARM reference\n\nnot measured: tools/bench_arm.py cannot be imported (%s)\n" % e
    # the firmware measured is the one this run measures everywhere else (working tree or --firmware-rev)
    fig, md = bench_arm.measure(
        repo=Path(ctx.board_dir).parent,
        quick=ctx.quick,
        log=lambda m: print("bench: " + m, file=sys.stderr, flush=True),
    )
    ctx.results["arm"] = fig
    tot = fig["cost"]["instr"]["total"]
    ctx.results["targets"]["arm_step"] = (
        tot <= 120000,
        "{:,} ARMv6-M instructions per step + line".format(int(round(tot))),
    )
    return md


def section_auto(ctx):
    """Issue 16: the auto-grasp and confusion tables (tools/bench_auto.py)."""
    import bench_auto

    return bench_auto.section(ctx)


# The report's sections in order: (name, function(ctx) -> markdown text). A new section is one line here
# (e.g. ("arm", bench_arm.section) after importing tools/bench_arm.py); the function may put raw figures in
# ctx.results[name] (they go to BENCHMARKS.json) and target verdicts in ctx.results["targets"][key] =
# (ok, figure) or {method: (ok, figure)}, with a label in TARGETS.
SECTIONS = [
    ("calibration", section_calibration),
    ("cost", section_cost),
    ("memory", section_memory),
    ("accuracy", section_accuracy),
    ("telemetry", section_telemetry),
    ("sim", section_sim),
    ("arm", section_arm),
    ("auto", section_auto),
]


def _target_rows(tg, mnames):
    rows = []
    for key, label in TARGETS:
        v = tg.get(key)
        if v is None:
            rows.append((label, "not measured (section not run or failed)", "not measured"))
        elif isinstance(v, dict):
            for m in mnames:
                if m in v:
                    ok, fig = v[m]
                    rows.append(("%s [%s]" % (label, m), fig, verdict(ok)))
        else:
            ok, fig = v
            rows.append((label, fig, verdict(ok)))
    return rows


def compare_note(old_path, ctx, mnames):
    """The closing note: every target row of an earlier BENCHMARKS.json next to this run's."""
    try:
        old = json.loads(Path(old_path).read_text())
    except (OSError, ValueError) as e:
        return "## Before / after\n\nnot compared: cannot read %s: %s\n" % (old_path, e)
    om = old.get("meta", {})
    same = om.get("master_seed") == ctx.seed and om.get("plant_seeds") == ctx.plant_seeds()
    # a JSON of the bench before issue 12 (--json) holds the results at its top level, without "meta"
    old_methods = list(om.get("methods", {}) or mnames)
    before = {r[0]: (r[1], r[2]) for r in _target_rows(old.get("results", old).get("targets", {}), old_methods)}
    if len(old_methods) == 1:
        # one method before (e.g. --firmware-rev 491830b --methods kp=6554: that firmware's thesis PI): its
        # figures stand beside every method of this run
        for r in _target_rows(old.get("results", old).get("targets", {}), old_methods):
            before.setdefault(r[0].rsplit(" [", 1)[0], (r[1], r[2]))
    rows = []
    for label, fig, v in _target_rows(ctx.results["targets"], mnames):
        # an earlier run without methods has the thesis method's figures under the bare label
        b = before.get(label) or before.get(label.rsplit(" [", 1)[0], ("not in the earlier run", ""))
        rows.append((label, "%s (%s)" % b if b[1] else b[0], "%s (%s)" % (fig, v)))
    return "\n".join(
        [
            "## Before / after\n",
            "Before: %s (commit %s, calibration %s, methods %s, master seed %s, hands %s). After: this run. %s\n"
            % (
                old_path,
                om.get("commit"),
                om.get("calibration", "?"),
                ", ".join(old_methods),
                om.get("master_seed"),
                om.get("plant_seeds"),
                "Same seeds and hands." if same else "**Different seeds or hands: not like for like.**",
            ),
            table(("target", "before", "after"), rows),
            "",
        ]
    )


def main(argv=None):
    import bench_sim

    names = [n for n, _ in SECTIONS]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="BENCHMARKS.md")
    ap.add_argument(
        "--json",
        default=None,
        help="every figure, the seeds and the commit as JSON (default: --out with .json, e.g. BENCHMARKS.json)",
    )
    ap.add_argument("--quick", action="store_true", help="small sizes (the test suite's)")
    ap.add_argument("--only", default=",".join(names), help="comma-separated: " + ",".join(names))
    ap.add_argument(
        "--seed", type=int, default=1, help="master seed of every object and noise seed (default %(default)s)"
    )
    ap.add_argument("--hands", type=int, default=None, help="plant seeds 1..N (default 8, --quick 1)")
    ap.add_argument(
        "--methods",
        default="thesis,ctl1",
        help="firmware methods side by side: names from bench_sim.METHODS (%s) or KEY=INT[+KEY=INT], "
        "comma-separated, e.g. thesis,ctl=1 (default %%(default)s)" % ",".join(sorted(bench_sim.METHODS)),
    )
    ap.add_argument(
        "--cal-speed",
        type=float,
        default=1.0,
        help="virtual-board speed of the calibration workflow (default %(default)s = real time)",
    )
    ap.add_argument("--cal-jobs", type=int, default=4, help="hands calibrated at once (default %(default)s)")
    ap.add_argument(
        "--calibration",
        choices=("workflow", "auto"),
        default="workflow",
        help="workflow = the user's (default); auto = the former headless sweep on nominal sensor "
        "constants, for before/after figures on the same seeds",
    )
    ap.add_argument(
        "--compare",
        metavar="OLD.json",
        default=None,
        help="close the report with the before/after of every target against this earlier "
        "BENCHMARKS.json (same --seed and hands for a like-for-like comparison)",
    )
    ap.add_argument("--firmware-rev", default=None)
    ap.add_argument("--tele-seconds", type=float, default=None)
    ap.add_argument(
        "--jobs",
        type=int,
        default=(os.cpu_count() or 1) + 1,
        help="headless scenarios and callgrind runs at once (default CPUs + 1 = %(default)s: the host's own "
        "work between VM runs leaves a core idle otherwise; virtual-time figures and instruction counts do "
        "not depend on it)",
    )
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    for s in only:
        if s not in names:
            ap.error("unknown section %r" % s)
    try:
        bench_sim.parse_methods(args.methods)
    except ValueError as e:
        ap.error(str(e))
    if args.json is None:
        args.json = str(Path(args.out).with_suffix(".json"))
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
        for s, fn in SECTIONS:
            if s not in only:
                continue
            t0 = time.monotonic()
            print("bench: %s ..." % s, file=sys.stderr, flush=True)
            try:
                parts.append(fn(ctx))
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
    mnames = [m for m, _ in ctx.methods]
    rev = ("git " + args.firmware_rev) if args.firmware_rev else git_rev()
    head = [
        "# Benchmarks\n",
        "Generated by `make bench` (`tools/bench.py%s`) on %s; firmware %s%s; %s, %d CPUs, Python %s. "
        "Master seed %d (`--seed`), hands (plant seeds) %s, methods %s. "
        "Total wall time %.0f s (%s); load average %.1f at the start, %.1f at the end (other work on the "
        "machine slows the wall-clock figures and the real-time telemetry test; instruction counts and "
        "virtual-time results do not depend on it). Every figure below comes from this run; none is typed in. "
        "All figures as JSON: %s."
        % (
            " --quick" if args.quick else "",
            started,
            ("git " + args.firmware_rev) if args.firmware_rev else "working tree",
            "" if args.firmware_rev else " at " + git_rev(),
            platform.machine(),
            os.cpu_count() or 0,
            platform.python_version(),
            ctx.seed,
            ctx.plant_seeds(),
            ", ".join(mnames),
            total,
            ", ".join("%s %.0f s" % kv for kv in ctx.timings.items()),
            load0,
            load1,
            Path(args.json).name,
        ),
        "" if not args.quick else "\n**Quick mode** (test sizes): the figures are not the benchmark's.\n",
        "## Targets\n",
        table(("target", "figure", "verdict"), _target_rows(ctx.results["targets"], mnames)),
        "",
    ]
    if args.compare:
        parts.append(compare_note(args.compare, ctx, mnames))
    text = "\n".join(head + parts) + "\n"
    Path(args.out).write_text(text)
    meta = {
        "commit": rev,
        "started": started,
        "calibration": args.calibration,
        "quick": bool(args.quick),
        "master_seed": ctx.seed,
        "plant_seeds": ctx.plant_seeds(),
        "methods": {m: sets for m, sets in ctx.methods},
        "sections_s": ctx.timings,
        "total_s": total,
        "load_average": [load0, load1],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "cmdline": sys.argv[1:] if argv is None else list(argv),
    }
    if ctx._sb is not None:
        meta["scenario_seeds_note"] = (
            "every attempt's object/noise seed is in its result row ('seed'); "
            "bench_sim.SeedPlan(master_seed).draw(protocol, n) reproduces them"
        )
    Path(args.json).write_text(json.dumps({"meta": meta, "results": ctx.results}, indent=1, default=str))
    print(text)
    print("bench: wrote %s and %s in %.0f s" % (args.out, args.json, total), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
