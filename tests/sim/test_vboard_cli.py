# SPDX-License-Identifier: MIT
"""``softhand sim`` and ``softhand sim run`` as a user runs them (subprocesses, each bounded)."""

import json
import os
import select
import signal
import subprocess
import sys

import pytest

from test_vboard_common import mp

pytestmark = pytest.mark.timeout(120)


def _start_sim(*args):
    p = subprocess.Popen(
        [sys.executable, "-m", "softhand", "sim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    r, _, _ = select.select([p.stdout], [], [], 30)
    if not r:
        p.kill()
        raise AssertionError("softhand sim printed no device path in 30 s")
    return p, p.stdout.readline().decode().strip()


def _stop_sim(p):
    p.send_signal(signal.SIGTERM)
    try:
        return p.wait(timeout=15)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)


def test_sim_prints_device_serves_mpremote_and_stops_on_sigterm(tmp_path):
    flash = tmp_path / "flash"
    link = tmp_path / "ttySIM"
    p, dev = _start_sim(
        "--flash",
        str(flash),
        "--link",
        str(link),
        "--plant-seed",
        "3",
        "--seed",
        "4",
        "--speed",
        "2",
        "--object",
        "rigid",
    )
    try:
        assert dev.startswith("/dev/pts/") and os.path.exists(dev)
        assert os.path.realpath(link) == dev
        assert mp(dev, "eval", "21 * 2").stdout.strip() == "42"
        # the options reached the simulated world (the VM side's world object, reachable from the REPL)
        out = mp(
            dev,
            "exec",
            "import simvm_world as s; w = s.world(); "
            "print(w.plant_seed, w.seed, w.realtime, w.speed_k, w.plant.obj is not None)",
        ).stdout
        assert out.split() == ["3", "4", "True", "2000", "True"]  # an object (rigid) in reach
        (tmp_path / "keep.txt").write_text("persist me")
        mp(str(link), "fs", "cp", str(tmp_path / "keep.txt"), ":keep.txt")
    finally:
        rc = _stop_sim(p)
    err = p.stderr.read().decode()
    assert rc == 0, err
    assert "virtual board stopped" in err
    assert not os.path.exists(dev) and not os.path.lexists(link)  # port and link gone with it
    # --flash persists between runs
    p, dev = _start_sim("--flash", str(flash))
    try:
        assert mp(dev, "fs", "cat", ":keep.txt").stdout == "persist me"
    finally:
        assert _stop_sim(p) == 0


def test_sim_refuses_bad_options():
    for args in (["--object", "cake"], ["--speed", "0"]):
        p = subprocess.run([sys.executable, "-m", "softhand", "sim", *args], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and "softhand sim:" in p.stderr and not p.stdout


def test_sim_run_bad_file_is_exit_1(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for path in (bad, tmp_path / "missing.json"):
        p = subprocess.run(
            [sys.executable, "-m", "softhand", "sim", "run", str(path)], capture_output=True, text=True, timeout=60
        )
        assert p.returncode == 1 and "cannot read" in p.stderr


def test_sim_run_json_and_summary(tmp_path):
    sc = tmp_path / "empty.json"
    sc.write_text(json.dumps({"plant_seed": 1, "seed": 1, "object": {"kind": "none"}, "duration_s": 1.0, "events": []}))
    p = subprocess.run(
        [sys.executable, "-m", "softhand", "sim", "run", str(sc), "--json"], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["outcome"] == "no_object" and len(res["max_true_force_n"]) == 3
    p = subprocess.run(
        [sys.executable, "-m", "softhand", "sim", "run", str(sc)], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("outcome: no_object\n") and "true force per finger (N)" in p.stdout
