# SPDX-License-Identifier: MIT
"""The repository's firmware on a VirtualBoard, deployed and driven as on a real board: the real mpremote
copies it to a fresh flash, ``mpremote reset`` starts it, and its own serial protocol (hello, telemetry)
runs on the same device as the REPL; Ctrl-C stops it, and mpremote still gets in while it runs.
"""

import json
import re
import time

import pytest

from softhand_shared import protocol, teledecode
from test_vboard_common import ROOT, Probe, make_board, mp

pytestmark = pytest.mark.timeout(120)

# The firmware as .py source compiles on the VM at import time, which needs more heap than the board's
# budget (the heap budget is the firmware's and the VM side's tests' business, with .mpy); here the
# subject is the serial link, so the VM gets room to spare.
HEAP = "512k"


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vb_fw")
    flash = tmp / "flash"
    flash.mkdir()
    b = make_board(flash, tmp, heapsize=HEAP)
    b.start()
    try:
        dev = b.device
        # deploy with the real mpremote, as DESIGN's flash layout says
        mp(dev, "fs", "mkdir", ":lib")
        mp(
            dev,
            "fs",
            "cp",
            "-r",
            str(ROOT / "board" / "softhand_fw"),
            str(ROOT / "shared" / "softhand_shared"),
            ":lib/",
            timeout=60,
        )
        mp(dev, "fs", "cp", str(ROOT / "board" / "boot.py"), str(ROOT / "board" / "main.py"), ":")
        assert (flash / "lib" / "softhand_fw" / "app.py").read_bytes() == (
            ROOT / "board" / "softhand_fw" / "app.py"
        ).read_bytes()
        yield b
    finally:
        b.stop()


def test_firmware_protocol_on_the_same_port_then_ctrl_c(board):
    p = Probe(board.device)
    try:
        mp(board.device, "reset")  # power-up: main.py starts the firmware
        # the probe also sees mpremote's own exchange (raw REPL, raw-paste) before the firmware's lines
        text = p.read_until(b"\r\n", 20)
        while b"EV {" not in text:
            text += p.read_until(b"\r\n", 20)
        ev = json.loads(re.search(rb"EV (\{[^\r\n]*\})\r\n", text).group(1))
        assert ev["ev"] == "boot" and ev["proto"] == protocol.PROTOCOL_VERSION
        p.write(b"hello\n")
        ok = re.search(rb"OK hello (\{.*\})\r\n", p.read_until(b"}\r\n", 10))
        assert ok and json.loads(ok.group(1))["proto"] == protocol.PROTOCOL_VERSION
        p.write(b"tele 50\n")
        p.read_until(b"OK tele", 10)
        data = p.read_for(1.0)
        recs = [
            teledecode.decode_telemetry(ln) for ln in data.split(b"\n") if ln.startswith(b"T,") and ln.endswith(b"\r")
        ]
        assert len(recs) >= 10  # CRC-checked records, one after another
        seqs = [r["seq"] for r in recs]
        assert all(b == a + 1 for a, b in zip(seqs, seqs[1:])), seqs
        p.write(b"\x03")  # Ctrl-C: the firmware stops, the REPL is free
        out = p.read_until(b">>> ", 10)
        assert b"KeyboardInterrupt" in out
        p.read_for(0.3)
        assert b"T," not in p.read_for(0.5)
        p.write(b"\x04")  # friendly soft reset: the firmware starts again
        p.read_until(b"MPY: soft reboot\r\n", 10)
        p.read_until(b'"boot"', 20)
    finally:
        p.close()
    # mpremote gets in through the running firmware (its Ctrl-C) and soft-resets in raw REPL: no firmware
    t0 = time.monotonic()
    out = mp(board.device, "exec", "import softhand_fw; print('fw' in dir(softhand_fw) or 1)").stdout
    assert out.strip() in ("True", "1")
    # bounded by mp()'s own 30 s timeout; how fast mpremote gets in depends on the machine's load: printed
    print("mpremote in through the running firmware after %.1f s" % (time.monotonic() - t0))
