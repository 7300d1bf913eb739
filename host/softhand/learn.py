# SPDX-License-Identifier: MIT
"""``softhand learn NAME``: find the lowest grasp force that holds the object in the hand, store it as a preset.

The thesis's future work (learn the minimal grasp force per object) with its grasp protocol (5.8): grasp at
a level (F1 = F2 = F3 / 2, the two-side rule), lift ~30 cm, turn +-90 deg, judge held / dropped / deformed.
``search(trial, levels, attempts, margin)`` climbs the levels from the lowest: a level counts as holding when
``attempts`` trials in a row held; a drop moves one level up; a deformation stops the climb (that level and
above crush the object). The preset is the lowest holding level plus ``margin`` levels (for the object's
spread and the noise), verified with ``attempts`` more trials, never a level that deformed and never above the
stored presets' crush guard (softhand_shared.presetfile.MAX_TARGET_MN). It is stored with the board's
``presets add`` (versioned, checksummed, written atomically like the calibration: board/softhand_fw/presets.py).

Trials:
- on hardware (``--port``): the board grasps at the level; once it reports HOLDING the user lifts and turns
  the hand and answers on stdin ``held`` / ``dropped`` / ``deformed`` (h / d / x); the board releases;
  after a deformation the user puts an undamaged object of the same kind in the hand.
- on the simulator (``--sim-object KIND``): every trial is a headless scenario (softhand.scenario_runner) of
  that object instance (``--seed``) on that hand (``--plant-seed``, calibrated by ``--calibration FILE`` or
  the headless sweep), with the thesis protocol; the world says held / dropped / deformed. The result is
  stored on the board at ``--port`` when one is given (e.g. a ``softhand sim`` virtual board), else printed.

Exit codes: 0 found (and stored if a board was given), 1 no level held (or the board refused), 2 usage,
3 board error.
"""

import json
import sys

from softhand.commands import EXIT_FAILED, EXIT_OK, UsageError, _common, _open, _run, say, wait_outcome
from softhand_shared import presetfile, protocol

# F3 levels in mN (F1 = F2 = F3 / 2): the thesis's six levels (tables 5.1/5.2) with the steps between them,
# up to the stored presets' guard
LEVELS_MN = (500, 750, 1000, 1250, 1500, 1750, 2000, 2500, 3000, 3500, 4000, 4500)
OUTCOMES = ("held", "dropped", "deformed", "no_object", "fault", "timeout")
ANSWERS = {"h": "held", "held": "held", "d": "dropped", "dropped": "dropped", "x": "deformed", "deformed": "deformed"}


def targets(f3):
    f1 = f3 // 2
    return (f1, f1, 2 * f1)


def search(trial, levels=LEVELS_MN, attempts=2, margin=1, progress=None):
    """Run the search with ``trial(f1, f2, f3) -> one of OUTCOMES``. -> dict: found, targets (the preset),
    lowest (F3 of the lowest level that held), trials [(f3, outcome)], note."""
    say_ = progress or (lambda m: None)
    levels = sorted(set(int(v) for v in levels))
    if not levels or levels[0] <= 0 or levels[-1] > presetfile.MAX_TARGET_MN:
        raise ValueError("levels must be in 1..%d mN" % presetfile.MAX_TARGET_MN)
    if attempts < 1 or margin < 0:
        raise ValueError("attempts >= 1 and margin >= 0")
    log = []

    def run_level(f3):
        """-> "held" (all attempts held) or the first other outcome."""
        for _ in range(attempts):
            t = targets(f3)
            out = trial(*t)
            if out not in OUTCOMES:
                raise ValueError("trial outcome %r" % (out,))
            log.append((f3, out))
            say_("level %s N: %s" % ("/".join("%g" % (v / 1000.0) for v in t), out))
            if out != "held":
                return out
        return "held"

    res = {"found": False, "targets": None, "lowest": None, "trials": log, "note": ""}
    low = None
    top = len(levels)  # index of the first level known to deform (exclusive bound)
    for k, f3 in enumerate(levels):
        out = run_level(f3)
        if out == "held":
            low = k
            break
        if out == "deformed":
            top = k
            res["note"] = "deformed at F3 %g N before any level held" % (f3 / 1000.0)
            return res
        if out != "dropped":
            res["note"] = "stopped: %s at F3 %g N" % (out, f3 / 1000.0)
            return res
    if low is None:
        res["note"] = "dropped at every level up to F3 %g N (the crush guard)" % (levels[-1] / 1000.0)
        return res
    res["found"] = True
    res["lowest"] = levels[low]
    pick = low
    want = min(low + margin, top - 1)
    for k in range(low + 1, want + 1):  # climb to the margin, each level verified
        out = run_level(levels[k])
        if out == "deformed":
            res["note"] = "margin limited: F3 %g N deformed the object" % (levels[k] / 1000.0)
            break
        if out != "held":
            res["note"] = "margin level F3 %g N: %s; kept the lower one" % (levels[k] / 1000.0, out)
            break
        pick = k
    if pick == low and margin and not res["note"]:
        res["note"] = "no level above the lowest holding one (the crush guard)"
    res["targets"] = targets(levels[pick])
    return res


