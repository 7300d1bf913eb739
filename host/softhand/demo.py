# SPDX-License-Identifier: MIT
"""``softhand demo`` (``make demo``): the whole job on a virtual board, with no hardware.

1. start a VirtualBoard with a fresh flash folder and a plastic cup in the world (thesis 5.8);
2-4: the user's calibration workflow, ``softhand.workflow`` (the same function the bench and scenarios with
"calibration": "workflow" run):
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

Speed factor: the virtual board runs at ``speed=0.5`` (half a virtual second per wall-clock second). The
firmware's 200 Hz control step and the world's physics then get twice their real-time CPU budget, so the
virtual board keeps its timing when the machine is busy too (at 1.0 on a loaded 2-core machine the
firmware's main loop was seen to stall past its watchdog); every timing the demo reports is in virtual
time, so nothing measured changes, and the run still takes well under the 5-minute budget. Host waits
are scaled by the factor. ``--speed 1`` runs in real time, ``--quick`` (for tests) does one sweep cycle
and shorter holds (the FSR calibration's timed hold included, as the workflow's quick mode).
"""

import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

from softhand.truth import clock_offset_ms, load_truth
from softhand import link
from softhand_sim import vmproc
from softhand.calibrate import CalibrateError
from softhand.deploy import DeployError
from softhand.recorder import RecorderError
from softhand import workflow
from softhand.workflow import WorkflowError, check_flash_confined  # noqa: F401  (check_flash_confined: tests use it from here)

# MicroPython VM heap of the virtual board: None = the simulator's default (vmproc.DEFAULT_HEAPSIZE: the
# plant and the firmware on a 64-bit VM; the firmware's own 128 KB budget is proven by tests/test_fw_heap.py).
DEMO_HEAP = None
DEMO_SPEED = 0.5  # see the module doc
PLASTIC_CUP_MN = (500, 500, 1000)  # thesis table 5.1: the best plastic-cup forces, F1 + F2 = F3
LIFT_M = 0.30  # thesis 5.8: lifted 30 cm ...
ROTATE_DEG = 90  # ... and rotated +-90 degrees about x


class DemoError(WorkflowError):
    pass


def add_arguments(p):
    p.add_argument(
        "--out", default="demo-out", help="folder for the recordings, calibration and figures (default %(default)s)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--quick", action="store_true", help="shorter run (one sweep cycle, short holds) for tests")
    p.add_argument(
        "--speed",
        type=float,
        default=DEMO_SPEED,
        help="virtual seconds per wall-clock second of the simulated board (default %(default)s; 1 = real time)",
    )
    p.add_argument("--seed", type=int, default=1, help="noise seed of the simulated world (default %(default)s)")
    p.add_argument(
        "--plant-seed", type=int, default=7, help="part-to-part seed of the simulated hand (default %(default)s)"
    )
    p.add_argument("--cycles", type=int, default=None, help="calibration sweep cycles (default 2, --quick 1)")
    p.add_argument("--keep-flash", action="store_true", help="keep the virtual board's flash folder (printed)")
    p.add_argument(
        "--heap",
        default=DEMO_HEAP,
        metavar="SIZE",
        help="MicroPython VM heap of the virtual board, e.g. 256k (default: the simulator's, vmproc.DEFAULT_HEAPSIZE)",
    )


def run_cli(args):
    def progress(msg):
        print("demo: " + msg, file=sys.stderr, flush=True)

    try:
        summary = run_demo(
            args.out,
            quick=args.quick,
            speed=args.speed,
            seed=args.seed,
            plant_seed=args.plant_seed,
            cycles=args.cycles,
            keep_flash=args.keep_flash,
            heapsize=args.heap,
            progress=progress,
        )
    except (WorkflowError, link.LinkError, CalibrateError, DeployError, RecorderError) as e:
        progress("FAILED (%s): %s" % (type(e).__name__, e))
        return 1
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(format_summary(summary))
    return 0 if summary["outcome"] == "held" else 1


