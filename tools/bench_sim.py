# SPDX-License-Identifier: MIT
"""Quality benchmarks on the simulated hand, with the thesis's protocols (chapter 5), for tools/bench.py.

Every run is a headless scenario (softhand.scenario_runner.run_scenario): the unmodified firmware (.mpy, as
deployed) on the MicroPython VM with the simulator's plant, in virtual time. The board's own view comes
from its telemetry (200 Hz, every control step; t_ms is the firmware's clock); the TRUE forces come from
the world's truth log (``record_truth``, every ``TRUTH_MS``). The two clocks are aligned on the first
non-zero valve duty, which both logs contain (error below one truth period).

Calibrations are made as a user makes them (softhand.workflow, the workflow `softhand demo` runs: deploy,
bend two-point capture, FSR capture with known weights, free-space sweep, fit, flash) on a real-time
virtual board of that very hand, once per plant seed, and passed inline to every scenario of that hand.
Nothing here changes the plant: objects use the simulator's defaults except where a protocol says where
the object sits (e.g. contact angle for "several finger configurations").
"""

import json
import math
import shutil
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from softhand import scenario_runner as S
from softhand_sim.scenario import lift_rotate_events

TRUTH_MS = 2
HEAP = "512k"  # the VM heap for quality runs (plant + world + firmware; the 128 KB budget is
# measured on its own in the memory section)
THESIS_LEVELS = (
    (2000, 2000, 4000),
    (1500, 1500, 3000),
    (1000, 1000, 2000),
    (750, 750, 1500),
    (500, 500, 1000),
    (250, 250, 500),
)
# thesis tables 5.1 / 5.2: (dropped, deformed) out of 10 per level, same order as THESIS_LEVELS
THESIS_TABLE = {
    "plastic_cup": ((0, 10), (0, 10), (0, 9), (0, 4), (0, 1), (6, 0)),
    "paper_cup": ((0, 10), (0, 8), (0, 2), (3, 1), (8, 0), (10, 0)),
}
BEST_LEVEL = {"plastic_cup": 4, "paper_cup": 2}  # the thesis's green columns (index in THESIS_LEVELS)
GAINS = {"Kp 20 Ki 3": (13107, 1966), "Kp 10 Ki 1.5": (6554, 983)}  # duty_u16 per N, per N s


# Named firmware methods the quality protocols run side by side on the same hands and seeds: each is a list
# of `set KEY VALUE` commands sent after calibration, before the protocol's own commands. "thesis" = the
# thesis's PI (ctl 0, Kp 10 %/N, Ki 1.5 %/(N s)), estimator (est 0: F_m - F_i) and threshold detector (det 0);
# "new" = the two-degree-of-freedom PI (issue 15), the FSR creep/hysteresis inverse and the angle-band + CUSUM
# detector (issue 14): the firmware's defaults; "ctl1" = ctl 1 with the other defaults; "fused" = "new" with
# est 2, the chamber pressure fused into the held estimate (issue 14 point 2); "ff" = "new" with the
# feedforward controller (ctl 2: plant-slope feedforward, fill/vent pulse, PI trim, issue 15); "ff_fused" =
# both (ctl 2, est 2, det 1). Extend here or give
# `--methods thesis,ctl=1,ctl=1+est=1`.
METHODS = {
    "thesis": [("ctl", 0), ("est", 0), ("det", 0)],
    "new": [("ctl", 1), ("est", 1), ("det", 1)],
    "fused": [("ctl", 1), ("est", 2), ("det", 1)],
    "ctl1": [("ctl", 1)],
    "ff": [("ctl", 2), ("est", 1), ("det", 1)],
    "ff_fused": [("ctl", 2), ("est", 2), ("det", 1)],
}


def parse_methods(text):
    """ "thesis,ctl=1,ctl=1+est=2" -> [(name, [(key, value), ...]), ...]; names from METHODS or key=value
    lists joined by '+'. ValueError on a malformed entry (the firmware refuses an unknown key at run time)."""
    out = []
    for name in [t.strip() for t in text.split(",") if t.strip()]:
        if name in METHODS:
            out.append((name, list(METHODS[name])))
            continue
        sets = []
        for kv in name.split("+"):
            k, sep, v = kv.partition("=")
            if not sep or not k.strip() or not v.strip().lstrip("-").isdigit():
                raise ValueError("method %r: give a name from %s or KEY=INT[+KEY=INT...]" % (name, sorted(METHODS)))
            sets.append((k.strip(), int(v)))
        out.append((name, sets))
    if not out:
        raise ValueError("no method given")
    return out


