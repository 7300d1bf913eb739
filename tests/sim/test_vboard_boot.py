# SPDX-License-Identifier: MIT
"""Virtual board boot semantics: power-up / soft reset / hard reset, Ctrl-C, crashes, a program's own
serial protocol. Driven by a plain pyserial connection (what a host program uses) and the real mpremote.
"""

import io
import os
import signal
import time

import pytest

from test_vboard_common import Probe, make_board, mp

pytestmark = pytest.mark.timeout(120)

# main.py: logs its start, then serves a tiny line protocol on the same serial port (as the firmware
# does) and prints a tick now and then; never returns.
MAIN_PY = r"""
import sys, select, time
f = open('/log.txt', 'a'); f.write('main\n'); f.close()
print('EV {"boot": 1}')
poll = select.poll()
poll.register(sys.stdin, select.POLLIN)
line = ''
n = 0
while True:
    if poll.poll(20):
        c = sys.stdin.read(1)
        if c == '\n':
            if line == 'hello':
                print('OK hello {"proto": 1}')
            elif line == 'boom':
                undefined_in_main()
            elif line == 'reset':
                import machine
                machine.reset()
            else:
                print('ERR ? unknown ' + line)
            line = ''
        elif c != '\r':
            line += c
    n += 1
    if n % 25 == 0:
        print('tick', n)
"""
BOOT_PY = "f = open('/log.txt', 'a'); f.write('boot\\n'); f.close()\n"


