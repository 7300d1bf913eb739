# SPDX-License-Identifier: MIT
"""The supervisor itself never hangs and never spins: VMs that ignore SIGTERM, die at once, or cannot be
started (stand-in processes via the ``launcher`` hook; no MicroPython needed)."""

import io
import os
import time

import pytest

from softhand_sim.vboard import VirtualBoard

pytestmark = pytest.mark.timeout(60)


def _board(tmp_path, argv, **kw):
    log = io.StringIO()
    b = VirtualBoard(tmp_path / "flash", launcher=lambda run_main, reason: (argv, dict(os.environ)), log=log, **kw)
    b.test_log = log
    return b


def test_stop_is_bounded_with_a_vm_that_ignores_sigterm(tmp_path):
    b = _board(tmp_path, ["sh", "-c", "trap '' TERM; echo up; while :; do sleep 1; done"])
    b.start()
    deadline = time.monotonic() + 10
    while b.vm_pid is None and time.monotonic() < deadline:
        time.sleep(0.05)
    pid = b.vm_pid
    assert pid
    b.stop()  # SIGTERM ignored -> SIGKILL after stop(timeout=5); a hang is pytest-timeout's to catch
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert not os.path.exists(b.device)  # the port is gone with the board


def test_a_vm_that_keeps_dying_is_restarted_with_back_off_and_reported(tmp_path):
    b = _board(tmp_path, ["sh", "-c", "exit 3"])
    b.start()
    time.sleep(3.0)
    b.stop()
    # restarted (power-up) each time, but backed off: not hundreds of boots in 3 s
    assert 4 <= b.boots <= 12, b.boots
    assert b.crashes == b.boots or b.crashes == b.boots - 1
    assert "VM exited unexpectedly (code 3)" in b.test_log.getvalue()


def test_a_vm_that_cannot_start_is_retried_not_silent(tmp_path):
    calls = []

    def launcher(run_main, reason):
        calls.append(reason)
        if len(calls) == 1:
            return ["sh", "-c", "exit 0"], dict(os.environ)  # "soft reset" at once
        return [str(tmp_path / "no-such-vm")], dict(os.environ)  # then the VM cannot start

    log = io.StringIO()
    b = VirtualBoard(tmp_path / "flash", launcher=launcher, log=log)
    b.start()
    time.sleep(2.5)
    b.stop()
    assert "cannot start the VM" in log.getvalue() and "retrying in 1 s" in log.getvalue()
    assert 2 <= len(calls) <= 5  # retried about once a second