class SeedPlan:
    """Object and noise seeds for every attempt, drawn from one master seed (printed in the report): a rerun
    with another --seed gives new instances; every method gets the same seeds for the same attempt."""

    def __init__(self, master):
        self.master = int(master)

    def draw(self, protocol, n):
        import random

        rng = random.Random("%d/%s" % (self.master, protocol))
        return [rng.randrange(1, 2**31 - 1) for _ in range(n)]


class SimBench:
    """Calibrations per plant seed (the user's workflow, softhand.workflow) + a template flash; ``run(sc)``
    runs one scenario on a copy of it."""

    def __init__(
        self,
        workdir,
        heapsize=HEAP,
        timeout_s=600,
        cal_speed=1.0,
        cal_cycles=2,
        cal_quick=False,
        master_seed=1,
        cal_jobs=4,
        cal_kind="workflow",
        jobs=2,
    ):
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.heap = heapsize
        self.timeout = timeout_s
        self.cal_speed = cal_speed
        self.cal_cycles = cal_cycles
        self.cal_quick = cal_quick
        self.cal_jobs = cal_jobs
        self.jobs = max(1, int(jobs))  # headless scenarios run at once by every protocol (virtual time: the
        #                                figures do not depend on it, the wall time does)
        if cal_kind not in ("workflow", "auto"):
            raise ValueError("calibration must be workflow or auto")
        self.cal_kind = cal_kind
        self.plan = SeedPlan(master_seed)
        self.flash_tpl = S.build_flash(self.dir / "flash_tpl", mpy=True)
        self.cals = {}
        self.cal_info = {}
        # cal -> (cal, note): what the firmware under test gets (bench.py --firmware-rev: an older firmware);
        # the notes per plant seed go in the report
        self.cal_adapt = None
        self._fw_cals = {}
        self.cal_notes = {}
        self.lock = threading.Lock()
        self._cal_locks = {}
        self.n = 0
        self.virtual_s = 0.0  # totals over every scenario run: what the section cost, to extrapolate sizes
        self.vm_cpu_s = 0.0
        self.vm_wall_s = 0.0

    def calibrate_all(self, plant_seeds):
        """Calibrate these hands, ``cal_jobs`` at a time (virtual boards in real time: mostly waiting)."""
        with ThreadPoolExecutor(max_workers=max(1, self.cal_jobs)) as ex:
            list(ex.map(self.calibrate, plant_seeds))

    def calibrate(self, plant_seed):
        with self.lock:
            lk = self._cal_locks.setdefault(plant_seed, threading.Lock())
        with lk:
            if plant_seed in self.cals:
                return self.cals[plant_seed]
            res, failed = self.run_calibration(plant_seed)
            self.adopt(plant_seed, res, failed)
            return res["calibration"]

    def run_calibration(self, plant_seed):
        """Calibrate hand ``plant_seed`` (files in cal_dir); (calibrate_virtual_hand's result, failed attempts)."""
        from softhand import workflow

        # a calibration can fail (a fault latched mid-sweep, a stalled virtual board): a user would repeat
        # it; so do we, with new noise, and the report lists the failed attempts
        failed = []
        for s in self.plan.draw("calibration/%d" % plant_seed, 3):
            try:
                if self.cal_kind == "auto":
                    return self._auto(plant_seed, s), failed
                res = workflow.calibrate_virtual_hand(
                    plant_seed,
                    s,
                    self.cal_dir(plant_seed),
                    speed=self.cal_speed,
                    cycles=self.cal_cycles,
                    quick=self.cal_quick,
                    heapsize=self.heap,
                )
                return res, failed
            except Exception as e:  # CalibrateError, LinkError, DeployError, WorkflowError
                failed.append("noise seed %d: %s: %s" % (s, type(e).__name__, str(e)[:200]))
        raise RuntimeError("plant %d could not be calibrated: %s" % (plant_seed, "; ".join(failed)))

    def adopt(self, plant_seed, res, failed=()):
        """Use run_calibration's result for hand ``plant_seed`` (the tests share one calibration across
        xdist workers this way: tests/conftest.py); its files must be in cal_dir."""
        from softhand import workflow

        fit = res["fit"]
        info = {
            "source": self.cal_kind,
            "seed": res["seed"],
            "seconds": res["seconds"],
            "speed": res["speed"],
            "cycles": self.cal_cycles,
            "rows": sum(res["sweep"]["rows"].values()),
            "sweep_gaps": res["sweep"]["gaps"],
            "checksum": res["checksum"],
            "sensors": res["sensors"],
            "degrees": {k: v.get("degree") for k, v in fit["fingers"].items()},
            "fsr_gain": workflow.gain_errors(res, plant_seed),
            "failed_attempts": list(failed),
        }
        with self.lock:
            self.cals[plant_seed] = res["calibration"]
            self.cal_info[plant_seed] = info

    def _auto(self, plant_seed, seed):
        """The former way ("before" figures): a headless sweep fitted on NOMINAL sensor constants
        (softhand.scenario_runner.auto_calibration); no bend or force capture, so the FSR gain stays the
        nominal one."""
        from softhand import calibrate

        obj, info = S.auto_calibration(
            {"plant_seed": plant_seed, "seed": seed},
            self.cal_dir(plant_seed),
            heapsize=self.heap,
            timeout_s=self.timeout,
            cycles=self.cal_cycles,
        )
        nom = calibrate.nominal_calibration()["fingers"]
        sensors = {
            str(i + 1): {
                "r0_ohm": f["bend"]["r0_ohm"],
                "r90_ohm": f["bend"]["r90_ohm"],
                "fsr_mN_per_uS_q8": f["fsr"]["mN_per_uS_q8"],
                "fsr_offset_uS": f["fsr"]["offset_uS"],
            }
            for i, f in enumerate(obj["fingers"])
        }
        return {
            "calibration": obj,
            "checksum": obj.get("checksum"),
            "sensors": sensors,
            "seed": seed,
            "seconds": 0.0,
            "speed": None,
            "sweep": {"rows": {"all": info["rows"]}, "gaps": 0},
            "fit": {"fingers": {k: {"degree": v} for k, v in info["degrees"].items()}},
            "nominal": {"fsr_mN_per_uS_q8": [f["fsr"]["mN_per_uS_q8"] for f in nom]},
        }

    def firmware_calibration(self, plant_seed):
        """This hand's calibration as the firmware under test gets it (``cal_adapt``, else unchanged)."""
        cal = self.calibrate(plant_seed)
        if self.cal_adapt is None:
            return cal
        with self.lock:
            if plant_seed not in self._fw_cals:
                self._fw_cals[plant_seed], note = self.cal_adapt(cal)
                if note:
                    self.cal_notes[plant_seed] = note
            return self._fw_cals[plant_seed]

    def cal_dir(self, plant_seed):
        return self.dir / ("cal%d" % plant_seed)

    def sweep_csv(self, plant_seed):
        return self.cal_dir(plant_seed) / "sweep.csv"

    def run(self, sc, method=None):
        """One scenario on a copy of the template flash with this hand's calibration. ``method``: a list of
        (key, value) firmware parameters set at 0.25 s (after boot, before the protocol's commands); a
        `set` the firmware refuses (unknown key, out of range) raises RuntimeError."""
        sc = dict(sc)
        sc["calibration"] = self.firmware_calibration(sc["plant_seed"])
        sets = ["set %s %d" % kv for kv in (method or [])]
        if sets:
            sc["events"] = [{"t": 0.25, "do": "host", "line": ln} for ln in sets] + list(sc.get("events", []))
        with self.lock:
            self.n += 1
            k = self.n
        flash = self.dir / ("run%04d" % k) / "flash"
        shutil.copytree(self.flash_tpl, flash)
        try:
            r = S.run_scenario(
                sc,
                flash_dir=flash,
                heapsize=self.heap,
                timeout_s=self.timeout,
                workdir=self.dir / ("run%04d" % k) / "tmp",
            )
        finally:
            shutil.rmtree(self.dir / ("run%04d" % k), ignore_errors=True)
        t = r.get("timing", {})
        with self.lock:
            self.virtual_s += t.get("virtual_s") or 0.0
            self.vm_cpu_s += t.get("vm_cpu_s") or 0.0
            self.vm_wall_s += t.get("vm_wall_s") or 0.0
        if r.get("error"):
            raise RuntimeError("scenario failed: %s %s" % (r["error"], " | ".join(r.get("console", [])[-4:])))
        for h in r.get("host", []):
            if h["line"] in sets and not (h.get("reply") or {}).get("ok"):
                raise RuntimeError(
                    "method parameter `%s` refused by the firmware: %s"
                    % (h["line"], (h.get("reply") or {}).get("line", "no reply"))
                )
        return r