def format_summary(s):
    lines = [
        "softhand demo summary (%s, %.0f s; virtual board at speed %g, VM heap %s)"
        % (s["object"], s["seconds"], s.get("speed", 1.0), s.get("vm_heap", "?")),
        "  calibration: degrees %s (BIC with plausibility check), thresholds %s N"
        % ("/".join(str(d) for d in s["degrees"]), "/".join("%.2f" % t for t in s["thresholds_n"])),
        "  targets: %s N" % "/".join("%.1f" % (t / 1000.0) for t in s["targets_mN"]),
        "  contact detection delay (true touch -> board CONTACT): %s ms"
        % "/".join(_fmt(d, "%.0f") for d in s["contact_delay_ms"]),
        "  settling time (true force, 0.2 s mean, within +-20 %% of target): %s ms"
        % "/".join(_fmt(d, "%.0f") for d in s["settling_ms"]),
        "  true-force RMSE while holding: %s N" % "/".join(_fmt(d, "%.3f") for d in s["rmse_true_n"]),
        "  outcome: %s" % s["outcome"] + (" (%s)" % s["outcome_detail"] if s.get("outcome_detail") else ""),
        "  figures:",
    ]
    lines += ["    " + f for f in s["figures"]]
    return "\n".join(lines)


def _fmt(v, f):
    return "-" if v is None else f % v


# -- analysis (pure functions on the recorded telemetry and the world's truth log) -------------------


def contact_delays_ms(records, truth, offset_ms, t0_ms=None, eps_n=0.02):
    """Per finger: (board's CONTACT time) - (world's first true touch), in ms (thesis 5.5 measured ~400 ms
    with a 2 N threshold). ``records`` board telemetry, ``truth`` world samples, ``offset_ms`` board - world
    clock. A touch is true force > eps_n; detection is the finger's status leaving IDLE/MOVING for
    CONTACT/HOLDING. None for a finger where either never happens."""
    out = []
    for i in range(3):
        touch = next(
            (
                s["t"] * 1000.0
                for s in truth
                if s["force_n"][i] > eps_n and (t0_ms is None or s["t"] * 1000.0 + offset_ms >= t0_ms)
            ),
            None,
        )
        det = next(
            (
                r["t_ms"] - offset_ms
                for r in records
                if r["fingers"][i]["status"] in (2, 3) and (t0_ms is None or r["t_ms"] >= t0_ms)
            ),
            None,
        )
        out.append(None if touch is None or det is None else det - touch)
    return out


