# SPDX-License-Identifier: MIT
"""Force-control figures of issue 15 on many hands, without the whole `make bench`: the bench's own 5d / 5e
protocols (tools/bench_sim.py: same scenarios, same seed plan, workflow-calibrated hands) and the plastic
cup at 0.5/0.5/1 N, for several firmware methods side by side, judged against the issue's targets.

    .venv/bin/python tools/bench_ctl.py --hands 8 --methods thesis,new,ff --out /tmp/ctl.md --json /tmp/ctl.json

Targets (true force): 0 -> 3 -> 2 N step, every finger within the band (bench 5e: 100 ms mean within 0.15 N
of 3 N / 0.1 N of 2 N) within 300 ms and within 1.5x the hand's minimum-time open-loop bound; RMSE while
HOLDING at 2 N (5e) and 4 N (5d, Kp 10 Ki 1.5 run) <= 0.1 N; overshoot of a 0.5 N cup target <= 0.1 N.
Progress goes to stderr; the report (markdown) to --out or stdout.
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_sim as B  # noqa: E402


def _ok(v):
    return v is not None and not (isinstance(v, float) and math.isnan(v))


def _f(v, d=2):
    return "never" if not _ok(v) else ("%.*f" % (d, v))


def _stats(vals, d=2):
    """'mean / worst (n never)' of a list where None / nan = never."""
    good = [v for v in vals if _ok(v)]
    nev = len(vals) - len(good)
    if not good:
        return "never (%d of %d)" % (nev, len(vals))
    s = "%.*f / %.*f" % (d, sum(good) / len(good), d, max(good))
    return s + (" (%d of %d never)" % (nev, len(vals)) if nev else "")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hands", type=int, default=8, help="plant seeds 1..N (default 8)")
    ap.add_argument("--methods", default="thesis,new,ff", help="bench_sim.METHODS names or KEY=INT[+KEY=INT]")
    ap.add_argument("--seed", type=int, default=1, help="master seed (default 1, as make bench)")
    ap.add_argument("--cal-speed", type=float, default=2.0, help="virtual-board speed of the calibration")
    ap.add_argument("--workdir", default="/tmp/softhand_bench_ctl")
    ap.add_argument("--no-cup", action="store_true", help="skip the 0.5 N plastic-cup overshoot runs")
    ap.add_argument(
        "--reuse-calibration",
        action="store_true",
        help="use WORKDIR/calN/calib.json of an earlier run (the same hands' workflow output) instead of calibrating",
    )
    ap.add_argument("--out")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    try:
        methods = B.parse_methods(a.methods)
    except ValueError as e:
        ap.error(str(e))
    hands = list(range(1, a.hands + 1))
    t0 = time.time()
    sb = B.SimBench(a.workdir, cal_speed=a.cal_speed, master_seed=a.seed, cal_jobs=2)
    reused = []
    if a.reuse_calibration:
        for ps in hands:
            f = sb.cal_dir(ps) / "calib.json"
            if f.is_file():
                sb.cals[ps] = json.loads(f.read_text())
                reused.append(ps)
    print("calibrating %d hands (the user's workflow) ..." % (len(hands) - len(reused)), file=sys.stderr, flush=True)
    sb.calibrate_all([ps for ps in hands if ps not in reused])
    plan = sb.plan
    jobs = list(zip(hands, plan.draw("step", len(hands))))
    ojobs = [(ps, s, "Kp 10 Ki 1.5", 4000) for ps, s in zip(hands, plan.draw("one_finger", len(hands)))]
    res = {"hands": hands, "seed": a.seed, "methods": {}}
    bound = None
    rows = []
    verdicts = []
    for k, (m, sets) in enumerate(methods):
        print("%s: 5e step ..." % m, file=sys.stderr, flush=True)
        st = B.three_finger_steps(sb, jobs, method=sets, open_loop=(bound is None))
        if bound is None:
            bound = {(o["plant_seed"], o["finger"]): o.get("settle_s") for s in st for o in s["min_time"]}
        closed = [r for s in st for r in s["closed"]]
        print("%s: 5d one finger 4 N ..." % m, file=sys.stderr, flush=True)
        of = B.one_finger(sb, ojobs, method=sets)
        cup = []
        if not a.no_cup:
            print("%s: plastic cup 0.5/0.5/1 N ..." % m, file=sys.stderr, flush=True)
            cup = B.grasp_trials(
                sb, ["plastic_cup"], [4], len(hands), hands, seeds=plan.draw("grasps", len(hands)), method=sets
            )
        res["methods"][m] = {"sets": sets, "step": st, "one_finger": of, "cup": cup}
        ups = [r.get("settle_up_s") for r in closed]
        downs = [r.get("settle_down_s") for r in closed]
        within = sum(1 for v in ups + downs if _ok(v) and v <= 0.3)
        ratio = []
        for r in closed:
            b = bound.get((r["plant_seed"], r["finger"]))
            for v in (r.get("settle_up_s"), r.get("settle_down_s")):
                ratio.append(v / b if _ok(v) and _ok(b) and b > 0 else None)
        h2 = [r.get("rmse_true_hold_n") for r in closed]
        h4 = [r.get("rmse_true_hold_n") for r in of]
        over = []
        for g in cup:
            for i, tg in enumerate((0.5, 0.5, 1.0)):
                over.append(g["max_true_force_n"][i] - tg)
        intact = sum(1 for g in cup if not (g["dropped"] or g["deformed"]))
        rows.append(
            (
                m,
                _stats(ups),
                _stats(downs),
                "%d of %d" % (within, len(ups) + len(downs)),
                _stats(ratio),
                _stats(h2, 3),
                _stats(h4, 3),
                ("%.3f" % max(over)) if over else "n/a",
                ("%d/%d" % (intact, len(cup))) if cup else "n/a",
            )
        )
        worst_set = max([v if _ok(v) else float("inf") for v in ups + downs])
        verdicts.append(
            "- %s: settling worst %s s (target 0.3 s): %s; worst hold RMSE %s N (target 0.1 N): %s%s"
            % (
                m,
                _f(worst_set if worst_set != float("inf") else None),
                "met" if worst_set <= 0.3 else "MISSED",
                _f(max([v for v in h2 + h4 if _ok(v)] or [float("nan")]), 3),
                "met" if all(_ok(v) and v <= 0.1 for v in h2 + h4) else "MISSED",
                (
                    "; worst 0.5 N cup overshoot %.3f N (target 0.1 N): %s"
                    % (max(over), "met" if max(over) <= 0.1 else "MISSED")
                )
                if over
                else "",
            )
        )
        print("%s done (%.0f s so far)" % (m, time.time() - t0), file=sys.stderr, flush=True)
    bvals = [v for v in bound.values() if _ok(v)]
    out = [
        "## Force control (issue 15): bench 5d / 5e protocols on %d workflow-calibrated hands, master seed %d\n"
        % (len(hands), a.seed),
        "Settling: the 100 ms moving average of the TRUE force within 0.15 N of 3 N (from detection) / 0.1 N of 2 N "
        "(from the change); 'mean / worst', 'never' = not within the band before the phase ended. Bound: the hand's "
        "minimum-time open-loop settling (full duty until 3 N, then the holding duty; bench 5e), mean %.2f s, "
        "worst %.2f s over %d fingers.\n" % (sum(bvals) / len(bvals), max(bvals), len(bvals))
        if bvals
        else "",
        "| method | 0 -> 3 N settling (s) | 3 -> 2 N settling (s) | settlings within 0.3 s | settling / min-time "
        "bound | RMSE while HOLDING 2 N (N) | RMSE while HOLDING 4 N, one finger (N) | worst overshoot, plastic "
        "cup 0.5/0.5/1 N (N) | cup held intact |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    out += ["", "Targets:"] + verdicts
    if reused:
        out.append("\nCalibrations of hands %s reused from %s (--reuse-calibration)." % (reused, a.workdir))
    out.append("\n%d scenarios in %.0f s (calibration included)." % (sb.n, time.time() - t0))
    text = "\n".join(out) + "\n"
    if a.out:
        Path(a.out).write_text(text)
    else:
        sys.stdout.write(text)
    if a.json:
        Path(a.json).write_text(json.dumps(B.to_json(res), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
