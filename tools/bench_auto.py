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

from concurrent.futures import ThreadPoolExecutor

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


def protocol(rotate=True):
    return lift_rotate_events({"do": "press_button", "hold_s": 0.15, "bounce": True}, rotate)


def auto_grasps(sb, jobs, workers=2):
    """jobs: [(kind, plant_seed, seed, rotate), ...] -> one result row per job."""

    def one(arg):
        kind, ps, seed, rot = arg
        r = sb.run(
            {
                "plant_seed": ps,
                "seed": seed,
                "object": {"kind": kind},
                "duration_s": 14.0,
                "events": protocol(rot),
                "final_status": True,
            }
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
    rows = auto_grasps(sb, jobs, ctx.args.jobs)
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
    tg = ctx.results["targets"]
    tg["auto_grasp"] = (ok_all, ", ".join(figs) + ("" if att >= 10 else " (1 attempt per object and hand)"))
    tg["auto_classify"] = (len(conf) >= 100 and pct >= 95.0, "%d/%d correct (%s %%)" % (right, len(conf), fmt(pct, 1)))
    tg["auto_guard"] = (not above, "%d of %d grasps ended above their guard" % (len(above), len(rows)))
    return "\n".join(out)