# ------------------------------------------------------------------------------------------ log helpers
def tele_list(r):
    return r["telemetry"].get("list", [])


def clock_offset_s(r):
    """virtual time - firmware t_ms/1000, from the first non-zero duty in both logs."""
    tv = None
    for d in r.get("truth", []):
        if any(d["duty_u16"]):
            tv = d["t"]
            break
    tm = None
    for rec in tele_list(r):
        if any(f["duty_u16"] for f in rec["fingers"]):
            tm = rec["t_ms"] / 1000.0
            break
    if tv is None or tm is None:
        raise RuntimeError("cannot align clocks: no valve activity in the logs")
    return tv - tm


def truth_series(r, finger):
    return [(d["t"], d["force_n"][finger]) for d in r.get("truth", [])]


def truth_at(series, t):
    """Linear interpolation of a (t, v) series at t."""
    lo, hi = 0, len(series) - 1
    if not series:
        return float("nan")
    if t <= series[0][0]:
        return series[0][1]
    if t >= series[hi][0]:
        return series[hi][1]
    while hi - lo > 1:
        m = (lo + hi) // 2
        if series[m][0] <= t:
            lo = m
        else:
            hi = m
    (t0, v0), (t1, v1) = series[lo], series[hi]
    return v0 + (v1 - v0) * (t - t0) / (t1 - t0) if t1 > t0 else v0


