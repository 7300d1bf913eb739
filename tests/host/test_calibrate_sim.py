# SPDX-License-Identifier: MIT
"""The whole calibration (thesis 4.3) against the real firmware on the simulated hand, through the real serial
path: `softhand calibrate bend`, `force`, `record`, `fit`, `flash`, `predict` via softhand.cli.main with pyserial
on the VirtualBoard's pty, the world's jig and known loads driven through its control FIFO.

Every captured value is checked against the simulated hand's own parameters (simvm_params.hand(plant_seed):
the flex sensor's R0 / R90, the FSR's gain, the internal force g(theta)), which the host never sees.
Budget: ~40 s (one VM, a one-cycle sweep of all three fingers at real-time speed).
"""

import json
import math
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from softhand import calibrate, cli, deploy, link
from softhand_sim.vboard import VirtualBoard
from softhand_shared import calib as calibmod
from vmrun import run_vm

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "host" / "softhand_sim" / "vm"))
import simvm_params  # noqa: E402  (the plant's parameters, plain Python: the test's ground truth)

pytestmark = [pytest.mark.timeout(300), pytest.mark.vm]
# Hand 2: its finger 2's FSR gain is 11.6 % off the nominal constant (simvm_params.hand(2)), so the gain
# check below fails when the force calibration is skipped (asserted in the test itself).
PLANT_SEED = 2
FSR_GAIN_TOL = 0.07
BEND_TOL = 0.005
# The subject here is calibration over the serial link, not the firmware's heap budget (that is the
# firmware's and the VM side's tests' business): the VM gets room to spare, as in test_vboard_firmware.
HEAP = os.environ.get("SOFTHAND_TEST_HEAP", "512k")


def _install_firmware(flash, work):
    """Lay the firmware out on the flash folder exactly as `softhand deploy --mpy` places it (deploy.plan_files:
    /boot.py, /main.py, /lib/<packages> compiled by mpy-cross for the VM's .mpy version), without mpremote:
    deploying is not what these tests are about, and .mpy modules fit the firmware in a board-sized heap."""
    mpy = int(run_vm("import sys; print(sys.implementation._mpy)", timeout=30).strip())
    files = deploy.plan_files(*deploy.firmware_sources(), mpy_opts=deploy.mpy_options(mpy), workdir=work)
    for remote, local in files.items():
        dst = flash / remote.lstrip("/")
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(local, dst)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("calsim")
    flash = d / "flash"
    flash.mkdir()
    _install_firmware(flash, d / "mpy")
    ctl = d / "world.fifo"
    vb = VirtualBoard(flash_dir=flash, object="none", plant_seed=PLANT_SEED, seed=3, control=str(ctl), heapsize=HEAP)
    dev = vb.start()
    try:
        with link.Board.open(dev) as b:
            b.ensure_running(timeout=30)
        yield {"dev": dev, "world": str(ctl), "dir": d, "flash": flash}
    finally:
        vb.stop()


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def true_internal_n(prm, theta_deg):
    """The plant's internal force g(theta) (simvm_plant.Finger.internal_n) times the FSR's part gain."""
    th = np.maximum(np.asarray(theta_deg, dtype=float), 0.0)
    g = prm["internal_g_n"] * (th / 120.0) ** prm["internal_p"] + prm["internal_bump_n"] * np.sin(
        math.pi * th / prm["internal_bump_w_deg"]
    )
    return np.maximum(g, 0.0)


