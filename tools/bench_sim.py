"""Quality benchmarks on the simulated hand, with the thesis's protocols (chapter 5), for tools/bench.py.

Every run is a headless scenario (softhand.sim.scenario.run_scenario): the unmodified firmware (.mpy, as
deployed) on the MicroPython VM with the simulator's plant, in virtual time. The board's own view comes
from its telemetry (200 Hz, every control step; t_ms is the firmware's clock); the TRUE forces come from
the world's truth log (``record_truth``, every ``TRUTH_MS``). The two clocks are aligned on the first
non-zero valve duty, which both logs contain (error below one truth period).

Calibrations are made as a user would (scenario.auto_calibration: a free-space sweep of that very hand,
fitted by softhand.calibrate), once per plant seed, and passed inline to every scenario of that hand.
Nothing here changes the plant: objects use the simulator's defaults except where a protocol says where
the object sits (e.g. contact angle for "several finger configurations").
"""
import json
import math
import shutil
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from softhand.sim import scenario as S

TRUTH_MS = 2
HEAP = "512k"          # the VM heap for quality runs (plant + world + firmware; the 128 KB budget is
                       # measured on its own in the memory section)
THESIS_LEVELS = ((2000, 2000, 4000), (1500, 1500, 3000), (1000, 1000, 2000), (750, 750, 1500),
                 (500, 500, 1000), (250, 250, 500))
# thesis tables 5.1 / 5.2: (dropped, deformed) out of 10 per level, same order as THESIS_LEVELS
THESIS_TABLE = {
    "plastic_cup": ((0, 10), (0, 10), (0, 9), (0, 4), (0, 1), (6, 0)),
    "paper_cup": ((0, 10), (0, 8), (0, 2), (3, 1), (8, 0), (10, 0)),
}
BEST_LEVEL = {"plastic_cup": 4, "paper_cup": 2}     # the thesis's green columns (index in THESIS_LEVELS)
GAINS = {"Kp 20 Ki 3": (13107, 1966), "Kp 10 Ki 1.5": (6554, 983)}   # duty_u16 per N, per N s


class SimBench:
    """Calibrations per plant seed + a template flash; ``run(sc)`` runs one scenario on a copy of it."""

    def __init__(self, workdir, heapsize=HEAP, timeout_s=600):
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.heap = heapsize
        self.timeout = timeout_s
        self.flash_tpl = S.build_flash(self.dir / "flash_tpl", mpy=True)
        self.cals = {}
        self.cal_info = {}
        self.lock = threading.Lock()
        self.n = 0

    def calibrate(self, plant_seed):
        with self.lock:
            if plant_seed in self.cals:
                return self.cals[plant_seed]
        # a sweep can fail (e.g. a fault latched mid-sweep): a user would repeat it; so do we, with new
        # noise, and the report lists the failed attempts
        failed = []
        obj = info = None
        for s in (7, 8, 9, 10):
            sc = S.load_scenario({"plant_seed": plant_seed, "seed": s})
            try:
                obj, info = S.auto_calibration(sc, self.dir / ("cal%d" % plant_seed), heapsize=self.heap,
                                               timeout_s=self.timeout)
                break
            except Exception as e:           # ScenarioError, CalibrateError
                failed.append("sweep seed %d: %s" % (s, str(e)[:200]))
        if obj is None:
            raise RuntimeError("plant %d could not be calibrated: %s" % (plant_seed, "; ".join(failed)))
        info = dict(info, failed_attempts=failed)
        with self.lock:
            self.cals[plant_seed] = obj
            self.cal_info[plant_seed] = info
        return obj

    def sweep_csv(self, plant_seed):
        return self.dir / ("cal%d" % plant_seed) / "sweep.csv"

    def run(self, sc):
        sc = dict(sc)
        sc["calibration"] = self.calibrate(sc["plant_seed"])
        with self.lock:
            self.n += 1
            k = self.n
        flash = self.dir / ("run%04d" % k) / "flash"
        shutil.copytree(self.flash_tpl, flash)
        try:
            r = S.run_scenario(sc, flash_dir=flash, heapsize=self.heap, timeout_s=self.timeout,
                               workdir=self.dir / ("run%04d" % k) / "tmp")
        finally:
            shutil.rmtree(self.dir / ("run%04d" % k), ignore_errors=True)
        if r.get("error"):
            raise RuntimeError("scenario failed: %s %s" % (r["error"], " | ".join(r.get("console", [])[-4:])))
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


