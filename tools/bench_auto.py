# SPDX-License-Identifier: MIT
"""Issue 16 for tools/bench.py: the `auto` grasp table and the classifier's confusion table (section "auto").

Every attempt is one short button press on a hand calibrated by the user's workflow (the calibration names
`auto` as the button's preset), then the thesis 5.8 protocol: lift 30 cm at 6 s, rotate +90 deg at 8 s,
-90 deg at 10 s, back at 12 s. Objects: the simulator's rigid can, woolly hat ("soft"), plastic cup, paper
cup, egg, and empty air (no object: the approach must end NO_OBJECT, class "none"). Per attempt: the class
and targets from the board's EV object line, the world's outcome (held / dropped / deformed), the true
forces. The crush-guard check: no grasp may end (final true force, any finger) above its class's guard (the
F3 target the classifier chose, softhand_fw.classify.class_f3) by more than the FSR's noise (10 %), nor
above the hand's force ceiling. The confusion table is over the same grasps (every attempt of the five
object kinds), so it costs nothing extra. One extra row per hand, the can lifted but not rotated, shows what
the rotation does to it. Reuses the bench's calibrated hands (SimBench) and runs --jobs scenarios at once.
"""

import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from softhand_sim.scenario import lift_rotate_events

KINDS = (
    ("rigid", "rigid can"),
    ("soft", "woolly hat"),
    ("plastic_cup", "plastic cup"),
    ("paper_cup", "paper cup"),
    ("egg", "egg"),
    ("none", "empty air"),
)
WANT = {
    "rigid": "rigid",
    "egg": "rigid",
    "soft": "soft",
    "plastic_cup": "crushable",
    "paper_cup": "crushable",
    "none": "none",
}
CLASSES = ("rigid", "soft", "crushable", "unknown", "none", "no event")
NEED = {"rigid": 10, "soft": 10, "plastic_cup": 10, "egg": 10, "paper_cup": 9, "none": 10}  # of 10 (issue 16)
GUARD_TOL = 1.10
CEILING_N = 5.0


# The "what if" row: the can with the hand's guard raised to 10 N and a fixed F3 of 8.5 N, above what the
# plant says a rotated can needs (section 6b): can the simulated hand make it at all?
RAISED_CEILING_MN = 10000
RAISED_F3_MN = 8500


def protocol(rotate=True, start=None):
    return lift_rotate_events(start or {"do": "press_button", "hold_s": 0.15, "bounce": True}, rotate)


def auto_grasps(sb, jobs, workers=2):
    """jobs: [(kind, plant_seed, seed, rotate[, "raised"]), ...] -> one result row per job. "raised": the
    guard raised to RAISED_CEILING_MN and `grasp` with F3 = RAISED_F3_MN instead of the button."""

    def one(arg):
        kind, ps, seed, rot = arg[:4]
        variant = arg[4] if len(arg) > 4 else ""
        start = method = None
        if variant == "raised":
            f1 = RAISED_F3_MN // 2
            start = {"do": "host", "line": "grasp %d %d %d" % (f1, f1, 2 * f1)}
            method = [("ceiling", RAISED_CEILING_MN)]
        r = sb.run(
            {
                "plant_seed": ps,
                "seed": seed,
                "object": {"kind": kind},
                "duration_s": 14.0,
                "events": protocol(rot, start),
                "final_status": True,
            },
            method,
        )
        ev = [e for e in r["events"] if isinstance(e, dict) and e.get("ev") == "object"]
        st = (r.get("board") or {}).get("final_status") or {}
        cls = ev[0]["class"] if ev else "no event"
        tg = ev[0]["targets"] if ev else st.get("targets")
        guard = (max(tg) / 1000.0) if (ev and tg and max(tg) > 0) else CEILING_N
        fin = r["final_true_force_n"]
        return {
            "kind": kind,
            "plant_seed": ps,
            "seed": seed,
            "rotate": rot,
            "variant": variant,
            "class": cls,
            "events": len(ev),
            "targets": tg,
            "slope_cdeg_per_N": ev[0]["slope_cdeg_per_N"] if ev else None,
            "contact_cdeg": ev[0]["contact_cdeg"] if ev else None,
            "outcome": r["outcome"],
            "dropped": r["object"]["dropped"],
            "deformed": r["object"]["deformed"],
            "max_true_force_n": r["max_true_force_n"],
            "final_true_force_n": fin,
            "guard_n": guard,
            "above_guard": max(fin) > guard * GUARD_TOL or max(fin) > CEILING_N,
            "faults": [e.get("code") for e in r["faults"]],
            "plant_events": r.get("plant_events", []),
        }

    with ThreadPoolExecutor(max_workers=max(1, workers)) as ex:
        return list(ex.map(one, jobs))


