# SPDX-License-Identifier: MIT
"""Output flow like a board's USB serial: no backlog for a host that connects late, nothing lost for a
host that reads (the VM waits instead), and a VM that is never stalled by a host that went away."""

import re
import time

import pytest

from test_vboard_common import Probe, make_board, mp

pytestmark = pytest.mark.timeout(120)

FIREHOSE = "n = 0\nwhile True:\n    print('n', n)\n    n += 1\n"


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vb_out")
    flash = tmp / "flash"
    flash.mkdir()
    (flash / "main.py").write_text(FIREHOSE)
    b = make_board(flash, tmp)
    b.start()
    yield b
    b.stop()


def _numbers(data):
    return [int(x) for x in re.findall(rb"n (\d+)\r\n", data)]


def test_late_host_sees_fresh_output_then_every_line(board):
    time.sleep(1.5)  # no host: the firmware keeps running, its output goes nowhere
    p = Probe(board.device)
    try:
        a = p.read_for(0.3)
        time.sleep(0.5)  # host not reading for a while: the VM waits (back-pressure)
        b = p.read_for(1.0)
    finally:
        p.close()
    seq = _numbers(a + b)
    assert seq and seq[0] > 1000, seq[:3]  # it ran while nobody listened; no backlog
    # the lines between the first and the last one read are all there, in order
    assert seq == list(range(seq[0], seq[0] + len(seq))), "lost lines while the host was reading"
    assert len(seq) > 1000
    time.sleep(0.3)
    p = Probe(board.device)  # the VM was not left blocked by the host that went away
    try:
        again = _numbers(p.read_for(0.3))
    finally:
        p.close()
    assert again and again[0] > seq[-1]


def test_large_output_through_mpremote_is_complete(board):
    out = mp(board.device, "exec", "for i in range(20000):\n print('line', i)", timeout=60).stdout
    got = [int(x) for x in re.findall(r"line (\d+)\n", out)]
    assert got == list(range(20000))