SMOOTH_S = 0.1      # settling is judged on a 100 ms moving average: the FSR's 0.15 N noise (thesis 5.1.3)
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
    return {"plant_seed": plant_seed, "seed": seed, "object": obj, "duration_s": duration_s,
            "events": ev + events, "record_truth": tele, "record_telemetry": tele, "truth_period_ms": TRUTH_MS,
            "final_status": False}


# ------------------------------------------------------------------------------------------ protocols
def contact_detection(sb, seeds, dur=16.0):
    """Thesis 5.5: ramp +2 %/200 ms from 0 onto a rigid object (the simulator's can, touched at ~40 % duty)."""
    rows = []

    def one(ps, s):
        r = sb.run(_base(ps, s, {"kind": "rigid"}, dur, [{"t": 0.5, "do": "host", "line": "grasp 1000 1000 2000"}]))
        off = clock_offset_s(r)
        det = detect_times(r, off)
        out = []
        for i in range(3):
            ser = truth_series(r, i)
            tc = next((t for t, v in ser if v > 0.0), None)
            td, rec = det[i]
            out.append({"plant_seed": ps, "seed": s, "finger": i + 1,
                        "touch_s": tc, "detect_s": td,
                        "delay_ms": (td - tc) * 1000.0 if (tc is not None and td is not None) else None,
                        "true_force_at_detect_n": truth_at(ser, td) if td is not None else None,
                        "est_fc_at_detect_n": rec["fingers"][i]["fc_mN"] / 1000.0 if rec else None,
                        "duty_pct_at_detect": rec["fingers"][i]["duty_u16"] * 100.0 / 65535 if rec else None})
        return out
    with ThreadPoolExecutor(max_workers=2) as ex:
        for res in ex.map(lambda a: one(*a), seeds):
            rows.extend(res)
    return rows


def free_space(sb, chunks, attempts_per_chunk, period=12.5):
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
        r = sb.run(_base(ps, s, {"kind": "none"}, 0.5 + attempts_per_chunk * period, ev, tele=False))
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
        return {"plant_seed": ps, "seed": s, "attempts": accepted, "scheduled": attempts_per_chunk, "false": false,
                "no_object": noobj, "refused": len(refused), "refused_why": sorted(set(refused))[:3],
                "faults": faults, "virtual_s": r["timing"]["virtual_s"]}
    with ThreadPoolExecutor(max_workers=2) as ex:
        return list(ex.map(one, chunks))


def estimation_error(sb, plant_seed, angles_deg, targets_mN, hold_s=6.0):
    """Board F_c vs true force while holding a rigid object placed at several contact angles."""
    jobs = [(a, t) for a in angles_deg for t in targets_mN]

    def one(arg):
        ang, tg = arg
        r = sb.run(_base(plant_seed, 11 + int(ang), {"kind": "rigid", "contact_deg": ang}, 1.0 + 12.0 + hold_s,
                         [{"t": 0.5, "do": "host", "line": "grasp %d %d %d" % (tg, tg, tg)}]))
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
            out.append({"angle_deg": ang, "target_n": tg / 1000.0, "finger": i + 1,
                        "mean_true_n": sum(tw) / len(tw) if tw else float("nan"),
                        "mean_err_n": sum(errs) / len(errs) if errs else float("nan"),
                        "rms_err_n": rmse(errs, 0.0) if errs else float("nan"),
                        "max_abs_err_n": max(abs(e) for e in errs) if errs else float("nan"),
                        "angle_at_hold_deg": r["final_angle_deg"][i]})
        return out
    rows = []
    with ThreadPoolExecutor(max_workers=2) as ex:
        for res in ex.map(one, jobs):
            rows.extend(res)
    return rows


