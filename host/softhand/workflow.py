# SPDX-License-Identifier: MIT
"""The calibration workflow a user runs on a new hand, as ONE library function (thesis 4.3, 5.1).

``softhand demo``, ``tools/bench.py`` and scenarios with ``"calibration": "workflow"``
(softhand_sim.scenario) all calibrate through here, so a figure measured by the bench is a figure of a
hand calibrated the way a user calibrates it:

1. deploy the firmware (``softhand deploy`` machinery: the real mpremote, .mpy) and start it;
2. bend two-point capture: the finger held flat and at 90 degrees (thesis eq. 3.3, fig. 3.2);
3. force capture with known weights (issue 14): the FSRs rest unloaded, then one 108.2 g battery (the thesis's,
   5.1.3), four of them held 20 s, one again; fitted per finger to the FSR's conductance-force line
   (F_m = (G - offset) * gain) with its creep (logarithmic in the time under load) and unloading hysteresis
   (softhand.fit.fit_fsr_history), written as calibration version 2's "est" block;
4. flash those sensor constants, then the free-space sweep of every finger (+2 % duty every 200 ms,
   thesis 4.3) recorded over the host link;
5. fit per finger (BIC over degrees 1-10 with the plausibility check, thesis 3.3.2 / eq. 3.12) with the
   captured sensor constants, and flash the result (the board checks it and reports its checksum).

``calibrate_hand(board, prepare_bend, prepare_force, ...)`` is steps 2-5 on any open
``softhand.link.Board``: ``prepare_*`` put the finger at an angle / a load on its FSR (a prompt for a
person, the world's jig and weights in the simulator: ``softhand.calibrate.world_positioner``).
``prepare_board(dev, flash_dir)`` is step 1 on a virtual board. ``calibrate_virtual_hand(plant_seed, ...)``
runs the whole workflow on a fresh virtual board of that hand and stops it.
"""

import shutil
import sys
import tempfile
import time
from pathlib import Path

SWEEP_CYCLES = 2  # the demo's (and a user's) default; --quick runs 1
FORCE_SAMPLES = None  # `raw` readings per load point: None = softhand.calibrate.FORCE_SAMPLES (a user's default)
FORCE_SAMPLES_QUICK = 20  # --quick (tests): fewer, the gain is then noisier
SETTLE_S = 0.3  # virtual seconds the sensors settle after a jig / load event
FORCE_HOLD_S_QUICK = 6.0  # --quick: a shorter timed FSR hold (creep and hysteresis less well identified)
FORCE_REST_S_QUICK = 3.0


class WorkflowError(Exception):
    pass


def check_flash_confined(dev, flash_dir, timeout=30.0):
    """Raise WorkflowError unless the virtual board on ``dev`` sees ``flash_dir`` as its "/".

    Deploy and calibration write /main.py, /lib/..., /calib.json through the board: on a simulator whose
    flash mount failed they would land in the host's own root. A marker file written here must show up in
    the board's ``os.listdir('/')``.
    """
    import secrets
    from softhand import deploy

    marker = ".softhand-flash-%s" % secrets.token_hex(4)
    path = Path(flash_dir) / marker
    path.write_text("")
    try:
        out = deploy.Mpremote(dev).run(
            ["exec", "import os; print('CONFINED', %r in os.listdir('/'))" % marker],
            timeout=timeout,
            what="checking the flash mount",
        )
    finally:
        path.unlink()
    if "CONFINED True" not in out:
        raise WorkflowError(
            "the virtual board's / is not its flash folder %s (the simulator's flash mount "
            "failed?): refusing to write to it (board said: %r)" % (flash_dir, out.strip()[-200:])
        )


def prepare_board(dev, flash_dir=None, profile="pico", progress=None):
    """Step 1: deploy the firmware as .mpy with the real mpremote and restart it; returns the deploy summary.
    With ``flash_dir`` (a virtual board) it first checks the board's / is that folder."""
    from softhand import deploy

    progress = progress or (lambda msg: None)
    if flash_dir is not None:
        check_flash_confined(dev, flash_dir)
    # .mpy: the board then need not compile ~150 KB of source in its 128 KB heap (as on a real Pico)
    dep = deploy.deploy(dev, mpy=True, profile=profile, progress=lambda m: progress("deploy: " + m))
    out = {k: dep[k] for k in ("seconds", "bytes", "mpy_version", "arch", "firmware")}
    out["files"] = len(dep["copied"])
    return out