def settling_ms(truth, targets_mN, t_start_s, t_end_s, band_frac=0.1, band_min_n=0.1, min_hold_s=0.3, smooth_s=0.0):
    """Per finger: time from ``t_start_s`` (force control on) until the TRUE force enters and then stays
    inside target +- max(band_min_n, band_frac * target) up to ``t_end_s`` (the thesis read ~800 ms for a
    2.5 N step, fig. 5.19). With ``smooth_s`` > 0 the force is first averaged over the preceding
    ``smooth_s`` seconds (the PI's noise-driven ripple is not a failure to settle). None if it is not
    inside the band for at least ``min_hold_s`` before t_end_s (passing through the band at the end is
    not settling)."""
    out = []
    win = [s for s in truth if t_start_s - smooth_s <= s["t"] <= t_end_s]
    for i in range(3):
        tgt = targets_mN[i] / 1000.0
        band = max(band_min_n, band_frac * tgt)
        last_out = None
        seen = False
        acc = 0.0
        q = []
        for s in win:
            q.append(s)
            acc += s["force_n"][i]
            while q and q[0]["t"] < s["t"] - smooth_s:
                acc -= q.pop(0)["force_n"][i]
            if s["t"] < t_start_s:
                continue
            seen = True
            if abs(acc / len(q) - tgt) > band:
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
    """ "held" (never dropped, never deformed), "deformed" (held but the cup took a permanent set: the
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


class _Phase:
    """Consumes telemetry (every record to the recorder and to memory) while the demo waits."""

    def __init__(self, board, recorder, speed=1.0):
        self.b = board
        self.rec = recorder
        self.speed = speed
        self.records = []
        self.events = []

    @property
    def t_ms(self):
        """Board time (ms) of the newest record: when the host acts, to the control step."""
        return self.records[-1]["t_ms"] if self.records else None

    def pump(self, seconds, until=None, idle_timeout=3.0):
        """Read for ``seconds`` of virtual time (wall time / speed) or until ``until(record)`` is true;
        returns the record that ended it."""
        for kind, item in self.b.records(
            timeout=idle_timeout / min(self.speed, 1.0), duration=seconds / self.speed, events=True
        ):
            if kind == "EV":
                self.events.append(item)
                self.rec.event(item)
                continue
            self.records.append(item)
            self.rec.write(item)
            if until is not None and until(item):
                return item
        return None


def _used_statuses(rec, targets):
    return [fd["status"] for fd, t in zip(rec["fingers"], targets) if t > 0]


def run_demo(
    out_dir,
    quick=False,
    speed=DEMO_SPEED,
    seed=1,
    plant_seed=7,
    cycles=None,
    keep_flash=False,
    heapsize=None,
    progress=None,
):
    """Run the demo (see the module doc); return the summary dict. Raises DemoError / LinkError.

    Steps: start the virtual board; calibrate it the user's way (_calibrate); the thesis's grasp trial
    (_grasp_trial); stop the board; the figures of merit from the world's truth (_analyse)."""
    from softhand_sim.vboard import VirtualBoard

    progress = progress or (lambda msg: None)
    if heapsize == "board":
        heapsize = None
    t0 = time.monotonic()
    out = Path(out_dir).resolve()  # absolute: the VM opens the truth file from its own cwd
    out.mkdir(parents=True, exist_ok=True)
    figs_dir = out / "figures"
    cycles = cycles or (1 if quick else 2)
    work = Path(tempfile.mkdtemp(prefix="softhand-demo-"))
    flash = work / "flash"
    control = work / "world.fifo"
    truth_path = out / "truth.jsonl"
    if truth_path.exists():
        truth_path.unlink()  # the world appends
    # the plastic cup is placed only after calibration: the sweep must bend the fingers in free space
    vb = VirtualBoard(
        flash,
        profile="pico",
        object="none",
        plant_seed=plant_seed,
        seed=seed,
        speed=speed,
        control=str(control),
        extra_config={"truth": str(truth_path), "truth_period_ms": 5},
        heapsize=heapsize,
        log=_LogToProgress(progress),
    )
    summary = {
        "object": "plastic_cup",
        "speed": speed,
        "quick": bool(quick),
        "out": str(out),
        "vm_heap": heapsize or vmproc.DEFAULT_HEAPSIZE,
    }
    try:
        dev = vb.start()
        progress("virtual board (plant seed %d, noise seed %d, speed %g) on %s" % (plant_seed, seed, speed, dev))
        # -- steps 1-5 of the user's calibration workflow (softhand.workflow: deploy, bend two-point, FSR with
        # known weights, free-space sweep, BIC fit, flash), the same function the bench and scenarios use
        summary["deploy"] = workflow.prepare_board(dev, flash, profile="pico", progress=progress)
        with link.Board.open(dev) as b:
            info = b.ensure_running()
            progress(
                "firmware %s, protocol %s, calibration %s"
                % (info.get("fw"), info.get("proto"), "valid" if info.get("calib") else "none")
            )
            world = str(control)
            fit, got = _calibrate(b, world, out, figs_dir, speed, quick, cycles, summary, progress)
            trial = _grasp_trial(b, world, info, got, out, speed, quick, progress)
    finally:
        vb.stop()
        if keep_flash:
            progress("flash kept in %s" % flash)
        else:
            shutil.rmtree(work, ignore_errors=True)

    _analyse(summary, trial, load_truth(truth_path), fit, out, figs_dir, progress)
    summary["seconds"] = round(time.monotonic() - t0, 1)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _calibrate(b, world, out, figs_dir, speed, quick, cycles, summary, progress):
    """Steps 2-4: softhand.workflow.calibrate_hand on the world's jig and loads; the fit's figures go into
    ``summary``. Returns (the fit summary, the flashed calibration's checksum)."""
    from softhand import calibrate

    settle = workflow.SETTLE_S / speed
    # --quick: fewer averaged readings per load point (the FSR's 0.15 N noise then shows more)
    wf = workflow.calibrate_hand(
        b,
        calibrate.world_positioner(world, "bend", settle),
        calibrate.world_positioner(world, "force", settle),
        out,
        cycles=cycles,
        force_samples=workflow.FORCE_SAMPLES_QUICK if quick else workflow.FORCE_SAMPLES,
        plot_dir=figs_dir,
        progress=progress,
        hold_s=workflow.FORCE_HOLD_S_QUICK if quick else None,  # as calibrate_virtual_hand(quick=True)
        rest_s=workflow.FORCE_REST_S_QUICK if quick else None,
    )
    fit, got, sw = wf["fit"], wf["checksum"], wf["sweep"]
    summary["sensors"] = wf["sensors"]
    fingers_fit = [fit["fingers"][str(f)] for f in (1, 2, 3)]
    summary.update(
        degrees=[ff["degree"] for ff in fingers_fit],
        bic_degrees=[ff["bic_degree"] for ff in fingers_fit],
        r2=[ff["r2"] for ff in fingers_fit],
        thresholds_n=[ff["threshold_n"] for ff in fingers_fit],
        max_quantization_error_n=[ff["max_quantization_error_n"] for ff in fingers_fit],
        calibration_checksum=got,
        sweep={"records": sw["records"], "gaps": sw["gaps"], "crc_errors": sw["crc_errors"], "rows": sw["rows"]},
    )
    return fit, got


