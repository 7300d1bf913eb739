# SPDX-License-Identifier: MIT
"""``softhand sim``: a virtual board on a pseudo-terminal; ``softhand sim run``: a headless scenario.

``softhand sim [--flash DIR] [--object KIND] [--plant-seed N] [--seed N] [--link PATH]
[--profile pico|esp32s3] [--speed X] [--control PATH] [--heapsize SIZE]`` starts a VirtualBoard (real
time), prints its device path on stdout (one line, so scripts can read it) and runs until Ctrl-C or SIGTERM, then stops
the VM. ``--flash DIR`` is the board's flash and persists between runs; the default is
``$XDG_CACHE_HOME/softhand/sim-flash`` (``~/.cache/softhand/sim-flash``). A fresh flash holds no
firmware: ``softhand deploy --port DEVICE`` (or ``mpremote connect DEVICE fs cp ...``) puts it there.

``softhand sim run SCENARIO.json [--json] [--flash DIR]`` runs a scenario headless in virtual time
through softhand.scenario_runner.run_scenario (the simulator's runner with the host's flash layout and
calibrations) and prints a summary (or the result as JSON). Exit code 0 when the run completed, whatever
its outcome; 1 when it could not run (bad file, VM error).
"""

import json
import signal
import sys
import threading
from pathlib import Path

try:
    from softhand_sim.scenario import OBJECT_KINDS
except ImportError:  # keep the CLI usable for the board alone
    OBJECT_KINDS = ("none", "rigid", "soft", "plastic_cup", "paper_cup", "egg")


def add_parser(subparsers):
    p = subparsers.add_parser(
        "sim",
        help="virtual board on a pseudo-terminal (mpremote-compatible); 'sim run' for scenarios",
        description="Start a virtual board on a pseudo-terminal, print its device path, run until "
        "Ctrl-C/SIGTERM. 'softhand sim run SCENARIO.json' runs a scenario headless instead.",
    )
    p.add_argument(
        "--flash", metavar="DIR", help="flash folder, persists between runs (default ~/.cache/softhand/sim-flash)"
    )
    p.add_argument(
        "--object",
        default="none",
        metavar="KIND",
        help="object in the hand's reach: %s (default none)" % ", ".join(OBJECT_KINDS),
    )
    p.add_argument(
        "--plant-seed",
        type=int,
        default=0,
        metavar="N",
        help="part-to-part spread of the simulated hand (a different seed is a different hand)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="sensor noise seed")
    p.add_argument("--link", metavar="PATH", help="also make a symlink PATH -> the device")
    p.add_argument("--profile", default="pico", choices=("pico", "esp32s3"), help="board profile (pins)")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="virtual time per real second (1.0 = real time)"
    )
    p.add_argument(
        "--control",
        metavar="PATH",
        help="control FIFO (created if missing) for scripting the world while it runs: one JSON "
        'event per line, e.g. {"do": "press_button"} (softhand_sim.world_client)',
    )
    p.add_argument(
        "--heapsize",
        metavar="SIZE",
        help="VM heap, e.g. 256k (default: softhand_sim.vmproc's, the board budget plus the simulator's share)",
    )
    p.set_defaults(func=cmd_sim)
    sub = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    r = sub.add_parser(
        "run",
        help="run a scenario JSON headless in virtual time",
        description="Run SCENARIO.json headless; exit 0 if it completed, 1 on error.",
    )
    r.add_argument("scenario", metavar="SCENARIO.json")
    r.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    r.add_argument(
        "--flash",
        dest="run_flash",
        metavar="DIR",
        help="firmware from this flash folder (default: the repository's own board/)",
    )
    r.set_defaults(func=cmd_run)
    return p


def cmd_sim(args):
    from softhand_sim.vboard import VirtualBoard, default_flash_dir

    if args.object not in OBJECT_KINDS:
        print("softhand sim: unknown object %r (one of: %s)" % (args.object, ", ".join(OBJECT_KINDS)), file=sys.stderr)
        return 2
    if not args.speed > 0:
        print("softhand sim: --speed must be > 0", file=sys.stderr)
        return 2
    flash = Path(args.flash).expanduser() if args.flash else default_flash_dir()
    board = VirtualBoard(
        flash,
        profile=args.profile,
        object=args.object,
        plant_seed=args.plant_seed,
        seed=args.seed,
        link=args.link,
        speed=args.speed,
        control=args.control,
        heapsize=args.heapsize,
    )
    done = threading.Event()

    def on_signal(signum, frame):
        done.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
    try:
        try:
            dev = board.start()
        except Exception as e:
            print("softhand sim: cannot start the virtual board: %s" % e, file=sys.stderr)
            return 1
        print(dev, flush=True)
        has_fw = (flash / "main.py").exists()
        print(
            "virtual board (%s, object %s, plant seed %d, seed %d) on %s%s; flash %s%s"
            % (
                args.profile,
                args.object,
                args.plant_seed,
                args.seed,
                dev,
                (" (link %s)" % args.link) if args.link else "",
                flash,
                "" if has_fw else " (no main.py: 'softhand deploy --port %s' puts the firmware there)" % dev,
            ),
            file=sys.stderr,
            flush=True,
        )
        print("Ctrl-C or SIGTERM stops it", file=sys.stderr, flush=True)
        while not done.wait(0.5):
            pass
    finally:
        board.stop()
        for s, h in old.items():
            signal.signal(s, h)
    print("virtual board stopped", file=sys.stderr)
    return 0


def _forces(v):
    return "/".join("%.3f" % x for x in v) if isinstance(v, list) else str(v)


def _summary(result):
    """A few human lines from run_scenario's result (DESIGN.md "Simulator")."""
    t = result.get("timing") or {}
    board = result.get("board") or {}
    st = board.get("final_status") or {}
    lines = [
        "outcome: %s" % result.get("outcome"),
        "true force per finger (N): max %s, final %s"
        % (_forces(result.get("max_true_force_n")), _forces(result.get("final_true_force_n"))),
    ]
    if st:
        lines.append("board final status: %s" % json.dumps(st, sort_keys=True))
    lines.append("faults: %s" % (json.dumps(result.get("faults")) if result.get("faults") else "none"))
    if t:
        lines.append(
            "virtual %.2f s in %.2f s wall (x%s), boots %s"
            % (t.get("virtual_s") or 0.0, t.get("vm_wall_s") or 0.0, t.get("speedup"), result.get("boots"))
        )
    return "\n".join(lines)


def cmd_run(args):
    try:
        with open(args.scenario) as f:
            scenario = json.load(f)
    except (OSError, ValueError) as e:
        print("softhand sim run: cannot read %s: %s" % (args.scenario, e), file=sys.stderr)
        return 1
    try:
        from softhand.scenario_runner import run_scenario
    except ImportError as e:
        print("softhand sim run: scenario runner not available: %s" % e, file=sys.stderr)
        return 1
    kw = {}
    flash = args.run_flash or args.flash  # "sim run X --flash D" or "sim --flash D run X"
    if flash:
        kw["flash_dir"] = flash
    try:
        result = run_scenario(scenario, **kw)
    except Exception as e:  # a bad scenario (ScenarioError) or a run that could not start
        print("softhand sim run: %s: %s" % (type(e).__name__, e), file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=1, sort_keys=True))
    else:
        print(_summary(result))
    if result.get("error"):
        # the run did not complete (VM error, wall-clock timeout): the result says how far it got
        print("softhand sim run: %s" % result["error"], file=sys.stderr)
        return 1
    return 0