# F3 levels tried (N); those above 4.5 (90 % of the guard) show what a rotated can would need
BOUND_LEVELS_N = (0.6, 0.7, 0.8, 0.9, 1.0, 1.2, 1.4, 1.6, 1.7, 1.8, 1.9, 2.0, 2.2, 2.5, 3.0, 4.0, 4.5, 6.0, 8.5, 9.0)
BOUND_INSTANCES = 1000


def _plant_modules():
    vm = str(Path(__file__).resolve().parents[1] / "host" / "softhand_sim" / "vm")
    if vm not in sys.path:
        sys.path.insert(0, vm)
    import simvm_params
    import simvm_plant

    return simvm_params, simvm_plant


def protocol_kinematics(rotate=True, step_s=0.005):
    """The protocol's hand motion (protocol(): lift 30 cm at 6 s, rotate +90 / -90 / 0 deg at 8 / 10 / 12 s)
    sampled every ``step_s`` with the simulator's own min-jerk moves (simvm_plant.Move): numpy arrays
    (A, B) so that the load on an object of mass m and lever L is m * (A + L * B), the term-by-term
    copy of simvm_plant.Plant._object's ``demand`` (gravity + lift acceleration along and across the grip,
    the rotation's angular acceleration at the lever and its centripetal term)."""
    import math

    import numpy as np

    Pm, plant = _plant_modules()
    z = plant.Move(0.0)
    rot = plant.Move(0.0)
    ev = [(6.0, z, 0.3, Pm.LIFT_DEFAULT_S)]
    if rotate:
        ev += [
            (8.0, rot, 90.0, Pm.ROTATE_DEFAULT_S),
            (10.0, rot, -90.0, Pm.ROTATE_DEFAULT_S),
            (12.0, rot, 0.0, Pm.ROTATE_DEFAULT_S),
        ]
    A, B = [], []
    R = Pm.GRIP_RADIUS_M
    t = 6.0
    k = 0
    while t < 14.0:
        while k < len(ev) and ev[k][0] <= t:
            ev[k][1].start(ev[k][0], ev[k][2], ev[k][3])
            k += 1
        az = z.vel_acc(t)[1]
        phi = math.radians(rot.value(t))
        w, al = rot.vel_acc(t)
        w, al = math.radians(w), math.radians(al)
        ge = Pm.G + az
        A.append(ge * abs(math.cos(phi)) + R * w * w)
        B.append(ge * abs(math.sin(phi)) + R * abs(al))
        t += step_s
    return np.array(A), np.array(B)


def plant_bound(kind, seeds, rotate=True, levels=BOUND_LEVELS_N):
    """What the simulator's plant allows a FIXED balanced level (F1 = F2 = F3 / 2, the only equilibrium the
    plant's object has: it slides until F1 + F2 = F3), under IDEAL force control (every finger exactly on
    target from contact on: no overshoot, no FSR error): per object instance (simvm_params.object_params of
    each seed) the F3 it needs, peak protocol load / (2 mu) (the plant's grip is mu (F1 + F2 + F3) = 2 mu F3),
    and whether F3 stays below its crush force (finger 3 carries F3, the most). -> {"need_n": sorted list,
    "intact": {level: fraction}}. An upper bound: the real grasps add the PI's overshoot and the FSR error."""
    import numpy as np

    Pm, _ = _plant_modules()
    A, B = protocol_kinematics(rotate)
    need, crush = [], []
    for s in seeds:
        o = Pm.object_params(kind, s)
        load = o["mass_kg"] * float(np.max(A + o["lever"] * B))
        need.append(load / (2.0 * o["mu"]))
        crush.append(o["crush_n"])
    intact = {}
    for T in levels:
        intact[T] = sum(1 for n, c in zip(need, crush) if n <= T and (c is None or c > T)) / float(len(seeds))
    return {"need_n": sorted(need), "intact": intact}


