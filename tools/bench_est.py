# SPDX-License-Identifier: MIT
"""Contact-force rows only (5a detection, 5b free-space false detections, 5c estimation error), per method.

The same protocols as tools/bench.py's section "sim" (tools/bench_sim.py), on workflow-calibrated hands, without
5d-5f: a quick look at the estimator and detector (issue 14) while tools/bench.py stays the reference.

Usage: python tools/bench_est.py [--hands 3] [--methods thesis,new,fused] [--free 34] [--seed 1] [--json out.json]

A method may end in "@-FIELD[-FIELD...]": its runs get the hands' calibrations without those fields of every
finger's "est" block (e.g. "new@-rise_mN": det 1 without the rise detector), so one run compares a part of the
calibration on and off on the same calibrated hands.
"""

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_sim as B  # noqa: E402


def _stats(rows, key):
    v = [r[key] for r in rows if r.get(key) is not None and not (isinstance(r[key], float) and math.isnan(r[key]))]
    if not v:
        return None, None, None
    w = max(rows, key=lambda r: abs(r[key]) if r.get(key) is not None else -1)
    return sum(v) / len(v), w[key], "hand %s seed %s finger %s" % (w["plant_seed"], w["seed"], w["finger"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hands", type=int, default=3)
    ap.add_argument("--methods", default="thesis,new,fused")
    ap.add_argument("--free", type=int, default=None, help="free-space approaches per hand (default: 100 in all)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", default="5a,5b,5c")
    ap.add_argument("--cal-speed", type=float, default=1.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    drops = {}
    specs = []
    for spec in [t.strip() for t in args.methods.split(",") if t.strip()]:
        name, _, drop = spec.partition("@")
        specs.append(name)
        drops[spec] = [f for f in drop.split("-") if f]
    methods = [(spec, sets) for spec, (_, sets) in zip(drops, B.parse_methods(",".join(specs)))]
    only = args.only.split(",")
    seeds = list(range(1, args.hands + 1))
    work = tempfile.mkdtemp(prefix="softhand-bench-est-")
    sb = B.SimBench(work, cal_speed=args.cal_speed, master_seed=args.seed, cal_jobs=2)
    t0 = time.monotonic()
    sb.calibrate_all(seeds)
    print("calibrated %d hands in %.0f s" % (len(seeds), time.monotonic() - t0), flush=True)
    for ps in seeds:
        print(
            "  hand %d FSR gain errors %%: %s"
            % (ps, ", ".join("%.1f" % g["calibrated_err_pct"] for g in sb.cal_info[ps]["fsr_gain"]))
        )
    plan = sb.plan
    res = {}
    for m, sets in methods:
        res[m] = {}
        fields = drops[m]

        def adapt(cal, fields=fields):
            from softhand_shared import calib as calibmod

            body = json.loads(json.dumps(cal))
            body.pop("checksum", None)
            for f in body["fingers"]:
                for k in fields:
                    f.get("est", {}).pop(k, None)
            return calibmod.seal(body), "without est %s" % ", ".join(fields)

        sb.cal_adapt = adapt if fields else None
        sb._fw_cals = {}
        if "5a" in only:
            cd = B.contact_detection(sb, list(zip(seeds, plan.draw("contact", len(seeds)))), method=sets)
            res[m]["contact"] = cd
            mean, worst, where = _stats(cd, "delay_ms")
            miss = sum(1 for r in cd if r["delay_ms"] is None)
            print(
                "5a %-8s detection delay mean %s ms, worst %s ms (%s), never detected %d of %d"
                % (
                    m,
                    "%.0f" % mean if mean is not None else "-",
                    "%.0f" % worst if worst is not None else "-",
                    where,
                    miss,
                    len(cd),
                ),
                flush=True,
            )
        if "5b" in only:
            per = args.free or -(-100 // len(seeds))
            fs = B.free_space(sb, list(zip(seeds, plan.draw("free", len(seeds)))), per, method=sets)
            res[m]["free"] = fs
            print(
                "5b %-8s false detections %d in %d approaches (per hand %s)"
                % (
                    m,
                    sum(sum(c["false"]) for c in fs),
                    sum(c["attempts"] for c in fs),
                    ", ".join("%d:%s" % (c["plant_seed"], c["false"]) for c in fs),
                ),
                flush=True,
            )
        if "5c" in only:
            angles, targets = (35.0, 55.0, 75.0), (2000, 4000)
            combos = [
                (ps, angles[(k * len(targets) + j) % len(angles)], t)
                for k, ps in enumerate(seeds)
                for j, t in enumerate(targets)
            ]
            jobs = [(ps, s, a, t) for (ps, a, t), s in zip(combos, plan.draw("estimation", len(combos)))]
            ee = B.estimation_error(sb, jobs, hold_s=6.0, method=sets)
            res[m]["estimation"] = ee
            for t in targets:
                sub = [r for r in ee if r["target_n"] == t / 1000.0]
                mm, mw, mwh = _stats(sub, "mean_err_n")
                rm, rw, rwh = _stats(sub, "rms_err_n")
                print(
                    "5c %-8s %.0f N: mean err mean %+.3f worst %+.3f N (%s); RMS mean %.3f worst %.3f N (%s)"
                    % (m, t / 1000.0, mm, mw, mwh, rm, rw, rwh),
                    flush=True,
                )
            for r in ee:
                print(
                    "   %s hand %d %2.0f deg %.0f N f%d: mean err %+.3f rms %.3f"
                    % (m, r["plant_seed"], r["angle_deg"], r["target_n"], r["finger"], r["mean_err_n"], r["rms_err_n"])
                )
    print("total %.0f s" % (time.monotonic() - t0))
    if args.json:
        Path(args.json).write_text(
            json.dumps({"methods": methods, "hands": seeds, "seed": args.seed, "results": res}, default=str, indent=1)
        )


if __name__ == "__main__":
    main()