def one_finger(sb, plant_seed, targets_mN=(2500, 4000), gains=GAINS, dur=20.0):
    """Thesis 5.7 gain experiment: finger 1 alone against the can, 2.5 N and 4 N, both gain sets."""
    jobs = [(g, t) for g in gains for t in targets_mN]

    def one(arg):
        gname, tg = arg
        kp, ki = gains[gname]
        ev = [{"t": 0.3, "do": "host", "line": "set kp %d" % kp}, {"t": 0.35, "do": "host", "line": "set ki %d" % ki},
              {"t": 0.5, "do": "host", "line": "grasp %d 0 0" % tg}]
        r = sb.run(_base(plant_seed, 21, {"kind": "rigid"}, dur, ev))
        off = clock_offset_s(r)
        td, _ = detect_times(r, off)[0]
        ser = truth_series(r, 0)
        end = r["timing"]["virtual_s"] - 0.2
        est = [(rec["t_ms"] / 1000.0 + off, rec["fingers"][0]["fc_mN"] / 1000.0) for rec in tele_list(r)]
        tgn = tg / 1000.0
        res = {"gains": gname, "target_n": tgn, "detect_s": td}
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
    with ThreadPoolExecutor(max_workers=2) as ex:
        return list(ex.map(one, jobs))


def three_finger_step(sb, plant_seed, t_change=10.0, dur=20.0):
    """Thesis fig. 5.20: all fingers 0 -> 3 N (from contact) then 3 -> 2 N; then the same plant driven
    open loop: the duty steps straight to the duties the closed loop ended at (no ramp, no feedback)."""
    ev = [{"t": 0.5, "do": "host", "line": "grasp 3000 3000 3000"},
          {"t": t_change, "do": "host", "line": "target 2000 2000 2000"}]
    r = sb.run(_base(plant_seed, 31, {"kind": "rigid"}, dur, ev))
    off = clock_offset_s(r)
    det = detect_times(r, off)
    end = r["timing"]["virtual_s"] - 0.2
    rows = []
    duties = []
    for i in range(3):
        ser = truth_series(r, i)
        est = [(rec["t_ms"] / 1000.0 + off, rec["fingers"][i]["fc_mN"] / 1000.0) for rec in tele_list(r)]
        td = det[i][0]
        u3 = [rec["fingers"][i]["duty_u16"] for rec in tele_list(r)
              if t_change - 1.0 <= rec["t_ms"] / 1000.0 + off < t_change]
        u2 = [rec["fingers"][i]["duty_u16"] for rec in tele_list(r) if end - 1.0 <= rec["t_ms"] / 1000.0 + off]
        duties.append((int(sum(u3) / max(1, len(u3))), int(sum(u2) / max(1, len(u2)))))
        row = {"finger": i + 1, "detect_s": td}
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
    # open loop on the same plant and seed
    ev = []
    for i in range(3):
        ev.append({"t": 0.5, "do": "host", "line": "duty %d %d" % (i + 1, duties[i][0])})
        ev.append({"t": t_change, "do": "host", "line": "duty %d %d" % (i + 1, duties[i][1])})
    r2 = sb.run(_base(plant_seed, 31, {"kind": "rigid"}, dur, ev))
    end2 = r2["timing"]["virtual_s"] - 0.2
    ol = []
    for i in range(3):
        ser = truth_series(r2, i)
        f3 = window(ser, t_change - 0.5, t_change)
        f2 = window(ser, end2 - 0.5, end2)
        v3 = sum(f3) / len(f3) if f3 else float("nan")
        v2 = sum(f2) / len(f2) if f2 else float("nan")
        ol.append({"finger": i + 1, "duty_u16": duties[i], "final_n": (v3, v2),
                   "settle_up_s": settling_s(ser, 0.5, t_change, v3, 0.15),
                   "settle_down_s": settling_s(ser, t_change, end2, v2, 0.1)})
    # minimum-time open loop (the physical bound): full duty (max closure, 90 %) until the true force
    # reaches 3 N, then straight to the holding duty; run A finds each finger's crossing time, run B switches
    # there. Settling is counted from the first touch (the closed loop's from its detection).
    full = 58982
    ev = [{"t": 0.5, "do": "host", "line": "duty %d %d" % (i + 1, full)} for i in range(3)]
    ra = sb.run(_base(plant_seed, 31, {"kind": "rigid"}, 8.0, ev))
    mt = []
    ev = []
    for i in range(3):
        ser = truth_series(ra, i)
        tc = next((t for t, v in ser if v > 0.0), None)
        t3 = next((t for t, v in ser if v >= 3.0), None)
        mt.append({"finger": i + 1, "touch_s": tc, "reach_s": t3})
        ev.append({"t": 0.5, "do": "host", "line": "duty %d %d" % (i + 1, full)})
        if t3 is not None:
            ev.append({"t": t3, "do": "host", "line": "duty %d %d" % (i + 1, duties[i][0])})
    rb = sb.run(_base(plant_seed, 31, {"kind": "rigid"}, 12.0, ev))
    endb = rb["timing"]["virtual_s"] - 0.2
    for i in range(3):
        m = mt[i]
        ser = truth_series(rb, i)
        fin = window(ser, endb - 1.0, endb)
        vf = sum(fin) / len(fin) if fin else float("nan")
        m["final_n"] = vf
        m["rise_s"] = (m["reach_s"] - m["touch_s"]) if (m["reach_s"] is not None and m["touch_s"] is not None) else None
        m["settle_s"] = settling_s(ser, m["touch_s"], endb, vf, 0.15) if m["touch_s"] is not None else float("nan")
    return {"closed": rows, "open": ol, "min_time": mt, "t_change": t_change, "dur": dur}