def bound_section(plan):
    """Section 6b (markdown, figures) for a bench_sim.SeedPlan: what the plant allows (plant_bound per kind).
    Pure computation on the simulator's parameter tables: ``python tools/bench_auto.py [--seed N]`` prints it."""
    from bench import fmt, table

    brows = []
    bound = {}
    for kind, label in KINDS[:5]:
        for rot in (True, False) if kind == "rigid" else (True,):
            b = plant_bound(kind, plan.draw("auto/bound/" + kind, BOUND_INSTANCES), rot)
            best = max(b["intact"].items(), key=lambda kv: (kv[1], -kv[0]))
            nd = b["need_n"]
            lim = CEILING_N * 0.9
            at_guard = max(v for T, v in b["intact"].items() if T <= lim)
            bound["%s%s" % (kind, "" if rot else "_lift_only")] = {
                "best_level_n": best[0],
                "best_intact": best[1],
                "intact_within_guard": at_guard,
                "need_f3_n_median": nd[len(nd) // 2],
                "need_f3_n_max": nd[-1],
            }
            brows.append(
                (
                    label + ("" if rot else " (lifted, not rotated)"),
                    fmt(nd[len(nd) // 2], 2),
                    fmt(nd[int(len(nd) * 0.95)], 2),
                    fmt(nd[-1], 2),
                    "%g" % best[0] if best[1] > 0 else "none",
                    "%s %%" % fmt(100.0 * best[1], 1),
                    "%s %%" % fmt(100.0 * at_guard, 1),
                )
            )
    md = "\n".join(
        [
            "### 6b. What the simulated plant allows (ideal force control)\n",
            "Per object kind, %d object instances of the simulator (simvm_params.object_params, seeds from master "
            "seed %d): the F3 each needs to hold through the protocol (peak load / (2 mu), simvm_plant's load "
            "formula over the protocol's min-jerk motion; F1 = F2 = F3 / 2 is the plant's only equilibrium), and "
            "the share held intact by the best FIXED level if every finger sat exactly on its target (no overshoot, "
            "no FSR error; crush compared with F3, the most loaded finger). The plant gives no cue before a slip "
            "or a yield (simvm_plant: the slip does not move or unload any finger until the drop; a cup's wall is "
            "linear up to its crush force), and an instance's friction, lever and crush force are drawn "
            "independently of anything the board measures, so no per-grasp choice can beat this bound on average. "
            "Levels tried: %s N; the hand's guard allows F3 <= %g N (90 %% of the %g N ceiling).\n"
            % (BOUND_INSTANCES, plan.master, ", ".join("%g" % x for x in BOUND_LEVELS_N), CEILING_N * 0.9, CEILING_N),
            table(
                (
                    "object",
                    "F3 needed, median (N)",
                    "95th pct (N)",
                    "max (N)",
                    "best fixed F3 (N)",
                    "intact at best level",
                    "best within the guard",
                ),
                brows,
            ),
        ]
    )
    return md, bound


def good(g):
    if g["kind"] == "none":
        return g["outcome"] == "no_object" and g["class"] == "none"
    return g["outcome"] == "held" and not g["dropped"] and not g["deformed"]


def section(ctx):
    from bench import fmt, table, verdict

    sb = ctx.simbench()
    seeds = ctx.plant_seeds()
    sb.calibrate_all(seeds)
    att = 1 if ctx.quick else 10
    jobs = []
    for kind, _ in KINDS:
        ss = sb.plan.draw("auto/" + kind, att * len(seeds))
        jobs += [(kind, ps, ss[a * len(seeds) + k], True) for a in range(att) for k, ps in enumerate(seeds)]
    lift = sb.plan.draw("auto/rigid_lift_only", len(seeds))
    jobs += [("rigid", ps, s, False) for ps, s in zip(seeds, lift)]
    raised = sb.plan.draw("auto/rigid_raised_guard", len(seeds))
    jobs += [("rigid", ps, s, True, "raised") for ps, s in zip(seeds, raised)]
    rows = auto_grasps(sb, jobs, ctx.args.jobs)
    extra = [g for g in rows if g["variant"]]
    rows = [g for g in rows if not g["variant"]]
    ctx.results["auto"] = rows
    main = [g for g in rows if g["rotate"]]
    out = [
        "## 6. One button press with `auto` (issue 16)\n",
        "One short press on hands calibrated by the user's workflow (section 0; the calibration makes `auto` "
        "the button's preset), then lift 30 cm at 6 s, rotate +90 deg at 8 s, -90 deg at 10 s, back at 12 s "
        "(thesis 5.8). %d attempt(s) per object and hand, hands %s, object and noise seeds drawn from master "
        "seed %d; firmware defaults. Intact = held to the end, neither dropped nor deformed; empty air = the "
        "approach ends NO_OBJECT with class none. Crush guard: the final true force of every finger at most "
        "the class's F3 target (+%d %% FSR noise) and the hand's %g N ceiling.\n"
        % (att, seeds, sb.plan.master, round((GUARD_TOL - 1) * 100), CEILING_N),
    ]
    trows = []
    ok_all = True
    figs = []
    for kind, label in KINDS:
        sub = [g for g in main if g["kind"] == kind]
        per_hand = []
        ok = True
        for ps in seeds:
            h = [g for g in sub if g["plant_seed"] == ps]
            n = sum(1 for g in h if good(g))
            per_hand.append("%d/%d" % (n, len(h)))
            if n * 10 < NEED[kind] * len(h):
                ok = False
        n = sum(1 for g in sub if good(g))
        cls = {}
        for g in sub:
            cls[g["class"]] = cls.get(g["class"], 0) + 1
        tg = {}
        for g in sub:
            k = "/".join("%g" % (x / 1000.0) for x in (g["targets"] or []))
            tg[k] = tg.get(k, 0) + 1
        ok_all = ok_all and ok and att >= 10
        figs.append("%s %d/%d" % (label, n, len(sub)))
        trows.append(
            (
                label,
                "%d/10" % NEED[kind],
                "**%d/%d**" % (n, len(sub)),
                " ".join(per_hand),
                sum(1 for g in sub if g["dropped"]),
                sum(1 for g in sub if g["deformed"]),
                ", ".join("%s x%d" % kv for kv in sorted(cls.items())),
                ", ".join("%s x%d" % kv for kv in sorted(tg.items())),
                fmt(max([max(g["max_true_force_n"]) for g in sub] or [0.0]), 2),
                sum(1 for g in sub if g["above_guard"]),
                verdict(ok),
            )
        )
    out += [
        table(
            (
                "object",
                "target intact",
                "intact",
                "per hand",
                "dropped",
                "deformed",
                "class chosen",
                "targets F1/F2/F3 (N)",
                "worst max true force (N)",
                "ended above its guard",
                "verdict",
            ),
            trows,
        ),
        "",
    ]
    lo = [g for g in rows if not g["rotate"]]
    out.append(
        "The can lifted 30 cm but not rotated (one attempt per hand): %d/%d intact%s.\n"
        % (
            sum(1 for g in lo if good(g)),
            len(lo),
            ""
            if not any(not good(g) for g in lo)
            else " (failures: %s)"
            % "; ".join("plant %d seed %d %s" % (g["plant_seed"], g["seed"], g["outcome"]) for g in lo if not good(g)),
        )
    )
    out.append(
        "What if the guard were raised: the can, ceiling set to %g N, `grasp %g %g %g` N (one attempt per hand, "
        "full protocol): %d/%d intact; faults %s; worst max true force %s N; failures: %s.\n"
        % (
            RAISED_CEILING_MN / 1000.0,
            RAISED_F3_MN / 2000.0,
            RAISED_F3_MN / 2000.0,
            RAISED_F3_MN / 1000.0,
            sum(1 for g in extra if good(g)),
            len(extra),
            ", ".join(sorted({"%s" % c for g in extra for c in g["faults"]})) or "none",
            fmt(max([max(g["max_true_force_n"]) for g in extra] or [0.0]), 2),
            "; ".join(
                "plant %d %s %s" % (g["plant_seed"], g["outcome"], (g["plant_events"] or [[0, ""]])[-1][1])
                for g in extra
                if not good(g)
            )
            or "none",
        )
    )
    ctx.results["auto_raised_guard"] = extra
    why = {}
    for g in main:
        if g["kind"] != "none" and not good(g):
            for _, text in g["plant_events"]:
                k = text.split(":")[0] + ": " + text.split(":")[1].strip()[:7] if ":" in text else text
                why[(g["kind"], k.split(" at ")[0])] = why.get((g["kind"], k.split(" at ")[0]), 0) + 1
    if why:
        out.append(
            "Why the failures failed (the simulator's own event log): "
            + "; ".join("%s: %s x%d" % (k[0], k[1], n) for k, n in sorted(why.items()))
            + ".\n"
        )
    # confusion: the five object kinds of the table above
    conf = [g for g in main if g["kind"] != "none"]
    crows = []
    right = 0
    for kind, label in KINDS[:5]:
        sub = [g for g in conf if g["kind"] == kind]
        row = [label + " (want %s)" % WANT[kind]]
        for c in CLASSES:
            row.append(sum(1 for g in sub if g["class"] == c))
        right += sum(1 for g in sub if g["class"] == WANT[kind])
        crows.append(tuple(row))
    pct = 100.0 * right / len(conf) if conf else float("nan")
    above = [g for g in rows if g["above_guard"]]
    out += [
        "### 6a. Classification (confusion table)\n",
        "Every grasp of the table above on the five object kinds (%d grasps, %d per kind): the class the board "
        "reported (EV object) against the kind's class.\n" % (len(conf), len(conf) // 5 if conf else 0),
        table(["object"] + list(CLASSES), crows),
        "",
        "Correct: %d of %d = %s %% (target >= 95 %% of >= 100 grasps)." % (right, len(conf), fmt(pct, 1)),
        "Grasps ending above their crush guard: %d of %d%s.\n"
        % (
            len(above),
            len(rows),
            ""
            if not above
            else " ("
            + "; ".join(
                "%s plant %d seed %d final %s N guard %g N"
                % (g["kind"], g["plant_seed"], g["seed"], g["final_true_force_n"], g["guard_n"])
                for g in above[:5]
            )
            + ")",
        ),
    ]
    md, ctx.results["auto_bound"] = bound_section(sb.plan)
    out += [md, ""]
    tg = ctx.results["targets"]
    tg["auto_grasp"] = (ok_all, ", ".join(figs) + ("" if att >= 10 else " (1 attempt per object and hand)"))
    tg["auto_classify"] = (len(conf) >= 100 and pct >= 95.0, "%d/%d correct (%s %%)" % (right, len(conf), fmt(pct, 1)))
    tg["auto_guard"] = (not above, "%d of %d grasps ended above their guard" % (len(above), len(rows)))
    return "\n".join(out)


if __name__ == "__main__":
    import argparse

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))
    ap = argparse.ArgumentParser(description="section 6b of the bench (what the simulated plant allows), alone")
    ap.add_argument("--seed", type=int, default=1, help="master seed of the object instances (bench --seed)")
    from bench_sim import SeedPlan

    print(bound_section(SeedPlan(ap.parse_args().seed))[0])
