# SPDX-License-Identifier: MIT
"""Scenarios on the simulated hand with the host's own deploy and calibration (``softhand sim run``).

The layer above both the simulator and the host library (issue 18): softhand_sim.scenario runs a scenario
on a flash folder and knows nothing of deploy or calibration; this module gives it

- ``build_flash``: the firmware laid out as ``softhand deploy`` does (softhand.deploy.plan_files: /main.py,
  /boot.py, /lib/softhand_fw, /lib/softhand_shared; .mpy by default, as the 128 KB heap needs);
- ``calibrate_scenario``: the scenario's ``"calibration": "auto"`` (a free-space sweep of this very hand in
  the sim fitted with softhand.calibrate.fit_file, thesis 4.3: ``auto_calibration``) or ``"workflow"``
  (the user's whole calibration, softhand.workflow: ``workflow_calibration``).

``run_scenario`` here takes what softhand_sim.scenario.run_scenario takes and passes both; the scenario
file's format and the result dict are in DESIGN.md "Simulator".
"""

import shutil
import tempfile
from pathlib import Path

from softhand_sim import vmproc
from softhand_sim.scenario import (
    OBJECT_KINDS,  # noqa: F401  (the runner's API)
    ScenarioError,
    load_scenario,  # noqa: F401  (the runner's API)
    sweep_scenario,
    vm_mpy_version,
)
from softhand_sim import scenario as sim_scenario


def run_scenario(scenario, flash_dir=None, timeout_s=None, heapsize=None, workdir=None, keep_files=False):
    """softhand_sim.scenario.run_scenario with the host's flash layout and calibrations (see the module)."""
    return sim_scenario.run_scenario(
        scenario,
        flash_dir=flash_dir,
        timeout_s=timeout_s,
        heapsize=heapsize,
        workdir=workdir,
        keep_files=keep_files,
        build_flash=build_flash,
        calibrate=calibrate_scenario,
    )


def build_flash(dest, mpy=True, profile=None):
    """A flash folder laid out as ``softhand deploy`` does (softhand.deploy.plan_files); returns its Path."""
    from softhand import deploy

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    board_dir, shared_dir = vmproc.REPO_BOARD, vmproc.REPO_SHARED
    work = Path(tempfile.mkdtemp(prefix="softhand-mpy-"))
    try:
        opts = None
        if mpy:
            opts = deploy.mpy_options(vm_mpy_version())
        files = deploy.plan_files(board_dir, shared_dir, mpy_opts=opts, workdir=work)
        for remote, local in files.items():
            out = dest / remote.lstrip("/")
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(local, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if profile:
        (dest / "softhand_profile").write_text(profile + "\n")
    return dest


def calibrate_scenario(kind, sc, workdir, heapsize=None, timeout_s=300.0):
    """The scenario runner's ``calibrate`` hook: (calibration dict, info) for kind "auto" or "workflow"."""
    if kind == "workflow":
        return workflow_calibration(sc, workdir, heapsize=heapsize)
    if kind == "auto":
        return auto_calibration(sc, workdir, heapsize=heapsize, timeout_s=timeout_s)
    raise ScenarioError('unknown calibration %r (a path, an inline dict, "auto" or "workflow")' % (kind,))


def workflow_calibration(sc, workdir, heapsize=None, speed=None, cycles=None, progress=None):
    """Calibrate sc's hand with the user's whole workflow (softhand.workflow: deploy with mpremote, bend
    two-point capture on the world's jig, FSR capture with the thesis's known weights, free-space sweep, fit,
    flash) on a virtual board of the same plant_seed in REAL time (``calibration_speed``, default 1.0,
    virtual seconds per wall second; ``calibration_cycles`` sweep cycles, default 2). Unlike "auto", the
    FSR gain and the flex R0/R90 are then measured on this very hand. Returns (calibration dict, info)."""
    from softhand import workflow

    speed = float(speed or sc.get("calibration_speed", 1.0))
    cycles = int(cycles or sc.get("calibration_cycles", workflow.SWEEP_CYCLES))
    res = workflow.calibrate_virtual_hand(
        sc["plant_seed"],
        sc["seed"] + 1000003,
        workdir,
        speed=speed,
        cycles=cycles,
        heapsize=heapsize,
        profile=sc.get("profile", "pico"),
        progress=progress,
    )
    obj = res["calibration"]
    sw = res["sweep"]
    return obj, {
        "source": "workflow",
        "checksum": res["checksum"],
        "sensors": res["sensors"],
        "degrees": {k: v.get("degree") for k, v in res["fit"]["fingers"].items()},
        "sweep": {"records": sw["records"], "gaps": sw["gaps"], "crc_errors": sw["crc_errors"]},
        "seconds": res["seconds"],
        "speed": speed,
        "cycles": cycles,
        "fsr_gain": workflow.gain_errors(res, sc["plant_seed"]),
    }


def auto_calibration(sc, workdir, heapsize=None, timeout_s=300.0, cycles=2):
    """Calibrate this plant_seed's hand the way a user would (thesis 4.3): record a free-space sweep in the
    sim, write the sweep CSV (softhand.calibrate's format) and fit it with softhand.calibrate.fit_file
    (nominal sensor constants, as an uncalibrated board reports them). Returns (calibration dict, info)."""
    from softhand import calibrate

    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    swp = sweep_scenario(sc, cycles)
    r = run_scenario(swp, timeout_s=timeout_s, heapsize=heapsize)
    if r.get("error"):
        raise ScenarioError("calibration sweep failed: %s" % r["error"])
    csv = workdir / "sweep.csv"
    rows = 0
    with open(csv, "w") as out:
        out.write("# softhand calibration sweep\n# board: sim plant_seed %d\n" % sc["plant_seed"])
        out.write(",".join(calibrate.SWEEP_COLUMNS) + "\n")
        for rec in r["telemetry"].get("list", []):
            for f in range(3):
                fd = rec["fingers"][f]
                if fd["state"] != calibrate.STATE_SWEEP:
                    continue
                out.write(
                    "%d,%d,%d,%.2f,%.3f,%d,%d,%d,%d\n"
                    % (
                        rec["seq"],
                        rec["t_ms"],
                        f + 1,
                        fd["angle_cdeg"] / 100.0,
                        fd["fm_mN"] / 1000.0,
                        fd["bend_raw"],
                        fd["force_raw"],
                        fd["duty_u16"],
                        fd["press_raw"],
                    )
                )
                rows += 1
    if rows < 100:
        raise ScenarioError(
            "calibration sweep gave only %d samples (telemetry %s, console: %s)"
            % (rows, r["telemetry"]["records"], " | ".join(r["console"][-5:]))
        )
    summary = calibrate.fit_file(str(csv), out_json=str(workdir / "calib.json"))
    obj = summary["calibration"]
    return obj, {
        "source": "auto",
        "rows": rows,
        "checksum": obj.get("checksum"),
        "degrees": {k: v.get("degree") for k, v in summary["fingers"].items()},
        "sweep_speedup": r["timing"]["speedup"],
    }