def window(series, t0, t1):
    return [v for t, v in series if t0 <= t <= t1]


def rmse(vals, ref):
    if not vals:
        return float("nan")
    return math.sqrt(sum((v - ref) ** 2 for v in vals) / len(vals))


SMOOTH_S = 0.1  # settling is judged on a 100 ms moving average: the FSR's 0.15 N noise (thesis 5.1.3)
# would otherwise leave a +-0.1 N band on single samples however well the loop settles


def smooth(series, win_s=SMOOTH_S):
    """Trailing moving average of a (t, v) series over win_s seconds."""
    out = []
    acc = 0.0
    j = 0
    for i, (t, v) in enumerate(series):
        acc += v
        while series[j][0] < t - win_s:
            acc -= series[j][1]
            j += 1
        out.append((t, acc / (i - j + 1)))
    return out


def settling_s(series, t0, t_end, target, band, win_s=SMOOTH_S):
    """Time from t0 after which the series' moving average (win_s) stays within target +- band up to t_end
    (nan if it never does)."""
    if win_s:
        series = smooth(series, win_s)
    last_out = None
    seen = False
    for t, v in series:
        if t < t0 or t > t_end:
            continue
        seen = True
        if abs(v - target) > band:
            last_out = t
    if not seen:
        return float("nan")
    if last_out is None:
        return 0.0
    if last_out >= t_end - 0.05:
        return float("nan")
    return last_out - t0


def holding_times(r, off, finger):
    """Virtual times of the telemetry records in which the board reports this finger HOLDING (status 3)."""
    return [rec["t_ms"] / 1000.0 + off for rec in tele_list(r) if rec["fingers"][finger]["status"] == 3]


def rmse_at(series, times, ref):
    """RMSE of the (interpolated) series against ref at the given times; nan if there are none."""
    if not times:
        return float("nan")
    return math.sqrt(sum((truth_at(series, t) - ref) ** 2 for t in times) / len(times))


def detect_times(r, off):
    """Per finger: (virtual time, record) of the first telemetry record in FORCE, or (None, None)."""
    out = []
    for i in range(3):
        hit = (None, None)
        for rec in tele_list(r):
            if rec["fingers"][i]["state"] == 2:
                hit = (rec["t_ms"] / 1000.0 + off, rec)
                break
        out.append(hit)
    return out


