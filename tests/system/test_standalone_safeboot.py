# SPDX-License-Identifier: MIT
"""Issue 5, safe boot on the simulated hand: the button held while the board powers up skips the
controller, the valves stay vented and the REPL answers (the deployed firmware, on a VirtualBoard).
The control case, with the button up, shows the same board starting the controller."""

import time

import pytest
import serial

from softhand import scenario_runner as scenario
from softhand_sim.vboard import VirtualBoard

pytestmark = [pytest.mark.vm, pytest.mark.timeout(120)]


_pending = {}  # port -> bytes read past the last token (a later token may already be in them)


def _read_until(s, token, timeout=20.0):
    """Bytes up to and including ``token``; what came after it in the same read is kept for the next call."""
    buf = _pending.pop(id(s), b"")
    end = time.monotonic() + timeout
    while True:
        if token in buf:
            i = buf.index(token) + len(token)
            _pending[id(s)] = buf[i:]
            return buf[:i]
        if time.monotonic() >= end:
            break
        buf += s.read(256)
    raise AssertionError("no %r in %r" % (token, buf[-400:]))


@pytest.mark.parametrize("held_s", [3.0, 0.0])
def test_button_held_at_power_up_skips_the_controller(tmp_path, held_s):
    flash = scenario.build_flash(tmp_path / "flash")  # the firmware as `softhand deploy --mpy` lays it out
    extra = {"button_held_s": held_s} if held_s else None
    with VirtualBoard(flash, extra_config=extra) as b:
        dev = b.start()
        with serial.Serial(dev, 115200, timeout=0.2) as s:
            _pending.clear()
            # power-cycle with the host listening, so the boot output is seen
            s.write(b"\r\x03\x03")
            time.sleep(0.5)
            s.write(b"import machine; machine.reset()\r")
            if held_s:
                out = _read_until(s, b"safe boot")
                out += _read_until(s, b">>> ")
                assert b'"ev": "boot"' not in out and b"OK" not in out, out  # the controller never started
                s.write(b"import simvm_world; print('duty', list(simvm_world.world().duty))\r")
                out = _read_until(s, b"duty [")
                if b"]" not in out.split(b"duty [")[-1]:
                    out += _read_until(s, b"]")
                assert b"duty [0, 0, 0]" in out, out  # valves vented
                s.write(b"print(6 * 7)\r")
                assert b"42" in _read_until(s, b"42")  # the REPL is free
            else:
                out = _read_until(s, b'"ev": "boot"')  # the controller starts at power-up
                assert b"safe boot" not in out
                got = b""
                for _ in range(4):  # as a host does: ask until it answers
                    s.write(b"hello\n")
                    try:
                        got = _read_until(s, b"OK hello", timeout=5.0)
                        break
                    except AssertionError as e:
                        got = str(e).encode()
                assert b"OK hello" in got, got