def calibrate_hand(
    board,
    prepare_bend,
    prepare_force,
    out_dir,
    cycles=SWEEP_CYCLES,
    force_samples=FORCE_SAMPLES,
    board_name="virtual pico",
    plot_dir=None,
    progress=None,
    hold_s=None,
    rest_s=None,
):
    """Steps 2-5 on an open, running ``softhand.link.Board``; writes sweep.csv and calib.json in out_dir.

    Returns {"calibration": the flashed calibration dict, "checksum": the board's, "sensors": per finger
    bend R0/R90 and FSR gain/offset, "fit": softhand.calibrate.fit_file's summary, "sweep": record_sweep's}.
    Raises softhand.calibrate.CalibrateError / softhand.link.LinkError.
    """
    from softhand import calibrate

    progress = progress or (lambda msg: None)
    hold_s = calibrate.FORCE_HOLD_S if hold_s is None else hold_s
    rest_s = calibrate.FORCE_REST_S if rest_s is None else rest_s
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = calibrate.nominal_calibration(board_name)
    div = base["divider_ohm"]
    progress("calibrating bend sensors (jig at 0 and 90 deg)")
    bend = calibrate.capture_bend(board, [1, 2, 3], prepare_bend, div)
    if hold_s:
        progress(
            "calibrating FSRs: rest, %g g, %g g held %g s, %g g (gain, creep, hysteresis)"
            % (calibrate.HISTORY_WEIGHTS_G + (hold_s, calibrate.HISTORY_WEIGHTS_G[0]))
        )
        fsr = calibrate.capture_force(
            board,
            [1, 2, 3],
            prepare_force,
            div,
            weights_g=calibrate.HISTORY_WEIGHTS_G,
            samples=force_samples or calibrate.FORCE_SAMPLES,
            hold_s=hold_s,
            rest_s=rest_s,
            progress=progress,
        )
    else:
        progress("calibrating FSRs (no load, 108.2 g, 216.4 g)")
        fsr = calibrate.capture_force(
            board, [1, 2, 3], prepare_force, div, samples=force_samples or calibrate.FORCE_SAMPLES
        )
    sensors_cal = calibrate.update_sensors(base, bend=bend, fsr=fsr)
    calibrate.flash_calibration(board, sensors_cal)
    sensors = {
        str(f): {
            "r0_ohm": int(bend[f][0]),
            "r90_ohm": int(bend[f][1]),
            "fsr_mN_per_uS_q8": fsr[f][0],
            "fsr_offset_uS": fsr[f][1],
        }
        for f in (1, 2, 3)
    }
    progress("calibration sweep, %d cycle(s) on every finger" % cycles)
    sweep_csv = out / "sweep.csv"
    sw = calibrate.record_sweep(board, "all", cycles, str(sweep_csv), progress=_coarse_progress(progress))
    progress("fitting (BIC over degrees 1-10, plausibility check)")
    fit = calibrate.fit_file(
        str(sweep_csv),
        sensors_calib=sensors_cal,
        out_json=str(out / "calib.json"),
        plot_dir=str(plot_dir) if plot_dir else None,
    )
    cal = fit["calibration"]
    got = calibrate.flash_calibration(board, cal)
    progress("calibration %s flashed" % got)
    return {
        "calibration": cal,
        "checksum": got,
        "sensors": sensors,
        "fit": fit,
        "sweep": sw,
        "nominal": {"fsr_mN_per_uS_q8": [f["fsr"]["mN_per_uS_q8"] for f in base["fingers"]]},
    }