def _grasp_trial(b, world, info, got, out, speed, quick, progress):
    """Step 5, the thesis's grasp trial (5.8): plastic cup, 0.5/0.5/1 N, lift 30 cm, rotate +-90 deg,
    recorded to grasp.csv. Returns {"records", "targets", "marks" (board ms of each phase),
    "outcome_detail" (why the grasp did not hold, or None), "link" (the link's counters)}."""
    from softhand.recorder import TelemetryRecorder
    from softhand_sim.world_client import send_event

    send_event(world, {"do": "place", "object": {"kind": "plastic_cup"}})
    targets = list(PLASTIC_CUP_MN)
    rec = TelemetryRecorder(
        out / "grasp.csv",
        meta={
            "board": info.get("board"),
            "firmware": info.get("fw"),
            "protocol": info.get("proto"),
            "calibration": got,
            "object": "plastic_cup",
            "targets_mN": "/".join(map(str, targets)),
        },
    )
    ph = _Phase(b, rec, speed)
    marks = {}
    outcome_detail = None
    try:
        b.drain()
        b.reset_stats()
        # 100 Hz (the thesis's feedback rate): detection times and the clock alignment are then
        # known to 10 ms
        b.telemetry(100)
        ph.pump(0.3)
        marks["grasp"] = ph.t_ms
        progress("grasp plastic_cup (%s N)" % "/".join("%.1f" % (t / 1000.0) for t in targets))
        b.command("grasp plastic_cup")
        end = ph.pump(
            25.0, until=lambda r: all(s in (3, 4, 5, 6) for s in _used_statuses(r, targets)) or r["hand_state"] == 4
        )
        if end is None or not all(s == 3 for s in _used_statuses(end, targets)):
            st = None if end is None else [STATUS_NAMES[s] for s in _used_statuses(end, targets)]
            faults = [
                "%s on finger %s (%s)" % (e.get("code"), e.get("finger"), e.get("channel"))
                for e in ph.events
                if e.get("ev") == "fault"
            ]
            outcome_detail = "grasp did not reach HOLDING (finger status %s)%s" % (
                st,
                "; fault " + ", ".join(faults) if faults else "",
            )
            progress(outcome_detail)
        else:
            marks["holding"] = ph.t_ms
            progress("holding")
            _lift_rotate_put_down(ph, world, quick, marks, progress)
        marks["release"] = ph.t_ms
        progress("release")
        b.command("release")
        ph.pump(4.0, until=lambda r: r["hand_state"] == 0)
        marks["end"] = ph.t_ms
        b.telemetry(0)
    finally:
        rec.close(reason="demo", stats=b.stats)
    return {
        "records": ph.records,
        "targets": targets,
        "marks": marks,
        "outcome_detail": outcome_detail,
        "link": dict(b.stats),
    }