def _base(plant_seed, seed, obj, duration_s, events, tele=True):
    ev = [{"t": 0.2, "do": "host", "line": "tele 200"}] if tele else []
    return {
        "plant_seed": plant_seed,
        "seed": seed,
        "object": obj,
        "duration_s": duration_s,
        "events": ev + events,
        "record_truth": tele,
        "record_telemetry": tele,
        "truth_period_ms": TRUTH_MS,
        "final_status": False,
    }


# ------------------------------------------------------------------------------------------ protocols
def contact_detection(sb, seeds, dur=16.0, method=None):
    """Thesis 5.5: ramp +2 %/200 ms from 0 onto a rigid object (the simulator's can, touched at ~40 % duty).
    seeds: [(plant_seed, seed), ...]."""
    rows = []

    def one(ps, s):
        r = sb.run(
            _base(ps, s, {"kind": "rigid"}, dur, [{"t": 0.5, "do": "host", "line": "grasp 1000 1000 2000"}]), method
        )
        off = clock_offset_s(r)
        det = detect_times(r, off)
        out = []
        for i in range(3):
            ser = truth_series(r, i)
            tc = next((t for t, v in ser if v > 0.0), None)
            td, rec = det[i]
            out.append(
                {
                    "plant_seed": ps,
                    "seed": s,
                    "finger": i + 1,
                    "touch_s": tc,
                    "detect_s": td,
                    "delay_ms": (td - tc) * 1000.0 if (tc is not None and td is not None) else None,
                    "true_force_at_detect_n": truth_at(ser, td) if td is not None else None,
                    "est_fc_at_detect_n": rec["fingers"][i]["fc_mN"] / 1000.0 if rec else None,
                    "duty_pct_at_detect": rec["fingers"][i]["duty_u16"] * 100.0 / 65535 if rec else None,
                }
            )
        return out

    with ThreadPoolExecutor(max_workers=sb.jobs) as ex:
        for res in ex.map(lambda a: one(*a), seeds):
            rows.extend(res)
    return rows


def free_space(sb, chunks, attempts_per_chunk, period=12.5, method=None):
    """Free-space approaches (no object): every contact detection is a false one. One approach: `clear`
    (a fault latched by the previous attempt would refuse the grasp; faults are counted), grasp, ramp to
    max closure, NO_OBJECT after 1 s, release; then the next, ``period`` s after the last (new noise in
    every chunk). Only grasps the board accepted count as attempts. The approach reaches NO_OBJECT (and
    vents) ~10 s after its grasp, so the default period starts the next one ~2 s after the fingers vented."""

    def one(arg):
        ps, s = arg
        ev = []
        for j in range(attempts_per_chunk):
            t = 0.5 + j * period
            ev.append({"t": t - 0.2, "do": "host", "line": "clear"})
            ev.append({"t": t, "do": "host", "line": "grasp 1000 1000 2000"})
            ev.append({"t": t + min(11.2, period - 0.25), "do": "host", "line": "release"})
        r = sb.run(_base(ps, s, {"kind": "none"}, 0.5 + attempts_per_chunk * period, ev, tele=False), method)
        false = [0, 0, 0]
        noobj = [0, 0, 0]
        last = [None, None, None]
        for e in r["events"]:
            if e.get("ev") != "state":
                continue
            i = e["finger"] - 1
            # a detection is a transition into FORCE (later FORCE events are status changes within it)
            if e.get("state") == "FORCE" and last[i] != "FORCE":
                false[i] += 1
            if e.get("status") == "NO_OBJECT" and last[i] != "RELEASE" and e.get("state") == "RELEASE":
                noobj[i] += 1
            last[i] = e.get("state")
        grasps = [h for h in r["host"] if h["line"].startswith("grasp")]
        accepted = sum(1 for h in grasps if h.get("reply") and h["reply"].get("ok"))
        refused = [h["reply"].get("message", "") for h in grasps if h.get("reply") and not h["reply"].get("ok")]
        faults = {}
        for e in r["faults"]:
            k = str(e.get("code"))
            faults[k] = faults.get(k, 0) + 1
        return {
            "plant_seed": ps,
            "seed": s,
            "attempts": accepted,
            "scheduled": attempts_per_chunk,
            "false": false,
            "no_object": noobj,
            "refused": len(refused),
            "refused_why": sorted(set(refused))[:3],
            "faults": faults,
            "virtual_s": r["timing"]["virtual_s"],
        }

    with ThreadPoolExecutor(max_workers=sb.jobs) as ex:
        return list(ex.map(one, chunks))