# ------------------------------------------------------------------------------------------ trials
def sim_trial_fn(kind, plant_seed, seed, calibration, timeout_s=300.0):
    """A trial on the simulated hand: one headless scenario per call (the same object instance each time)."""
    from softhand import scenario_runner as S
    from softhand_sim.scenario import lift_rotate_events

    def trial(f1, f2, f3):
        ev = lift_rotate_events({"do": "host", "line": "grasp %d %d %d" % (f1, f2, f3)})
        r = S.run_scenario(
            {
                "plant_seed": plant_seed,
                "seed": seed,
                "object": {"kind": kind},
                "duration_s": 14.0,
                "events": ev,
                "calibration": calibration,
                "final_status": False,
            },
            timeout_s=timeout_s,
        )
        if r.get("error"):
            raise RuntimeError("scenario failed: %s" % r["error"])
        if r["object"]["deformed"]:
            return "deformed"
        if r["object"]["dropped"] or r["outcome"] in ("dropped", "released"):
            return "dropped"
        if r["outcome"] == "held":
            return "held"
        return "fault" if r["faults"] else r["outcome"] if r["outcome"] in OUTCOMES else "dropped"

    return trial


def ask_fn(inp=None, out=None):
    """ask(prompt, choices) -> the answer (stdin; EOF raises UsageError: nothing is stored)."""
    inp = inp or sys.stdin
    out = out or sys.stderr

    def ask(prompt, choices=None):
        while True:
            out.write(prompt)
            out.flush()
            line = inp.readline()
            if not line:
                raise UsageError("no answer on stdin (end of input): nothing stored")
            a = line.strip().lower()
            if choices is None:
                return a
            if a in choices:
                return choices[a]
            out.write("please answer held, dropped or deformed (h / d / x)\n")

    return ask


def board_trial_fn(b, ask, wait_s=20.0, timeout=5.0):
    """A trial on the hand at ``b`` (link.Board): grasp, the user lifts and answers, release."""

    def trial(f1, f2, f3):
        lv = "%g/%g/%g N" % (f1 / 1000.0, f2 / 1000.0, f3 / 1000.0)
        ask("Put the object in the hand and press Enter to grasp at %s: " % lv)
        b.command("grasp %d %d %d" % (f1, f2, f3), timeout=timeout)
        try:
            outcome, st, _ = wait_outcome(b, wait_s)
            if outcome != "holding":
                return {"no_object": "no_object", "lost": "dropped", "fault": "fault"}.get(outcome, "timeout")
            ans = ask(
                "Holding at %s. Lift the hand ~30 cm, turn it +90 and -90 deg, put it back; "
                "held / dropped / deformed? " % lv,
                ANSWERS,
            )
        finally:
            b.command("release", timeout=timeout)
        if ans == "deformed":
            ask("The object is damaged: put an undamaged one of the same kind ready and press Enter: ")
        return ans

    return trial