def test_full_calibration_on_the_simulated_hand(sim, capsys):
    hand = simvm_params.hand(PLANT_SEED)
    d, dev, world = sim["dir"], sim["dev"], sim["world"]

    # 1. bend: the jig holds each finger flat, then at 90 deg (thesis fig. 3.2's two reference points)
    code, out, err = run_cli(
        capsys,
        "calibrate",
        "bend",
        "--port",
        dev,
        "--world",
        world,
        "--settle",
        "0.3",
        "-o",
        str(d / "bend.json"),
        "--flash",
        "--json",
    )
    assert code == 0, err
    bend = json.loads(out)
    # the jig's captures (means of 5 `raw` readings) were within 0.15 % of the plant's R0 / R90 in 18 finger
    # captures of this hand; the nominal 30 k / 70 k are 2.3-6.4 % / 1.6-1.7 % off, so 0.5 % tells them apart
    nom_bend = [f["bend"] for f in calibrate.nominal_calibration()["fingers"]]
    for prm in hand:
        got = bend["bend"][str(prm["finger"])]
        r90 = prm["r0_ohm"] * (1.0 + prm["flex_s_per_deg"] * 90.0)
        assert got["r0_ohm"] == pytest.approx(prm["r0_ohm"], rel=BEND_TOL)
        assert got["r90_ohm"] == pytest.approx(r90, rel=BEND_TOL)
        # the check can fail: the nominal constants (bend calibration skipped) would fail it on every finger
        nb = nom_bend[prm["finger"] - 1]
        assert abs(nb["r0_ohm"] - prm["r0_ohm"]) > BEND_TOL * prm["r0_ohm"] or abs(nb["r90_ohm"] - r90) > BEND_TOL * r90
    assert bend["flashed"] == bend["checksum"]

    # 2. force: known loads on each (flat) finger's FSR; the thesis's 108.2 g battery, once and twice
    code, out, err = run_cli(
        capsys, "calibrate", "force", "--port", dev, "--world", world, "-o", str(d / "force.json"), "--flash", "--json"
    )
    assert code == 0, err
    force = json.loads(out)
    nominal = [f["fsr"]["mN_per_uS_q8"] / 256.0 for f in calibrate.nominal_calibration()["fingers"]]
    nominal_passes = True
    for prm in hand:
        got = force["fsr"][str(prm["finger"])]
        # plant: G_uS = 80 uS/N * part gain * F -> F_m = G / (80 * gain): 12.5 mN/uS / gain
        want_mN_per_uS = 1000.0 / (simvm_params.FSR_US_PER_N * prm["fsr_gain"])
        # two loads, each a mean of 100 readings (calibrate.FORCE_SAMPLES, ~1 s) of an FSR with ~15 % noise
        # (thesis 5.1.3: 16 g on 108 g) correlated over ~20 ms, plus hysteresis and its turn-on: measured
        # within 5.6 % in 18 finger captures on this hand (2.3 % sigma), so 7 % is the slope's ~3 sigma
        err = abs(got["mN_per_uS_q8"] / 256.0 - want_mN_per_uS) / want_mN_per_uS
        # (stderr: this test reads the CLI's JSON from stdout through capsys)
        print(
            "finger %d: FSR gain %.3f mN/uS, true %.3f (%.1f %% off; nominal %.1f %% off)"
            % (
                prm["finger"],
                got["mN_per_uS_q8"] / 256.0,
                want_mN_per_uS,
                100 * err,
                100 * abs(nominal[prm["finger"] - 1] - want_mN_per_uS) / want_mN_per_uS,
            ),
            file=sys.stderr,
        )
        assert err <= FSR_GAIN_TOL, (prm["finger"], err)
        nominal_passes &= abs(nominal[prm["finger"] - 1] - want_mN_per_uS) <= FSR_GAIN_TOL * want_mN_per_uS
        # the unloaded FSR: its leak plus what the jig's bend left in its memory (hysteresis, 3 s): < 50 mN
        assert abs(got["offset_uS"]) * want_mN_per_uS <= 50, got
    # the check can fail: with the nominal constant (calibration skipped) it would
    assert not nominal_passes
    fcal = calibmod.loads((d / "force.json").read_text())[0]
    assert [f["bend"] for f in fcal["fingers"]] == [
        {"r0_ohm": v["r0_ohm"], "r90_ohm": v["r90_ohm"]} for _, v in sorted(bend["bend"].items())
    ]

    # 3. record the free-space sweep of all fingers
    csv = d / "sweep.csv"
    code, out, err = run_cli(
        capsys, "calibrate", "record", "--port", dev, "--finger", "all", "--cycles", "1", "-o", str(csv), "--json"
    )
    assert code == 0, err
    rec = json.loads(out)
    assert rec["gaps"] == 0 and rec["crc_errors"] == 0
    assert all(n > 300 for n in rec["rows"].values()), rec  # ~10 s of 100 Hz telemetry per finger
    head = [l for l in csv.read_text().splitlines() if l.startswith("#")]
    assert "# calibration: %s" % force["checksum"] in head

    # 4. fit (the bend/FSR values from the recorded calibration in force), with figures
    cal = d / "calib.json"
    code, out, err = run_cli(capsys, "calibrate", "fit", str(csv), "-o", str(cal), "--plot", str(d / "png"), "--json")
    assert code == 0, err
    fit = json.loads(out)
    assert fit["base"] == "calibration recorded in the CSV header"
    for k, f in fit["fingers"].items():
        assert len(f["bic"]) == 10 and 1 <= f["degree"] <= 10 and f["r2"] > 0.9
        assert f["max_quantization_error_n"] <= 0.001
        assert f["angle_max_deg"] > 60
        # the sweep vents at its top: the finger's collapse is left out of the quasi-static fit
        assert f["fast_samples_excluded"]["samples"] > 10
    assert sorted(p.name for p in (d / "png").iterdir()) == ["bic.png", "fits.png", "residuals.png"]

    # 5. flash it; the board validates, stores and reports the same checksum
    code, out, err = run_cli(capsys, "calibrate", "flash", str(cal), "--port", dev, "--json")
    assert code == 0, err
    obj = calibmod.loads(cal.read_text())[0]
    assert json.loads(out)["checksum"] == obj["checksum"]
    with link.Board.open(dev) as b:
        b.ensure_running()
        show = b.command("calib show")
    assert show["valid"] and show["calibration"]["checksum"] == obj["checksum"]
    assert (sim["flash"] / "calib.json").exists()

    # 6. predict: the fitted F_i against the plant's true internal force over the swept angles
    top = min(f["angle_max_deg"] for f in fit["fingers"].values())
    angles = [float(a) for a in np.linspace(5.0, top - 5.0, 12)]
    code, out, err = run_cli(
        capsys, "calibrate", "predict", str(cal), "--json", "--angles", ",".join("%.1f" % a for a in angles)
    )
    assert code == 0, err
    pred = json.loads(out)
    for prm in hand:
        p = np.array(pred[str(prm["finger"])])
        truth = true_internal_n(prm, [round(a, 1) for a in angles])
        # within the FSR's noise plus its ~10 % hysteresis (the fit averages loading and unloading)
        err_n = np.abs(p - truth)
        assert err_n.max() < 0.15 + 0.1 * truth.max(), (prm["finger"], err_n.max())
