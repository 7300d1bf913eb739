# SPDX-License-Identifier: MIT
"""First-run guidance (issue 20) as a newcomer meets it: the ``softhand`` CLI in a subprocess against a
VirtualBoard (the unmodified firmware on the MicroPython VM) that has no calibration, and the live monitor
on a pseudo-terminal. Every refusal's message names the command to run next."""

import json
import os
import pty
import re
import select
import signal
import struct
import sys
import time

import pytest

from softhand import link
from softhand.demo import check_flash_confined
from softhand_sim.vboard import VirtualBoard
from test_host_commands import HEAP, _flash_with_firmware, cli

pytestmark = [pytest.mark.timeout(180), pytest.mark.xdist_group("hints_cli")]


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """(VirtualBoard, device): firmware on its flash, no calibration."""
    tmp = tmp_path_factory.mktemp("hints")
    flash = tmp / "flash"
    flash.mkdir()
    (tmp / "mpy").mkdir()
    _flash_with_firmware(flash, tmp / "mpy")
    vb = VirtualBoard(flash, object="none", plant_seed=2, seed=3, heapsize=HEAP)
    dev = vb.start()
    check_flash_confined(dev, flash)
    with link.Board.open(dev) as b:
        try:
            b.ensure_running(timeout=30)
        except link.LinkError:  # a VM starting on a loaded machine: one more soft reset
            b.ensure_running(timeout=60, force_reset=True)
    yield vb, dev
    vb.stop()


def test_status_without_calibration_names_the_next_commands(board):
    _, dev = board
    p = cli(dev, "status")
    assert p.returncode == 0, p.stderr
    assert "fault: CALIB (no valid calibration: /calib.json missing)" in p.stdout
    # the board is the simulated hand (a pty): the demo, and this board's own calibration steps
    assert "next (simulated hand)" in p.stdout and "softhand demo" in p.stdout
    assert "softhand calibrate bend --world FIFO" in p.stdout and "softhand calibrate flash calib.json" in p.stdout
    p = cli(dev, "status", "--json")
    s = json.loads(p.stdout)
    assert s["calibration"]["valid"] is False and any(c.startswith("softhand demo") for c in s["next"])


def test_refused_grasp_names_the_next_command(board):
    _, dev = board
    p = cli(dev, "grasp", "--preset", "plastic_cup")
    assert p.returncode == 1 and "refused" in p.stderr and "(calib)" in p.stderr
    assert "softhand demo" in p.stderr and "softhand calibrate fit" in p.stderr


def test_clear_exists_and_says_calib_remains(board):
    _, dev = board
    p = cli(dev, "clear")
    assert p.returncode == 0, p.stderr
    assert "no fault was latched" in p.stderr and "no valid calibration" in p.stderr and "softhand demo" in p.stderr


def test_latched_fault_names_clear_and_clear_clears_it(board):
    """A real latched fault: a manual duty held open past max_inflate_ms (INFLATION_TIME on finger 1)."""
    _, dev = board
    with link.Board.open(dev) as b:
        b.hello()
        old = b.command("get max_inflate_ms")["max_inflate_ms"]
        b.command("set max_inflate_ms 200")
        try:
            b.command("duty 1 30000")
            deadline = time.monotonic() + 10
            while b.command("status")["fault"] != "INFLATION_TIME" and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            b.command("set max_inflate_ms %d" % old)
    p = cli(dev, "status")
    assert "fault: INFLATION_TIME (" in p.stdout and "on finger 1" in p.stdout, p.stdout
    assert "softhand clear" in p.stdout and "softhand demo" in p.stdout  # both steps
    p = cli(dev, "release", "--wait")
    assert p.returncode == 1 and "fault INFLATION_TIME is latched" in p.stderr and "softhand clear" in p.stderr
    p = cli(dev, "clear", "--json")
    assert p.returncode == 0 and json.loads(p.stdout)["cleared"] == "INFLATION_TIME", p.stderr
    assert json.loads(cli(dev, "status", "--json").stdout)["fault"]["name"] == "CALIB"  # no calibration still


def test_plain_monitor_prints_lines_and_the_hint(board):
    _, dev = board
    p = cli(dev, "monitor", "--duration", "1", "--plain")
    assert p.returncode == 0, p.stderr
    assert re.search(r"^#\d+ +IDLE +FAULT CALIB", p.stdout, re.M) and "\x1b[" not in p.stdout
    assert "softhand demo" in p.stderr and "done: " in p.stderr


def _run_in_pty(args, cols, seconds, env, until=None):
    """Run the CLI on a pseudo-terminal ``cols`` wide for ``seconds`` and until ``until(output so far)``
    (a loaded machine starts the CLI slowly: at most 90 s more), then Ctrl-C; -> (output, exit code)."""
    pid, fd = pty.fork()
    if pid == 0:  # child: the pty's size, then the CLI
        import fcntl
        import termios

        fcntl.ioctl(0, termios.TIOCSWINSZ, struct.pack("HHHH", 30, cols, 0, 0))
        os.execve(sys.executable, [sys.executable, "-m", "softhand", *args], env)
    out = b""
    t0 = time.monotonic()
    t_sent = None
    while t_sent is None or time.monotonic() - t_sent < 30:
        waited = time.monotonic() - t0
        if t_sent is None and waited > seconds and (until is None or until(out) or waited > seconds + 90):
            os.kill(pid, signal.SIGINT)
            t_sent = time.monotonic()
        r, _, _ = select.select([fd], [], [], 0.1)
        if r:
            try:
                d = os.read(fd, 65536)
            except OSError:
                break
            if not d:
                break
            out += d
    t1 = time.monotonic()
    while True:  # bounded: a CLI that ignored Ctrl-C must not hang the suite
        done, status = os.waitpid(pid, os.WNOHANG)  # (and must not keep the board's port locked for the next test)
        if done:
            break
        if time.monotonic() - t1 > 15:
            os.kill(pid, signal.SIGKILL)
            _, status = os.waitpid(pid, 0)
            break
        time.sleep(0.1)
    os.close(fd)
    return out.decode("utf-8", "replace"), os.waitstatus_to_exitcode(status)


def test_monitor_on_a_terminal_is_the_live_view(board):
    _, dev = board
    env = dict(os.environ, SOFTHAND_PORT=dev, TERM="xterm-256color")
    # Ctrl-C after 4 s and once the view was drawn twice (its record counter line), however slow the start
    out, rc = _run_in_pty(["monitor"], 100, 4.0, env, until=lambda out: out.count(b"records ") >= 2)
    assert rc == 0, out[-2000:]
    assert "\x1b[1A" in out and "\x1b[2K" in out  # redrawn in place
    plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", out)
    assert "softhand monitor %s" % dev in plain and "simulated" in plain
    assert "fault: CALIB (no valid calibration: /calib.json missing)" in plain
    assert "next: softhand demo" in plain and "stopped by Ctrl-C:" in plain
    assert re.search(r"rate \d+\.\d/s \(asked 100\)", plain)
    view = plain[plain.index("softhand monitor /dev") :]
    for line in view.splitlines():
        assert len(line.rstrip("\r")) <= 100, line


def test_board_at_the_repl_names_soft_reset(board):
    _, dev = board
    with link.Board.open(dev) as b:
        b.interrupt()  # deliberately: Ctrl-C stops main.py
        time.sleep(1.0)
    p = cli(dev, "grasp", "--preset", "plastic_cup")
    assert p.returncode == 3 and "REPL" in p.stderr and "softhand grasp --soft-reset" in p.stderr
    p = cli(dev, "status", "--soft-reset")
    assert p.returncode == 0, p.stderr