def estimation_error(sb, jobs, hold_s=6.0, method=None):
    """Board F_c vs true force while holding a rigid object placed at several contact angles.
    jobs: [(plant_seed, seed, contact angle deg, target mN), ...]."""

    def one(arg):
        ps, seed, ang, tg = arg
        r = sb.run(
            _base(
                ps,
                seed,
                {"kind": "rigid", "contact_deg": ang},
                1.0 + 12.0 + hold_s,
                [{"t": 0.5, "do": "host", "line": "grasp %d %d %d" % (tg, tg, tg)}],
            ),
            method,
        )
        off = clock_offset_s(r)
        t1 = r["timing"]["virtual_s"] - 0.3
        t0 = t1 - 3.0
        out = []
        for i in range(3):
            ser = truth_series(r, i)
            errs = []
            for rec in tele_list(r):
                tv = rec["t_ms"] / 1000.0 + off
                if t0 <= tv <= t1 and rec["fingers"][i]["state"] == 2:
                    errs.append(rec["fingers"][i]["fc_mN"] / 1000.0 - truth_at(ser, tv))
            tw = window(ser, t0, t1)
            out.append(
                {
                    "plant_seed": ps,
                    "seed": seed,
                    "angle_deg": ang,
                    "target_n": tg / 1000.0,
                    "finger": i + 1,
                    "mean_true_n": sum(tw) / len(tw) if tw else float("nan"),
                    "mean_err_n": sum(errs) / len(errs) if errs else float("nan"),
                    "rms_err_n": rmse(errs, 0.0) if errs else float("nan"),
                    "max_abs_err_n": max(abs(e) for e in errs) if errs else float("nan"),
                    "angle_at_hold_deg": r["final_angle_deg"][i],
                }
            )
        return out

    rows = []
    with ThreadPoolExecutor(max_workers=sb.jobs) as ex:
        for res in ex.map(one, jobs):
            rows.extend(res)
    return rows


def one_finger(sb, jobs, gains=GAINS, dur=20.0, method=None):
    """Thesis 5.7 gain experiment: finger 1 alone against the can, 2.5 N and 4 N, both gain sets.
    jobs: [(plant_seed, seed, gain-set name in ``gains``, target mN), ...]."""

    def one(arg):
        ps, seed, gname, tg = arg
        kp, ki = gains[gname]
        ev = [
            {"t": 0.3, "do": "host", "line": "set kp %d" % kp},
            {"t": 0.35, "do": "host", "line": "set ki %d" % ki},
            {"t": 0.5, "do": "host", "line": "grasp %d 0 0" % tg},
        ]
        r = sb.run(_base(ps, seed, {"kind": "rigid"}, dur, ev), method)
        off = clock_offset_s(r)
        td, _ = detect_times(r, off)[0]
        ser = truth_series(r, 0)
        end = r["timing"]["virtual_s"] - 0.2
        est = [(rec["t_ms"] / 1000.0 + off, rec["fingers"][0]["fc_mN"] / 1000.0) for rec in tele_list(r)]
        tgn = tg / 1000.0
        res = {"plant_seed": ps, "seed": seed, "gains": gname, "target_n": tgn, "detect_s": td}
        if td is None:
            res["error"] = "no contact detected"
            return res
        res["rmse_true_from_contact_n"] = rmse(window(ser, td, end), tgn)
        res["rmse_est_from_contact_n"] = rmse(window(est, td, end), tgn)
        ht = [t for t in holding_times(r, off, 0) if t <= end]
        res["holding_s"] = len(ht) * 0.005
        res["rmse_true_hold_n"] = rmse_at(ser, ht, tgn)
        res["rmse_est_hold_n"] = rmse_at(est, ht, tgn)
        res["rmse_true_last3_n"] = rmse(window(ser, end - 3.0, end), tgn)
        res["settling_true_s"] = settling_s(ser, td, end, tgn, max(0.1, 0.05 * tgn))
        res["settling_est_s"] = settling_s(est, td, end, tgn, max(0.1, 0.05 * tgn))
        res["max_true_n"] = max(window(ser, td, end))
        return res

    with ThreadPoolExecutor(max_workers=sb.jobs) as ex:
        return list(ex.map(one, jobs))


