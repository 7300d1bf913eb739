# SPDX-License-Identifier: MIT
"""Shared helpers for the virtual-board tests (no tests here): the real mpremote with a timeout, a raw
serial probe with deadlines, and a board factory (the product VM side: vmproc + vm/simvm_boot.py).
"""

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
MPREMOTE = str(VENV_BIN / "mpremote")
MICROPYTHON = str(VENV_BIN / "micropython")

# duration of every mpremote command the tests ran (for the report)
TIMINGS = []


def make_board(flash_dir, tmp_dir=None, **kw):
    """A VirtualBoard on ``flash_dir`` with the product VM side (softhand_sim.vmproc, vm/simvm_boot.py)."""
    from softhand_sim.vboard import VirtualBoard

    return VirtualBoard(flash_dir, **kw)


def mp(dev, *args, timeout=30, check=True, cwd=None):
    """Run the real mpremote against ``dev``; returns CompletedProcess (text). Always bounded."""
    t0 = time.monotonic()
    p = subprocess.run([MPREMOTE, "connect", dev, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)
    TIMINGS.append((" ".join(args), time.monotonic() - t0))
    if check and p.returncode != 0:
        raise AssertionError(
            "mpremote %s -> %d\nstdout: %s\nstderr: %s" % (" ".join(args), p.returncode, p.stdout, p.stderr)
        )
    return p


class Probe:
    """A plain serial connection to the board (pyserial, as a host program would use), with deadlines."""

    def __init__(self, dev):
        import serial

        self.s = serial.Serial(dev, 115200, timeout=0.05)
        self.buf = b""

    def write(self, b):
        self.s.write(b)

    def read_until(self, pattern, timeout=10.0):
        """Read until ``pattern`` (bytes) appears; returns all bytes read up to and including it."""
        deadline = time.monotonic() + timeout
        while pattern not in self.buf:
            if time.monotonic() > deadline:
                raise AssertionError("timeout waiting for %r; got %r" % (pattern, self.buf[-800:]))
            self.buf += self.s.read(4096)
        i = self.buf.index(pattern) + len(pattern)
        out, self.buf = self.buf[:i], self.buf[i:]
        return out

    def read_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.buf += self.s.read(4096)
        out, self.buf = self.buf, b""
        return out

    def friendly(self, timeout=10.0):
        """Interrupt whatever runs and get to the friendly prompt."""
        self.write(b"\r\x03\x03")
        time.sleep(0.2)
        self.write(b"\r\x02")
        self.read_until(b">>> ", timeout)
        self.read_for(0.2)

    def close(self):
        self.s.close()
