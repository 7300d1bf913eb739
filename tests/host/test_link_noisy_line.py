# SPDX-License-Identifier: MIT
"""Issue 17: a host that survives a noisy line. Random bytes (every value but 0x03, which is Ctrl-C, and
without a newline at the end, so the firmware's line reader keeps a partial garbage line) go into a
virtual board's port; the next `softhand status` must succeed at the first try, and a fresh session
without the resync newline shows what used to happen (the first command is glued to the garbage).

The virtual board: the firmware .mpy on the MicroPython VM (softhand.Hand.sim), no calibration needed.
"""

import json
import os
import random
import subprocess
import sys

import pytest
import serial

from softhand import link

pytestmark = [pytest.mark.xdist_group("noisy_line"), pytest.mark.vm]


@pytest.fixture(scope="module")
def board():
    import softhand

    h = softhand.Hand.sim(object="none", calibration=None, heapsize="512k", timeout=60)
    dev = h.port
    h.board.close()  # the tests open the port themselves
    h.board = None
    yield dev
    h.close()


def _noise(dev, rng, n):
    """Write ``n`` random bytes (never 0x03) and then ``q\\xcbz`` with pyserial, as another program or a
    noisy cable would: whatever follows the last newline stays in the firmware's reader as a partial line."""
    data = bytes(rng.choice([c for c in range(256) if c != 3]) for _ in range(n)) + b"q\xcbz"
    s = serial.Serial(dev, 115200, timeout=0.2)
    try:
        s.write(data)
        s.flush()
        s.read(65536)  # the ERR replies to any whole garbage lines
    finally:
        s.close()
    return data


def cli(dev, *args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "softhand", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, SOFTHAND_PORT=dev),
    )


@pytest.mark.timeout(200)
def test_status_succeeds_first_try_after_random_bytes(board):
    rng = random.Random(17)
    for round_ in range(4):
        n = (1, 40, 159, 600)[round_]  # short, medium, one under the line limit, overlong
        data = _noise(board, rng, n)
        p = cli(board, "status", "--json")
        print(
            "\nround %d: %d random bytes (partial line of %d bytes left), then `softhand status`: exit %d%s"
            % (
                round_,
                len(data),
                len(data) - data.rfind(b"\n") - 1,
                p.returncode,
                "" if p.returncode == 0 else "; " + p.stderr.strip(),
            )
        )
        assert p.returncode == 0, p.stderr
        st = json.loads(p.stdout)
        assert st["protocol"] == st["host_protocol"]
    # the board stayed safe: no fault from the garbage, valves closed
    assert st["state"] in ("IDLE", "FAULT") and all(f["duty_u16"] == 0 for f in st["fingers"])


@pytest.mark.timeout(120)
def test_without_resync_the_first_command_is_lost(board):
    """What the resync newline prevents (and that the noise really leaves a partial line)."""
    rng = random.Random(3)
    _noise(board, rng, 50)
    with link.Board.open(board, resync=False) as b:
        with pytest.raises(link.BoardTimeout):
            # "<garbage>hello" is one refused line: hello gets no answer; 5 s, so the refusal (the stray reply
            # checked next) is in even when a loaded machine answers slowly
            b.hello(timeout=5.0)
        assert b.stats["stray_replies"] >= 1
        print("\nwithout resync: hello unanswered; stray reply kept: %r" % list(b.other_lines)[-1])
        assert list(b.other_lines)[-1].startswith("ERR ? parse ")
        assert b.hello()["proto"] >= 1  # the line is clean again afterwards


@pytest.mark.timeout(120)
def test_garbled_reply_is_diagnosed_as_noise_not_wrong_firmware():
    """A reply the host cannot parse says what it is (LineNoise), not "run softhand deploy"."""
    from test_link_fake import _NullSerial

    b = link.Board(_NullSerial(), "fake")
    try:
        reply = ['OK hello {"proto": 1, "fw": ']  # cut short by noise
        b.send = lambda text: b._replies.put(("R", reply[0]))
        with pytest.raises(link.LineNoise) as ei:
            b.hello(timeout=1.0)
        assert "garbled" in str(ei.value) and "deploy" not in str(ei.value)
        reply[0] = "ERR ? unknown unknown command 'hello' (try hello)"  # a firmware without hello
        with pytest.raises(link.ProtocolMismatch):
            b.hello(timeout=1.0)
        reply[0] = "ERR ? unknown unknown command 'hxllo' (try hello)"  # a garbled line's answer: stray
        with pytest.raises(link.BoardTimeout):
            b.hello(timeout=0.5)
        assert b.stats["stray_replies"] == 1
    finally:
        b.close()


@pytest.mark.timeout(30)
def test_prompt_left_by_the_resync_newline_is_not_a_repl_after_soft_reboot():
    """At the REPL the resync newline draws a prompt that ends no line; the soft reboot's first line then
    completes it (">>> MPY: soft reboot"): that is the REPL being left, not the REPL again."""
    from test_link_fake import _NullSerial

    b = link.Board(_NullSerial(), "fake")
    try:
        b._feed(b"\r\n>>> ")
        assert b.at_repl()
        b._repl_seen = 0.0  # what ensure_running does before Ctrl-D
        b._feed(b"MPY: soft reboot\r\n")
        assert not b.at_repl()
        b._feed(b"Traceback (most recent call last):\r\nMemoryError: boom\r\nMicroPython v1.29.0 on x\r\n>>> ")
        assert b.at_repl() and b.boot_error == "MemoryError: boom"  # a crashing main.py still shows
    finally:
        b.close()
