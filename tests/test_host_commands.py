# SPDX-License-Identifier: MIT
"""Every user command through the real serial path: the ``softhand`` CLI in a subprocess, pyserial on the
VirtualBoard's pty, the unmodified firmware on the MicroPython VM.

One board for the module (xdist group): the firmware is placed on its flash directly (deploy itself is
tested in tests/host/test_deploy.py), the tests run in file order: uncalibrated checks, a quick calibration (world
jig/load + a one-cycle sweep + fit + flash), grasp/monitor/set/release, the REPL case, a board reset
(watchdog) mid-recording, and last an unplug mid-recording.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from softhand import calibrate, deploy, link
from softhand.demo import check_flash_confined
from softhand.recorder import read_csv
from softhand_sim.vboard import VirtualBoard
from softhand_sim.world_client import send_event
from softhand_shared import protocol, version

pytestmark = [pytest.mark.timeout(120), pytest.mark.xdist_group("host_commands")]
# The subject here is the commands over the serial link, not the firmware's heap budget (the firmware's
# tests and tests/host/test_deploy.py's .mpy deploy check that): the VM gets room, as in test_calibrate_sim.
HEAP = os.environ.get("SOFTHAND_TEST_HEAP", "512k")


@pytest.fixture(scope="module")
def hb(tmp_path_factory):
    """(VirtualBoard, device, control fifo, tmp dir) with the firmware (.mpy) on its flash, no calibration."""
    tmp = tmp_path_factory.mktemp("hostcmd")
    flash = tmp / "flash"
    flash.mkdir()
    work = tmp / "mpy"
    work.mkdir()
    _flash_with_firmware(flash, work)
    control = tmp / "world.fifo"
    vb = VirtualBoard(flash, object="none", plant_seed=3, seed=5, control=str(control), heapsize=HEAP)
    dev = vb.start()
    check_flash_confined(dev, flash)  # calibration writes /calib.json through the board
    with link.Board.open(dev) as b:  # wait until main.py answers
        b.ensure_running(timeout=30)
    yield vb, dev, str(control), tmp
    vb.stop()


def _flash_with_firmware(flash, work):
    """The firmware as .mpy on a flash folder, laid out as deploy puts it (DESIGN "On a board's flash")."""
    board_dir, shared_dir = deploy.firmware_sources()
    opts = deploy.mpy_options(2822)  # the VM's sys.implementation._mpy (tests/host/test_deploy.py checks it)
    for remote, local in deploy.plan_files(board_dir, shared_dir, opts, work).items():
        dest = flash / remote.lstrip("/")
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(local, dest)


def cli(dev, *args, timeout=60, env=None):
    e = dict(os.environ, SOFTHAND_PORT=dev)
    e.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "softhand", *args], capture_output=True, text=True, timeout=timeout, env=e
    )


def test_status_uncalibrated(hb):
    vb, dev, _, _ = hb
    p = cli(dev, "status", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["firmware"] == version.FW_VERSION and s["protocol"] == s["host_protocol"] == protocol.PROTOCOL_VERSION
    assert s["calibration"]["valid"] is False and s["calibration"]["reason"]
    # without a valid calibration the firmware shows fault CALIB while idle (and refuses closed-loop grasps)
    assert s["state"] == "IDLE" and s["fault"]["name"] == "CALIB"
    assert [f["duty_u16"] for f in s["fingers"]] == [0, 0, 0]
    p = cli(dev, "status")
    assert p.returncode == 0 and "calibration: NOT valid" in p.stdout and "finger" in p.stdout


def test_grasp_refused_without_calibration_and_usage_errors(hb):
    vb, dev, _, _ = hb
    p = cli(dev, "grasp", "--preset", "plastic_cup")
    assert p.returncode == 1 and "refused" in p.stderr and "calib" in p.stderr
    for bad in ("0.5,0.5", "0.5,x,1", "0.5,-1,1", "nan,1,1"):
        p = cli(dev, "grasp", "--force", bad)
        assert p.returncode == 2, (bad, p.stderr)
    p = cli(dev, "grasp", "--preset", "mug")  # a name the board may hold (softhand presets): it decides
    assert p.returncode == 1 and "unknown preset mug" in p.stderr and "auto" in p.stderr
    p = cli(dev, "grasp")  # argparse: one of --preset/--force required
    assert p.returncode == 2
    p = cli(dev, "status", env={"SOFTHAND_PORT": ""})
    assert p.returncode == 2 and "SOFTHAND_PORT" in p.stderr
    p = cli("/dev/does-not-exist-softhand", "status")
    assert p.returncode == 3 and "cannot open" in p.stderr


def test_set_list_set_and_refusals(hb):
    vb, dev, _, _ = hb
    p = cli(dev, "set", "--list")
    assert p.returncode == 0 and "kp" in p.stdout and "ki" in p.stdout
    p = cli(dev, "set", "kp", "6554", "--json")
    assert p.returncode == 0 and json.loads(p.stdout) == {"kp": 6554}
    assert cli(dev, "set", "kp", "99999999").returncode == 1  # board: range
    assert cli(dev, "set", "no_such_key", "1").returncode == 1
    assert cli(dev, "set", "kp", "abc").returncode == 2  # host: not an integer, nothing sent
    assert cli(dev, "set", "caf\u00e9", "1").returncode == 2  # host: not printable ASCII, nothing sent
    p = cli(dev, "set", "--list", "--json")
    assert json.loads(p.stdout)["kp"][0] == 6554


def test_calibrate_quickly(hb):
    """Bend/force captures through world events, a one-cycle sweep, fit, flash: the board is then calibrated."""
    vb, dev, world, tmp = hb
    with link.Board.open(dev) as b:
        b.hello()
        base = calibrate.nominal_calibration("test")
        bend = calibrate.capture_bend(b, [1, 2, 3], calibrate.world_positioner(world, "bend", 0.2), base["divider_ohm"])
        fsr = calibrate.capture_force(
            b, [1, 2, 3], calibrate.world_positioner(world, "force", 0.2), base["divider_ohm"], samples=8
        )
        sens = calibrate.update_sensors(base, bend=bend, fsr=fsr)
        calibrate.flash_calibration(b, sens)
        csv = tmp / "sweep.csv"
        calibrate.record_sweep(b, "all", 1, str(csv))
        fit = calibrate.fit_file(str(csv), sensors_calib=sens, out_json=str(tmp / "calib.json"))
        assert calibrate.flash_calibration(b, fit["calibration"]) == fit["checksum"]
    p = cli(dev, "status", "--json")
    s = json.loads(p.stdout)
    assert s["calibration"]["valid"] is True and s["calibration"]["checksum"] == fit["checksum"]


def test_grasp_wait_holds_cup_then_monitor_and_release(hb):
    vb, dev, world, tmp = hb
    send_event(world, {"do": "place", "object": {"kind": "plastic_cup"}})
    p = cli(dev, "grasp", "--preset", "plastic_cup", "--wait", "--json", timeout=60)
    r = json.loads(p.stdout)
    assert p.returncode == 0 and r["outcome"] == "holding", p.stderr
    p = cli(dev, "status", "--json")
    s = json.loads(p.stdout)
    assert s["state"] == "FORCE" and [f["status"] for f in s["fingers"]] == ["HOLDING"] * 3
    for f, tgt in zip(s["fingers"], (0.5, 0.5, 1.0)):
        assert f["target_n"] == tgt and abs(f["contact_force_n"] - tgt) < 0.4
        assert 0 < f["duty_pct"] < 95
    # monitor: live view on stdout, recording every record, stats at the end
    rec = tmp / "mon.csv"
    p = cli(dev, "monitor", "--duration", "1.5", "--record", str(rec), "--rate", "100")
    assert p.returncode == 0, p.stderr
    assert "| f1" in p.stdout and "HOLDING" in p.stdout
    assert "records" in p.stderr and "0 gaps" in p.stderr and "0 crc errors" in p.stderr
    meta, rows, notes = read_csv(rec)
    assert meta["firmware"] == version.FW_VERSION and meta["calibration"] == s["calibration"]["checksum"]
    # --rate 100: one record per 10 ms of BOARD time (t_ms). How many arrive in 1.5 s of wall time depends
    # on the virtual board keeping real time (under load it falls behind: 108 rows once): not judged here
    assert 20 <= len(rows) <= 170, len(rows)
    span_ms = rows[-1]["t_ms"] - rows[0]["t_ms"]
    assert 9 * (len(rows) - 1) <= span_ms <= 11 * (len(rows) - 1), (span_ms, len(rows))
    seqs = [x["seq"] for x in rows]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert all(x["f1_status"] == protocol.STATUS_HOLDING for x in rows)
    p = cli(dev, "release", "--wait")
    assert p.returncode == 0, p.stderr
    s = json.loads(cli(dev, "status", "--json").stdout)
    assert s["state"] == "IDLE" and all(f["duty_u16"] == 0 for f in s["fingers"])
    send_event(world, {"do": "remove"})


def test_grasp_wait_reports_no_object(hb):
    """Nothing in the hand: the fingers close to max closure without contact -> NO_OBJECT, exit 1.
    max_closure is set to the sweep's top (80 %) first: beyond the calibrated angle range F_i is held at
    its edge value, and a one-cycle calibration then reads the free bend at 90 % duty as contact."""
    vb, dev, world, tmp = hb
    assert cli(dev, "set", "max_closure", "52428").returncode == 0
    assert cli(dev, "set", "ramp_ms", "50").returncode == 0  # 4x the thesis ramp: a shorter test
    try:
        p = cli(dev, "grasp", "--force", "0.5,0.5,1.0", "--wait", "--json", "--wait-timeout", "40", timeout=60)
        assert p.returncode == 1 and json.loads(p.stdout)["outcome"] == "no_object", p.stderr
        assert "no object" in p.stderr
    finally:
        cli(dev, "release", "--wait")
        cli(dev, "set", "max_closure", "58982")
        cli(dev, "set", "ramp_ms", "200")


def test_board_at_repl_is_reported_and_soft_reset_brings_it_back(hb):
    vb, dev, _, _ = hb
    with link.Board.open(dev) as b:
        b.interrupt()  # deliberately: Ctrl-C stops main.py
        time.sleep(1.0)
    p = cli(dev, "status")
    assert p.returncode == 3 and "REPL" in p.stderr and "softhand deploy" in p.stderr
    p = cli(dev, "status", "--soft-reset", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["firmware"] == version.FW_VERSION


def _wait_rows(path, proc, done, timeout=60.0):
    """Poll the recording ``path`` (flushed every 0.25 s) until ``done(rows, notes)``; fails after ``timeout`` s
    or when ``proc`` ended."""
    t0 = time.monotonic()
    while True:
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        try:
            _, rows, notes = read_csv(path)
        except (OSError, ValueError):  # not created yet, or a line being written
            rows, notes = [], []
        if rows and done(rows, notes):
            return
        assert time.monotonic() - t0 < timeout, "recording %s: %d rows, notes %s" % (path, len(rows), notes[-3:])
        time.sleep(0.2)


def _after_drop(rows):
    """Rows after the first place where seq runs backwards (a board reset), 0 if none."""
    for i in range(1, len(rows)):
        if rows[i]["seq"] < rows[i - 1]["seq"]:
            return len(rows) - i
    return 0


def test_monitor_survives_a_board_reset(hb):
    """A watchdog reset mid-recording (the world stalls the main loop for 3 s > WDT 2 s): the recording
    keeps every record, notes the reset, telemetry is re-enabled and the command exits 1 saying so."""
    vb, dev, world, tmp = hb
    rec = tmp / "reset.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "softhand", "monitor", "--record", str(rec), "--quiet", "--json"],
        env=dict(os.environ, SOFTHAND_PORT=dev),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # the stall when the file holds 60 records, Ctrl-C when 40 more came after the reset: by the
        # recording, not by the clock (a loaded machine starts the monitor and reboots the VM slowly);
        # the deadlines only bound a hang
        _wait_rows(rec, proc, lambda rows, notes: len(rows) >= 60)
        send_event(world, {"do": "stall", "s": 3.0})
        _wait_rows(rec, proc, lambda rows, notes: any("board reset" in n for n in notes) and _after_drop(rows) >= 40)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    summary = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 1, err
    assert summary["resets"] == 1 and "board resets" in err
    meta, rows, notes = read_csv(rec)
    assert len(rows) == summary["records"] and any("board reset" in n for n in notes)
    # records before and after the reset: seq restarts once; both parts continuous
    seqs = [x["seq"] for x in rows]
    drops = [i + 1 for i, (a, b) in enumerate(zip(seqs, seqs[1:])) if b < a]
    assert len(drops) == 1
    before, after = seqs[: drops[0]], seqs[drops[0] :]
    assert len(before) >= 50 and len(after) >= 30, (len(before), len(after))
    assert before == list(range(before[0], before[0] + len(before))) and after == list(
        range(after[0], after[0] + len(after))
    )


def test_commands_against_softhand_sim_process(tmp_path):
    """`softhand sim` as a user starts it (its own process, device path on stdout), then commands on it."""
    flash = tmp_path / "flash"
    (tmp_path / "mpy").mkdir()
    _flash_with_firmware(flash, tmp_path / "mpy")
    sim = subprocess.Popen(
        [sys.executable, "-m", "softhand", "sim", "--flash", str(flash), "--object", "rigid", "--heapsize", HEAP],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        dev = sim.stdout.readline().strip()
        assert dev.startswith("/dev/"), sim.stderr.read() if sim.poll() is not None else dev
        p = cli(dev, "status", "--json", "--timeout", "15")
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout)["firmware"] == version.FW_VERSION
        p = cli(dev, "monitor", "--duration", "1", "--quiet", "--json")
        r = json.loads(p.stdout)
        assert p.returncode == 0 and r["records"] > 50 and r["gaps"] == 0 and r["crc_errors"] == 0
    finally:
        sim.terminate()
        sim.communicate(timeout=20)


def test_monitor_unplugged_keeps_every_record(hb):
    """Last: the board goes away (its pty closes) mid-recording: exit 3, every record received kept."""
    vb, dev, world, tmp = hb
    rec = tmp / "unplug.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "softhand", "monitor", "--record", str(rec), "--quiet", "--json"],
        env=dict(os.environ, SOFTHAND_PORT=dev),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_rows(rec, proc, lambda rows, notes: len(rows) >= 60)  # not a fixed sleep: a slow start
        vb.stop()
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    summary = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 3 and summary["reason"].startswith(("port", "no telemetry")), err
    meta, rows, notes = read_csv(rec)
    assert len(rows) == summary["records"] == summary["rows_in_file"] > 50
