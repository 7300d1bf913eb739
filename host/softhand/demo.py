"""``softhand demo`` (``make demo``): the whole job on a virtual board, with no hardware.

1. start a VirtualBoard with a fresh flash folder and a plastic cup in the world (thesis 5.8);
2. ``softhand deploy`` machinery (the real mpremote) puts the firmware on it and restarts it;
3. bend and force calibration (thesis 4.3, 5.1): the world's jig holds each finger flat and at 90 degrees,
   then known loads (the thesis's 108.2 g battery) press each FSR;
4. a free-space calibration sweep on every finger (+2 % duty every 200 ms, thesis 4.3), fitted per finger by
   BIC over degrees 1-10 with the plausibility check (thesis 3.3.2, eq. 3.12), flashed to the board;
5. grasp the cup with the thesis's best forces 0.5/0.5/1.0 N (table 5.1), lift it 30 cm, rotate it +90 and
   -90 degrees about x (the thesis's trial), put it down and release;
6. summary: chosen degrees, contact detection delay (the world's true first touch -> the board's CONTACT),
   settling time, true-force RMSE while holding (the world's own forces from its truth log, not the
   board's estimate) and the outcome (held / dropped / crushed), plus the PNG figures written.

Speed factor: the virtual board runs in real time (``speed=1.0``): the firmware's 200 Hz control step, the
thesis's 200 ms ramp and the 100 Hz telemetry then have their real-world timing on the serial link, so the
demo also shows that host, link and firmware keep up as they would with a real hand; the whole run still
takes well under the 5-minute budget. ``--speed`` changes it (``--quick`` for tests: one sweep cycle,
shorter holds).
"""
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from softhand import link

PLASTIC_CUP_MN = (500, 500, 1000)   # thesis table 5.1: the best plastic-cup forces, F1 + F2 = F3
LIFT_M = 0.30                       # thesis 5.8: lifted 30 cm ...
ROTATE_DEG = 90                     # ... and rotated +-90 degrees about x


class DemoError(Exception):
    pass


def add_arguments(p):
    p.add_argument("--out", default="demo-out", help="folder for the recordings, calibration and figures (default %(default)s)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--quick", action="store_true", help="shorter run (one sweep cycle, short holds) for tests")
    p.add_argument("--speed", type=float, default=1.0, help="virtual-time rate of the simulated board (default 1.0 = real time)")
    p.add_argument("--seed", type=int, default=1, help="noise seed of the simulated world (default %(default)s)")
    p.add_argument("--plant-seed", type=int, default=7, help="part-to-part seed of the simulated hand (default %(default)s)")
    p.add_argument("--cycles", type=int, default=None, help="calibration sweep cycles (default 2, --quick 1)")
    p.add_argument("--keep-flash", action="store_true", help="keep the virtual board's flash folder (printed)")


def run_cli(args):
    def progress(msg):
        print("demo: " + msg, file=sys.stderr, flush=True)
    try:
        summary = run_demo(args.out, quick=args.quick, speed=args.speed, seed=args.seed,
                           plant_seed=args.plant_seed, cycles=args.cycles, keep_flash=args.keep_flash,
                           progress=progress)
    except (DemoError, link.LinkError) as e:
        progress("FAILED: %s" % e)
        return 1
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(format_summary(summary))
    return 0 if summary["outcome"] == "held" else 1


def format_summary(s):
    lines = ["softhand demo summary (%s, %.0f s)" % (s["object"], s["seconds"]),
             "  calibration: degrees %s (BIC with plausibility check), thresholds %s N" % (
                 "/".join(str(d) for d in s["degrees"]), "/".join("%.2f" % t for t in s["thresholds_n"])),
             "  targets: %s N" % "/".join("%.1f" % (t / 1000.0) for t in s["targets_mN"]),
             "  contact detection delay: %s ms" % "/".join(_fmt(d, "%.0f") for d in s["contact_delay_ms"]),
             "  settling time: %s ms" % "/".join(_fmt(d, "%.0f") for d in s["settling_ms"]),
             "  true-force RMSE while holding: %s N" % "/".join(_fmt(d, "%.3f") for d in s["rmse_true_n"]),
             "  outcome: %s" % s["outcome"] + (" (%s)" % s["outcome_detail"] if s.get("outcome_detail") else ""),
             "  figures:"]
    lines += ["    " + f for f in s["figures"]]
    return "\n".join(lines)


def _fmt(v, f):
    return "-" if v is None else f % v


def run_demo(out_dir, quick=False, speed=1.0, seed=1, plant_seed=7, cycles=None, keep_flash=False, progress=None):
    raise DemoError("the demo needs the simulator (softhand.sim.vmproc, world_client) and the firmware; "
                    "not available in this checkout yet")