def three_finger_steps(sb, jobs, t_change=10.0, dur=20.0, method=None, open_loop=True):
    """three_finger_step on every (plant_seed, seed) of jobs, ``sb.jobs`` at a time."""
    with ThreadPoolExecutor(max_workers=sb.jobs) as ex:
        return list(ex.map(lambda a: three_finger_step(sb, a[0], a[1], t_change, dur, method, open_loop), jobs))


def three_finger_step(sb, plant_seed, seed=31, t_change=10.0, dur=20.0, method=None, open_loop=True):
    """Thesis fig. 5.20: all fingers 0 -> 3 N (from contact) then 3 -> 2 N; then the same plant driven
    open loop: the duty steps straight to the duties the closed loop ended at (no ramp, no feedback)."""
    ev = [
        {"t": 0.5, "do": "host", "line": "grasp 3000 3000 3000"},
        {"t": t_change, "do": "host", "line": "target 2000 2000 2000"},
    ]
    r = sb.run(_base(plant_seed, seed, {"kind": "rigid"}, dur, ev), method)
    off = clock_offset_s(r)
    det = detect_times(r, off)
    end = r["timing"]["virtual_s"] - 0.2
    rows = []
    duties = []
    for i in range(3):
        ser = truth_series(r, i)
        est = [(rec["t_ms"] / 1000.0 + off, rec["fingers"][i]["fc_mN"] / 1000.0) for rec in tele_list(r)]
        td = det[i][0]
        u3 = [
            rec["fingers"][i]["duty_u16"]
            for rec in tele_list(r)
            if t_change - 1.0 <= rec["t_ms"] / 1000.0 + off < t_change
        ]
        u2 = [rec["fingers"][i]["duty_u16"] for rec in tele_list(r) if end - 1.0 <= rec["t_ms"] / 1000.0 + off]
        duties.append((int(sum(u3) / max(1, len(u3))), int(sum(u2) / max(1, len(u2)))))
        row = {"plant_seed": plant_seed, "seed": seed, "finger": i + 1, "detect_s": td}
        if td is not None:
            ref = [(t, 3.0 if t < t_change else 2.0) for t, _ in ser]
            vals = [(v - rv) for (t, v), (_, rv) in zip(ser, ref) if t >= td and t <= end]
            row["rmse_true_n"] = math.sqrt(sum(x * x for x in vals) / len(vals)) if vals else float("nan")
            vals = [v - (3.0 if t < t_change else 2.0) for t, v in est if td <= t <= end]
            row["rmse_est_n"] = math.sqrt(sum(x * x for x in vals) / len(vals)) if vals else float("nan")
            row["settle_up_s"] = settling_s(ser, td, t_change, 3.0, 0.15)
            row["settle_down_s"] = settling_s(ser, t_change, end, 2.0, 0.1)
            row["settle_up_est_s"] = settling_s(est, td, t_change, 3.0, 0.15)
            row["settle_down_est_s"] = settling_s(est, t_change, end, 2.0, 0.1)
            ht = [t for t in holding_times(r, off, i) if t_change <= t <= end]
            row["holding_s"] = len(ht) * 0.005
            row["rmse_true_hold_n"] = rmse_at(ser, ht, 2.0)
            row["rmse_true_last3_n"] = rmse(window(ser, end - 3.0, end), 2.0)
        rows.append(row)
    if not open_loop:
        return {
            "closed": rows,
            "open": [],
            "min_time": [],
            "t_change": t_change,
            "dur": dur,
            "plant_seed": plant_seed,
            "seed": seed,
        }
    # open loop on the same plant and seed (the plant's bound: the same for every method, run once)
    ev = []
    for i in range(3):
        ev.append({"t": 0.5, "do": "host", "line": "duty %d %d" % (i + 1, duties[i][0])})
        ev.append({"t": t_change, "do": "host", "line": "duty %d %d" % (i + 1, duties[i][1])})
    r2 = sb.run(_base(plant_seed, seed, {"kind": "rigid"}, dur, ev))
    end2 = r2["timing"]["virtual_s"] - 0.2
    ol = []
    for i in range(3):
        ser = truth_series(r2, i)
        f3 = window(ser, t_change - 0.5, t_change)
        f2 = window(ser, end2 - 0.5, end2)
        v3 = sum(f3) / len(f3) if f3 else float("nan")
        v2 = sum(f2) / len(f2) if f2 else float("nan")
        ol.append(
            {
                "plant_seed": plant_seed,
                "finger": i + 1,
                "duty_u16": duties[i],
                "final_n": (v3, v2),
                "settle_up_s": settling_s(ser, 0.5, t_change, v3, 0.15),
                "settle_down_s": settling_s(ser, t_change, end2, v2, 0.1),
            }
        )
    # minimum-time open loop (the physical bound): full duty (max closure, 90 %) until the true force
    # reaches 3 N, then straight to the holding duty; run A finds each finger's crossing time, run B switches
    # there. Settling is counted from the first touch (the closed loop's from its detection).
    full = 58982
    ev = [{"t": 0.5, "do": "host", "line": "duty %d %d" % (i + 1, full)} for i in range(3)]
    ra = sb.run(_base(plant_seed, seed, {"kind": "rigid"}, 8.0, ev))
    mt = []
    ev = []
    for i in range(3):
        ser = truth_series(ra, i)
        tc = next((t for t, v in ser if v > 0.0), None)
        t3 = next((t for t, v in ser if v >= 3.0), None)
        mt.append({"plant_seed": plant_seed, "finger": i + 1, "touch_s": tc, "reach_s": t3})
        ev.append({"t": 0.5, "do": "host", "line": "duty %d %d" % (i + 1, full)})
        if t3 is not None:
            ev.append({"t": t3, "do": "host", "line": "duty %d %d" % (i + 1, duties[i][0])})
    rb = sb.run(_base(plant_seed, seed, {"kind": "rigid"}, 12.0, ev))
    endb = rb["timing"]["virtual_s"] - 0.2
    for i in range(3):
        m = mt[i]
        ser = truth_series(rb, i)
        fin = window(ser, endb - 1.0, endb)
        vf = sum(fin) / len(fin) if fin else float("nan")
        m["final_n"] = vf
        m["rise_s"] = (m["reach_s"] - m["touch_s"]) if (m["reach_s"] is not None and m["touch_s"] is not None) else None
        m["settle_s"] = settling_s(ser, m["touch_s"], endb, vf, 0.15) if m["touch_s"] is not None else float("nan")
    return {
        "closed": rows,
        "open": ol,
        "min_time": mt,
        "t_change": t_change,
        "dur": dur,
        "plant_seed": plant_seed,
        "seed": seed,
    }


