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


# -- analysis (pure functions on the recorded telemetry and the world's truth log) -------------------

def load_truth(path):
    """The sim's truth log (JSON lines: t in s, force_n / angle_deg lists per finger, object state)."""
    out = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except ValueError:
                continue     # a line cut by the VM's exit
    return out


def clock_offset_ms(records, truth, finger=0):
    """Board t_ms minus world t*1000, from the first record/sample where the finger's valve duty turns
    on (both logs carry the duty the firmware wrote). None if either log never shows it."""
    t_rec = next((r["t_ms"] for r in records if r["fingers"][finger]["duty_u16"] > 0), None)
    t_tru = next((s["t"] * 1000.0 for s in truth if s.get("duty_u16", [0, 0, 0])[finger] > 0), None)
    if t_rec is None or t_tru is None:
        return None
    return t_rec - t_tru


def contact_delays_ms(records, truth, offset_ms, t0_ms=None, eps_n=0.02):
    """Per finger: (board's CONTACT time) - (world's first true touch), in ms (thesis 5.5 measured ~400 ms
    with a 2 N threshold). ``records`` board telemetry, ``truth`` world samples, ``offset_ms`` board - world
    clock. A touch is true force > eps_n; detection is the finger's status leaving IDLE/MOVING for
    CONTACT/HOLDING. None for a finger where either never happens."""
    out = []
    for i in range(3):
        touch = next((s["t"] * 1000.0 for s in truth
                      if s["force_n"][i] > eps_n and (t0_ms is None or s["t"] * 1000.0 + offset_ms >= t0_ms)), None)
        det = next((r["t_ms"] - offset_ms for r in records
                    if r["fingers"][i]["status"] in (2, 3) and (t0_ms is None or r["t_ms"] >= t0_ms)), None)
        out.append(None if touch is None or det is None else det - touch)
    return out


def settling_ms(truth, targets_mN, t_start_s, t_end_s, band_frac=0.1, band_min_n=0.1, min_hold_s=0.3):
    """Per finger: time from ``t_start_s`` (force control on) until the TRUE force enters and then stays
    inside target +- max(band_min_n, band_frac * target) up to ``t_end_s`` (the thesis read ~800 ms for a
    2.5 N step, fig. 5.19). None if it is not inside the band for at least ``min_hold_s`` before t_end_s
    (a force that merely passes through the band at the end has not settled)."""
    out = []
    for i in range(3):
        tgt = targets_mN[i] / 1000.0
        band = max(band_min_n, band_frac * tgt)
        last_out = None
        seen = False
        for s in truth:
            if s["t"] < t_start_s or s["t"] > t_end_s:
                continue
            seen = True
            if abs(s["force_n"][i] - tgt) > band:
                last_out = s["t"]
        if not seen or (last_out is not None and last_out > t_end_s - min_hold_s):
            out.append(None)
        else:
            out.append(0.0 if last_out is None else (last_out - t_start_s) * 1000.0)
    return out


def rmse_n(truth, targets_mN, t_start_s, t_end_s):
    """Per finger RMSE (N) of the world's true contact force against the target over [t_start_s, t_end_s]."""
    out = []
    for i in range(3):
        tgt = targets_mN[i] / 1000.0
        e = [(s["force_n"][i] - tgt) ** 2 for s in truth if t_start_s <= s["t"] <= t_end_s]
        out.append(math.sqrt(sum(e) / len(e)) if e else None)
    return out


def outcome_of(truth, t_from_s, t_to_s):
    """"held" (never dropped, never deformed), "deformed" (held but the cup took a permanent set: the
    thesis's failure), "dropped", or "not gripped", over the world's object states in [t_from_s, t_to_s]."""
    states = [s.get("object") for s in truth if t_from_s <= s["t"] <= t_to_s]
    if not states:
        return "unknown"
    if any(x in ("dropped", "released") for x in states):
        return "dropped"
    if any(x == "deformed" for x in states):
        return "deformed"
    if states[-1] == "held":
        return "held"
    return "not gripped"


def run_demo(out_dir, quick=False, speed=1.0, seed=1, plant_seed=7, cycles=None, keep_flash=False, progress=None):
    raise DemoError("the demo needs the simulator (softhand.sim.vmproc, world_client) and the firmware; "
                    "not available in this checkout yet")