def grasp_trials(sb, cups, levels, attempts, plant_seeds):
    """Thesis tables 5.1/5.2: grasp, lift 30 cm, rotate +90 then -90 degrees; dropped/deformed counts.
    Seeds vary per attempt (object instance, noise) and the hand cycles over ``plant_seeds``."""
    jobs = []
    for cup in cups:
        for li in levels:
            for a in range(attempts):
                jobs.append((cup, li, a))

    def one(arg):
        cup, li, a = arg
        f = THESIS_LEVELS[li]
        ps = plant_seeds[a % len(plant_seeds)]
        ev = [{"t": 0.5, "do": "host", "line": "grasp %d %d %d" % f},
              {"t": 6.0, "do": "lift", "height_m": 0.3},
              {"t": 8.0, "do": "rotate", "deg": 90},
              {"t": 10.0, "do": "rotate", "deg": -90},
              {"t": 12.0, "do": "rotate", "deg": 0}]
        r = sb.run({"plant_seed": ps, "seed": 1000 + 97 * li + a, "object": {"kind": cup}, "duration_s": 14.0,
                    "events": ev, "final_status": False})
        return {"cup": cup, "level": li, "attempt": a, "outcome": r["outcome"],
                "dropped": r["object"]["dropped"], "deformed": r["object"]["deformed"],
                "max_true_force_n": r["max_true_force_n"], "faults": [e.get("code") for e in r["faults"]]}
    with ThreadPoolExecutor(max_workers=2) as ex:
        return list(ex.map(one, jobs))


def to_json(obj):
    return json.loads(json.dumps(obj, default=str))