def grasp_trials(sb, cups, levels, attempts, plant_seeds, seeds=None, method=None):
    """Thesis tables 5.1/5.2: grasp, lift 30 cm, rotate +90 then -90 degrees; dropped/deformed counts.
    Seeds vary per attempt (object instance, noise: ``seeds[k]`` for the k-th attempt overall, default a
    fixed formula) and the hand cycles over ``plant_seeds``."""
    jobs = []
    for cup in cups:
        for li in levels:
            for a in range(attempts):
                k = len(jobs)
                jobs.append((cup, li, a, seeds[k] if seeds else 1000 + 97 * li + a))

    def one(arg):
        cup, li, a, seed = arg
        f = THESIS_LEVELS[li]
        ps = plant_seeds[a % len(plant_seeds)]
        ev = lift_rotate_events({"do": "host", "line": "grasp %d %d %d" % f})
        r = sb.run(
            {
                "plant_seed": ps,
                "seed": seed,
                "object": {"kind": cup},
                "duration_s": 14.0,
                "events": ev,
                "final_status": False,
            },
            method,
        )
        return {
            "cup": cup,
            "level": li,
            "attempt": a,
            "plant_seed": ps,
            "seed": seed,
            "outcome": r["outcome"],
            "dropped": r["object"]["dropped"],
            "deformed": r["object"]["deformed"],
            "max_true_force_n": r["max_true_force_n"],
            "faults": [e.get("code") for e in r["faults"]],
        }

    with ThreadPoolExecutor(max_workers=sb.jobs) as ex:
        return list(ex.map(one, jobs))


def to_json(obj):
    return json.loads(json.dumps(obj, default=str))