def new_board(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vb_boot")
    flash = tmp / "flash"
    flash.mkdir()
    (flash / "boot.py").write_text(BOOT_PY)
    (flash / "main.py").write_text(MAIN_PY)
    log = io.StringIO()
    b = make_board(flash, tmp, log=log)
    b.start()
    b.test_log = log
    assert wait_log(b, ["boot", "main"]) == ["boot", "main"]  # power-up finished before any test
    return b


# One board for the module. Under xdist each worker has its own and runs any subset of these tests in any
# order, so every test sets up the state it starts from (run_main, probe.friendly) instead of relying on
# the test before it.
@pytest.fixture(scope="module")
def board(tmp_path_factory):
    b = new_board(tmp_path_factory)
    yield b
    b.stop()


@pytest.fixture
def fresh_board(tmp_path_factory):
    b = new_board(tmp_path_factory)
    yield b
    b.stop()


def log_lines(board):
    try:
        return (board.flash_dir / "log.txt").read_text().split()
    except FileNotFoundError:  # not written yet
        return []


def clear_log(board):
    (board.flash_dir / "log.txt").write_text("")


def wait_log(board, expect, timeout=60.0):
    # returns as soon as the log is ``expect``: the timeout only bounds a hang (a VM restart on a loaded
    # machine took more than 10 s in a full run)
    deadline = time.monotonic() + timeout
    while log_lines(board) != expect and time.monotonic() < deadline:
        time.sleep(0.05)
    return log_lines(board)


@pytest.fixture
def probe(board):
    p = Probe(board.device)
    yield p
    p.close()


def run_main(board, probe):
    """Get main.py running from a soft reset at the friendly REPL, whatever the last test left: under
    xdist any test of this module may run before another on the same board (its worker's)."""
    probe.friendly()
    probe.write(b"\x04")
    probe.read_until(b"MPY: soft reboot\r\n", 10)
    probe.read_until(b"tick", 10)


def test_power_up_runs_boot_and_main_and_the_program_protocol(fresh_board):
    board = fresh_board  # its own board: the module's may be at a REPL, its log cleared
    probe = Probe(board.device)
    assert wait_log(board, ["boot", "main"]) == ["boot", "main"]
    # main.py is running: its own line protocol works on the same port, lines end \r\n as on a board
    probe.read_until(b"tick", 10)
    probe.write(b"hello\n")
    probe.read_until(b'OK hello {"proto": 1}\r\n', 10)
    probe.write(b"what\r\n")
    probe.read_until(b"ERR ? unknown what\r\n", 10)
    assert board.mode == "friendly"
    probe.close()


def test_ctrl_c_stops_main_and_friendly_soft_reset_runs_main(board, probe):
    run_main(board, probe)  # main.py is looping forever
    probe.write(b"\x03")
    out = probe.read_until(b">>> ", 10)
    assert b"Traceback (most recent call last):\r\n" in out
    assert b"KeyboardInterrupt" in out
    probe.read_for(0.3)
    assert b"tick" not in probe.read_for(0.5)  # really stopped
    probe.write(b"6*7\r")
    probe.read_until(b"42\r\n>>> ", 5)
    clear_log(board)
    probe.write(b"\x04")  # soft reset from the friendly REPL
    probe.read_until(b"MPY: soft reboot\r\n", 10)
    probe.read_until(b"tick", 10)  # main.py runs again
    assert wait_log(board, ["boot", "main"]) == ["boot", "main"]


def test_raw_repl_soft_reset_runs_boot_not_main(board, probe):
    probe.friendly()
    clear_log(board)
    probe.write(b"\x01")
    probe.read_until(b"raw REPL; CTRL-B to exit\r\n>", 5)
    probe.write(b"\x04")
    out = probe.read_until(b"raw REPL; CTRL-B to exit\r\n>", 10)
    # exactly the sequence mpremote waits for, with no friendly banner in between
    assert out.startswith(b"OK\r\nMPY: soft reboot\r\n"), out
    assert b"MicroPython" not in out and b">>>" not in out
    assert board.mode == "raw"
    time.sleep(0.5)
    assert log_lines(board) == ["boot"]
    # still a working raw REPL, then back to friendly: main.py did not start
    probe.write(b"print(2**10)\x04")
    probe.read_until(b"OK1024\r\n\x04\x04>", 5)
    probe.write(b"\x02")
    probe.read_until(b">>> ", 5)
    assert b"tick" not in probe.read_for(0.6)
    assert log_lines(board) == ["boot"]


def test_mpremote_soft_reset_then_boot_each_time(board):
    clear_log(board)
    for _ in range(2):
        mp(board.device, "soft-reset")
    time.sleep(0.3)
    # mpremote soft-resets on connect and for the command: boot.py each time, never main.py
    lines = log_lines(board)
    assert lines and set(lines) == {"boot"} and len(lines) >= 2


def test_traceback_in_main_reads_like_micropython(board, probe):
    probe.friendly()
    probe.write(b"\x04")  # soft reset -> main.py runs
    probe.read_until(b"tick", 10)
    probe.write(b"boom\n")
    out = probe.read_until(b">>> ", 10)
    assert b"Traceback (most recent call last):\r\n" in out
    assert b'File "main.py", line ' in out
    assert b"NameError: name 'undefined_in_main' isn't defined\r\n" in out
    # only the user's frame: the VM side's boot script is C on a real board and never shows
    tb = out[out.index(b"Traceback") :]
    assert tb.count(b'  File "') == 1, tb


def test_machine_reset_from_main_is_power_up(board, probe):
    probe.friendly()
    probe.write(b"\x04")
    probe.read_until(b"tick", 10)
    clear_log(board)
    boots, crashes = board.boots, board.crashes
    probe.write(b"reset\n")  # main.py calls machine.reset()
    assert wait_log(board, ["boot", "main"]) == ["boot", "main"]
    assert board.boots == boots + 1 and board.crashes == crashes
    probe.read_until(b"tick", 10)


def test_killed_vm_is_restarted_and_reported(board, probe):
    # killed while main.py runs (a VM killed idle at its REPL comes back at that REPL without main.py,
    # issue 19, tested below): run it first, else this depended on the test before it on the worker
    run_main(board, probe)
    pid = board.vm_pid
    assert pid
    clear_log(board)
    os.kill(pid, signal.SIGKILL)
    assert wait_log(board, ["boot", "main"]) == ["boot", "main"]  # power-up semantics
    assert board.vm_pid not in (None, pid)
    assert "VM exited unexpectedly (signal 9)" in board.test_log.getvalue()
    probe.read_until(b"tick", 10)
    # and mpremote still gets in (Ctrl-C through the running main.py, raw REPL, soft reset)
    assert mp(board.device, "eval", "40 + 2").stdout.strip() == "42"


def test_vm_killed_idle_at_the_repl_comes_back_at_the_repl(board, probe):
    probe.friendly()
    pid = board.vm_pid
    clear_log(board)
    os.kill(pid, signal.SIGKILL)
    assert wait_log(board, ["boot"]) == ["boot"]
    assert board.vm_pid not in (None, pid)
    assert "VM exited unexpectedly at the friendly REPL (signal 9)" in board.test_log.getvalue()
    probe.write(b"6*7\r")
    probe.read_until(b"42\r\n>>> ", 10)
    assert log_lines(board) == ["boot"]  # main.py did not run


def test_machine_soft_reset_keeps_the_repl_mode(board, probe):
    # from a raw-REPL exec (mpremote): boot.py only, back in raw REPL
    probe.friendly()
    clear_log(board)
    p = mp(board.device, "exec", "import machine; machine.soft_reset()", check=False)
    assert p.returncode == 0, p.stdout + p.stderr
    time.sleep(0.5)
    # mpremote soft-resets on connect too: boots only, main.py never ran
    assert set(log_lines(board)) == {"boot"}
    # from the friendly REPL: main.py runs again, as on a board
    probe.friendly()
    probe.write(b"\x04")
    probe.read_until(b"tick", 10)
    clear_log(board)
    probe.write(b"\x03")
    probe.read_until(b">>> ", 10)
    probe.write(b"import machine; machine.soft_reset()\r")
    probe.read_until(b"MPY: soft reboot\r\n", 10)
    assert wait_log(board, ["boot", "main"]) == ["boot", "main"]