def _lift_rotate_put_down(ph, world, quick, marks, progress):
    """The held cup: hold, lift 30 cm, rotate +90 / -90 / back to 0 deg about x, put it down (thesis 5.8)."""
    from softhand_sim.world_client import send_event

    hold_s = 1.0 if quick else 2.0
    ph.pump(hold_s)
    marks["lift"] = ph.t_ms
    progress("lift %.0f cm" % (LIFT_M * 100))
    send_event(world, {"do": "lift", "height_m": LIFT_M, "duration_s": 1.0})
    ph.pump(1.5)
    for deg, dur in ((ROTATE_DEG, 1.0), (-ROTATE_DEG, 2.0), (0, 1.0)):
        progress("rotate to %+d deg" % deg)
        send_event(world, {"do": "rotate", "deg": deg, "duration_s": dur})
        ph.pump(dur + 0.5)
    progress("put down")
    send_event(world, {"do": "lift", "height_m": 0.0, "duration_s": 1.0})
    ph.pump(1.3)


def _analyse(summary, trial, truth, fit, out, figs_dir, progress):
    """Step 6: align the board's clock with the world's, write grasp.mcap, measure the contact delays,
    settling, true-force RMSE and the outcome from the world's truth, draw the figures; into ``summary``."""
    recs, targets, marks = trial["records"], trial["targets"], trial["marks"]
    # board ticks_ms and the world's clock share a rate but not an origin: align them where the grasp
    # first opens a valve (both logs carry the duty; truth every 5 ms = one control step)
    g = marks.get("grasp", 0) or 0
    rel = marks.get("release")
    off = clock_offset_ms([r for r in recs if r["t_ms"] >= g], truth)
    off = 0.0 if off is None else off
    summary["clock_offset_ms"] = round(off, 1)
    _write_mcap(out, truth, off, summary, progress)

    def w(t_ms):  # board ms -> world s
        return (t_ms - off) / 1000.0

    delays = contact_delays_ms(recs, truth, off, t0_ms=g)
    detect = []
    for i in range(3):
        detect.append(next((r["t_ms"] for r in recs if r["t_ms"] >= g and r["fingers"][i]["status"] in (2, 3)), None))
    if "holding" in marks:
        # band: the FSR's own noise is ~0.15 N (thesis 5.1.3) and the PI follows it, so +-2 % is out of
        # reach; the true force averaged over 0.2 s within +-20 % (at least 0.1 N) of the target, from the
        # finger's contact detection (force control on) to the lift
        settle = [
            None if d is None else settling_ms(truth, targets, w(d), w(marks["lift"]), band_frac=0.2, smooth_s=0.2)[i]
            for i, d in enumerate(detect)
        ]
        summary["settling_band"] = (
            "true force (0.2 s average) within max(0.1 N, 20 % of target) for the rest of the hold before the lift"
        )
        rmse = rmse_n(truth, targets, w(marks["holding"]), w(rel))
        outcome = outcome_of(truth, w(g), w(rel))
    else:
        settle, rmse = [None] * 3, [None] * 3
        outcome = "not held"
    summary.update(
        targets_mN=targets,
        contact_delay_ms=[None if d is None else round(d, 1) for d in delays],
        settling_ms=[None if x is None else round(x, 1) for x in settle],
        rmse_true_n=[None if x is None else round(x, 4) for x in rmse],
        outcome=outcome,
        outcome_detail=trial["outcome_detail"],
        marks_ms=marks,
        link=trial["link"],
        grasp_records=len(recs),
        plant_events=[e for e in _plant_events(truth)],
    )
    figs = list(fit.get("plots") or [])
    try:
        figs.append(plot_grasp(recs, truth, targets, marks, figs_dir / "grasp.png", off))
    except Exception as e:  # a figure must not hide the result
        progress("grasp figure failed: %s" % e)
    summary["figures"] = [str(f) for f in figs]