def calibrate_virtual_hand(
    plant_seed,
    seed,
    out_dir,
    speed=1.0,
    cycles=SWEEP_CYCLES,
    quick=False,
    heapsize=None,
    profile="pico",
    progress=None,
    keep_flash=False,
):
    """The whole workflow (deploy, bend, force, sweep, fit, flash) on a fresh virtual board of the hand
    ``plant_seed`` (noise ``seed``), at ``speed`` virtual seconds per wall second. Returns calibrate_hand's
    dict plus "deploy", "seconds", "plant_seed", "seed"."""
    from softhand import calibrate, link
    from softhand_sim.vboard import VirtualBoard

    progress = progress or (lambda msg: None)
    t0 = time.monotonic()
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="softhand-wf-"))
    flash = work / "flash"
    control = work / "world.fifo"
    log = open(out / "vboard.log", "w")
    vb = VirtualBoard(
        flash,
        profile=profile,
        object="none",
        plant_seed=plant_seed,
        seed=seed,
        speed=speed,
        control=str(control),
        heapsize=heapsize,
        log=log,
    )
    try:
        dev = vb.start()
        dep = prepare_board(dev, flash, profile=profile, progress=progress)
        with link.Board.open(dev) as b:
            b.ensure_running()
            world = str(control)
            res = calibrate_hand(
                b,
                calibrate.world_positioner(world, "bend", SETTLE_S / speed),
                calibrate.world_positioner(world, "force", SETTLE_S / speed),
                out,
                cycles=cycles,
                force_samples=FORCE_SAMPLES_QUICK if quick else FORCE_SAMPLES,
                progress=progress,
                hold_s=FORCE_HOLD_S_QUICK if quick else None,
                rest_s=FORCE_REST_S_QUICK if quick else None,
            )
    finally:
        vb.stop()
        log.close()
        if keep_flash:
            progress("flash kept in %s" % flash)
        else:
            shutil.rmtree(work, ignore_errors=True)
    res.update(deploy=dep, seconds=round(time.monotonic() - t0, 1), plant_seed=plant_seed, seed=seed, speed=speed)
    return res


def sim_truth(plant_seed):
    """The simulated hand's own sensor constants (simvm_params.hand), which no user sees: per finger the
    FSR's true mN per uS (the plant: G_uS = FSR_US_PER_N * part gain * F) and the flex R0 / R90."""
    vm_dir = str(Path(__file__).resolve().parents[1] / "softhand_sim" / "vm")
    if vm_dir not in sys.path:
        sys.path.insert(0, vm_dir)
    import simvm_params

    out = []
    for prm in simvm_params.hand(plant_seed):
        out.append(
            {
                "finger": prm["finger"],
                "fsr_gain": prm["fsr_gain"],
                "fsr_mN_per_uS": 1000.0 / (simvm_params.FSR_US_PER_N * prm["fsr_gain"]),
                "r0_ohm": prm["r0_ohm"],
                "r90_ohm": prm["r0_ohm"] * (1.0 + prm["flex_s_per_deg"] * 90.0),
            }
        )
    return out


def gain_errors(result, plant_seed):
    """Per finger: calibrated and nominal FSR gain (mN/uS) against the simulator's truth, errors in %."""
    rows = []
    for t, nom in zip(sim_truth(plant_seed), result["nominal"]["fsr_mN_per_uS_q8"]):
        cal = result["sensors"][str(t["finger"])]["fsr_mN_per_uS_q8"] / 256.0
        rows.append(
            {
                "finger": t["finger"],
                "true_mN_per_uS": t["fsr_mN_per_uS"],
                "calibrated_mN_per_uS": cal,
                "nominal_mN_per_uS": nom / 256.0,
                "calibrated_err_pct": 100.0 * (cal - t["fsr_mN_per_uS"]) / t["fsr_mN_per_uS"],
                "nominal_err_pct": 100.0 * (nom / 256.0 - t["fsr_mN_per_uS"]) / t["fsr_mN_per_uS"],
            }
        )
    return rows


def _coarse_progress(progress):
    """A record_sweep progress callback that reports every 20 % (readable in a log, no redrawn bar)."""
    last = [-1]

    def show(frac, rows):
        step = int(frac * 5)
        if step > last[0]:
            last[0] = step
            progress("sweep %3d %%, %d rows" % (int(frac * 100), rows))

    return show