# ------------------------------------------------------------------------------------------ CLI
def _levels(text):
    try:
        v = [int(round(float(x) * 1000)) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError("--levels: F3 forces in newtons, comma-separated, e.g. 0.5,1,1.5")
    if not v or min(v) <= 0 or max(v) > presetfile.MAX_TARGET_MN:
        raise UsageError(
            "--levels: each F3 in (0, %g] N (the stored presets' crush guard)" % (presetfile.MAX_TARGET_MN / 1000.0)
        )
    return v


@_run
def cmd_learn(args):
    why = presetfile.check(args.name, 1, 1, 2, protocol.PRESET_NAMES)
    if why:
        raise UsageError(why)
    levels = _levels(args.levels) if args.levels else LEVELS_MN
    if args.attempts < 1 or args.margin < 0:
        raise UsageError("--attempts >= 1, --margin >= 0")
    if args.sim_object:
        from softhand import scenario_runner as S

        if args.sim_object not in S.OBJECT_KINDS or args.sim_object == "none":
            raise UsageError("--sim-object: one of %s" % ", ".join(k for k in S.OBJECT_KINDS if k != "none"))
        if args.calibration:
            try:
                cal = json.loads(open(args.calibration).read())
            except (OSError, ValueError) as e:
                raise UsageError("--calibration: %s" % e)
        else:
            import tempfile

            say("calibrating the simulated hand %d (headless sweep) ..." % args.plant_seed)
            cal, _ = S.auto_calibration(
                {"plant_seed": args.plant_seed, "seed": args.seed + 1}, tempfile.mkdtemp(prefix="softhand-learn-")
            )
        res = search(
            sim_trial_fn(args.sim_object, args.plant_seed, args.seed, cal),
            levels,
            args.attempts,
            args.margin,
            progress=say,
        )
        b = _open(args) if (res["found"] and args.port) else None
    else:
        if not args.port and not _has_env_port():
            raise UsageError("no serial port: give --port PORT (or --sim-object KIND for the simulator)")
        b = _open(args)
        try:
            res = search(
                board_trial_fn(b, ask_fn(), args.wait_timeout, args.timeout),
                levels,
                args.attempts,
                args.margin,
                progress=say,
            )
        except BaseException:
            b.close()
            raise
    stored = False
    try:
        if res["found"] and b is not None:
            t = res["targets"]
            b.command("presets add %s %d %d %d" % (args.name, t[0], t[1], t[2]), timeout=args.timeout)
            stored = True
    finally:
        if b is not None:
            b.close()
    res.update(name=args.name, stored=stored)
    if args.json:
        print(json.dumps(res))
    if res["found"]:
        t = "%g/%g/%g" % tuple(v / 1000.0 for v in res["targets"])
        say(
            "%s: lowest holding F3 %g N; preset %s N%s%s"
            % (
                args.name,
                res["lowest"] / 1000.0,
                t,
                " (%s)" % res["note"] if res["note"] else "",
                "; stored on the board"
                if stored
                else "; not stored (no board): softhand presets add %s --force %s" % (args.name, t.replace("/", ",")),
            )
        )
        return EXIT_OK
    say("%s: no level held: %s; nothing stored" % (args.name, res["note"]))
    return EXIT_FAILED


def _has_env_port():
    from softhand import link

    return bool(link.default_port(None))


def add_parser(sub):
    p = sub.add_parser(
        "learn",
        help="find the lowest force that holds the object in the hand; store it as a preset",
        description=__doc__.split("\n\n")[0].replace("``", ""),
        epilog="exit 0: found (stored when a board is given); 1: no level held or refused; 2: usage; 3: board error",
    )
    _common(p)
    p.add_argument("name", metavar="NAME", help="preset name: 1..16 of a-z 0-9 _")
    p.add_argument(
        "--levels",
        metavar="F3,...",
        help="F3 levels to try in newtons (F1 = F2 = F3/2; default %s)"
        % ",".join("%g" % (v / 1000.0) for v in LEVELS_MN),
    )
    p.add_argument("--attempts", type=int, default=2, help="trials that must hold at a level (default %(default)s)")
    p.add_argument("--margin", type=int, default=1, help="levels above the lowest holding one (default %(default)s)")
    p.add_argument(
        "--wait-timeout", type=float, default=20.0, help="seconds for the grasp to hold (default %(default)s)"
    )
    p.add_argument("--sim-object", metavar="KIND", help="trials on the simulator with this object kind")
    p.add_argument("--plant-seed", type=int, default=1, help="simulator: the hand (default %(default)s)")
    p.add_argument("--seed", type=int, default=1, help="simulator: the object instance (default %(default)s)")
    p.add_argument("--calibration", metavar="FILE", help="simulator: the hand's calibration (default: headless sweep)")
    p.add_argument("--json", action="store_true", help="print the search and its trials on stdout")
    p.set_defaults(func=cmd_learn)