def _write_mcap(out, truth, off, summary, progress):
    """grasp.csv and the world's truth as MCAP (ROS 2 messages) for Foxglove / ros2 bag (issue 17)."""
    try:
        from softhand import mcaplog

        mcaplog.convert_csv(
            out / "grasp.csv",
            out / "grasp.mcap",
            truth=truth,
            board_offset_ms=off,
            attachments={p.name: p.read_bytes() for p in [out / "calib.json"] if p.exists()},
        )
        summary["mcap"] = str(out / "grasp.mcap")
    except (ImportError, OSError, ValueError) as e:
        progress("grasp.mcap not written: %s" % e)


STATUS_NAMES = ("IDLE", "MOVING", "CONTACT", "HOLDING", "NO_OBJECT", "LOST", "FAULT")


def _plant_events(truth):
    last = None
    for s in truth:
        o = s.get("object")
        if o != last:
            yield {"t": round(s["t"], 3), "object": o}
            last = o


class _LogToProgress:
    """The virtual board's supervisor messages, as file-like for VirtualBoard(log=...)."""

    def __init__(self, progress):
        self.progress = progress

    def write(self, text):
        text = text.strip()
        if text:
            self.progress(text)

    def flush(self):
        pass


def plot_grasp(records, truth, targets_mN, marks, path, offset_ms=0.0):
    """Figure like the thesis's 5.19/5.20: per finger true contact force (world), the board's estimate F_c
    and the target over time, with the grasp phases marked; duty below. ``offset_ms``: board t_ms minus
    world t*1000 (clock_offset_ms). Returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = (marks.get("grasp") or (records[0]["t_ms"] if records else 0)) / 1000.0
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    t_end = (marks.get("end") or (records[-1]["t_ms"] if records else 0)) / 1000.0
    ts = [s for s in truth if t0 - 0.5 <= s["t"] + offset_ms / 1000.0 <= t_end + 0.5]
    tt = [s["t"] + offset_ms / 1000.0 - t0 for s in ts]
    tr = [r["t_ms"] / 1000.0 - t0 for r in records]
    for i in range(3):
        ax = axes[i]
        ax.plot(tt, [s["force_n"][i] for s in ts], label="true contact force (world)", lw=1.5)
        ax.plot(tr, [r["fingers"][i]["fc_mN"] / 1000.0 for r in records], label="board estimate F_c", lw=0.8, alpha=0.8)
        ax.plot(tr, [r["fingers"][i]["target_mN"] / 1000.0 for r in records], "--", label="target", lw=1)
        ax.set_ylabel("finger %d force [N]" % (i + 1))
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(loc="upper right", fontsize=8)
    for i in range(3):
        axes[3].plot(tr, [r["fingers"][i]["duty_u16"] * 100.0 / 65535 for r in records], label="finger %d" % (i + 1))
    axes[3].set_ylabel("valve duty [%]")
    axes[3].set_xlabel("time since grasp command [s]")
    axes[3].legend(loc="upper right", fontsize=8)
    axes[3].grid(alpha=0.3)
    for name, t in marks.items():
        if t is None:
            continue
        for ax in axes:
            ax.axvline(t / 1000.0 - t0, color="grey", lw=0.6, ls=":")
        axes[0].text(t / 1000.0 - t0, axes[0].get_ylim()[1], name, fontsize=7, rotation=90, va="top")
    fig.suptitle(
        "plastic cup, targets %s N: grasp, lift 30 cm, rotate +-90 deg, release"
        % "/".join("%.1f" % (t / 1000.0) for t in targets_mN)
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
