# SPDX-License-Identifier: MIT
"""Run code on the QEMU Cortex-M0 MicroPython (tools/arm/build.py) through its raw REPL, with timeouts.

    with Board(info, icount_shift=0) as b:
        out = b.exec("import gc; print(gc.mem_free())", timeout=60)

The REPL is the emulated nRF51 UART on QEMU's stdin/stdout (pipes here, no terminal). ``exec`` enters the raw
REPL (Ctrl-A), sends the code, Ctrl-D, and returns what the code printed; a traceback raises GuestError
with it. Every wait has a timeout (TimeoutError names what was read so far); the QEMU process is ours and
is killed on close. ``-icount shift=N``: every guest instruction advances the guest clock by 2**N ns, so
with N=0 ``time.ticks_us()`` counts thousands of instructions. Standard library only.
"""

import os
import select
import shutil
import subprocess
import threading
import time


class GuestError(RuntimeError):
    """The guest code raised: the message holds its traceback and what it printed before."""


def qemu_cmd(elf, icount_shift=0):
    """``icount_shift=None``: no -icount (about 3x faster; guest time is then QEMU's host-paced clock)."""
    ic = [] if icount_shift is None else ["-icount", "shift=%d" % icount_shift]
    return (
        ["qemu-system-arm", "-machine", "microbit", "-nographic", "-monitor", "null", "-semihosting"]
        + ic
        + ["-global", "nrf51-soc.flash-size=1048576", "-global", "nrf51-soc.sram-size=262144", "-kernel", str(elf)]
    )


class Board:
    def __init__(self, info, icount_shift=0, boot_timeout=30):
        elf = info["elf"] if isinstance(info, dict) else info
        if shutil.which("qemu-system-arm") is None:
            raise FileNotFoundError("qemu-system-arm not found")
        self.p = subprocess.Popen(
            qemu_cmd(elf, icount_shift), stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
        )
        self.buf = b""
        self.read_until(b">>> ", boot_timeout, "the REPL prompt after boot")
        self._send(b"\x01")
        self.read_until(b"raw REPL; CTRL-B to exit\r\n>", boot_timeout, "the raw REPL")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(timeout=30)
        for s in (self.p.stdin, self.p.stdout):
            try:
                s.close()
            except OSError:
                pass

    def _send(self, data):
        self.p.stdin.write(data)
        self.p.stdin.flush()

    def read_until(self, tok, timeout, what=None, progress=None):
        end = time.monotonic() + timeout
        fd = self.p.stdout.fileno()
        start = 0
        while True:
            i = self.buf.find(tok, max(0, start - len(tok)))
            if i >= 0:
                out, self.buf = self.buf[:i], self.buf[i + len(tok) :]
                return out
            start = len(self.buf)
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError(
                    "QEMU: no %s within %.0f s; read so far: %r" % (what or tok, timeout, self.buf[-2000:])
                )
            r, _, _ = select.select([fd], [], [], min(left, 0.5))
            if r:
                d = os.read(fd, 65536)
                if not d:
                    raise GuestError("QEMU exited (code %s); read so far: %r" % (self.p.poll(), self.buf[-2000:]))
                self.buf += d
                if progress is not None:
                    progress(d)

    def exec(self, code, timeout=120, progress=None):
        """Run ``code`` (str) in the raw REPL; return its stdout (str, \\r\\n -> \\n)."""
        if isinstance(code, str):
            code = code.encode()
        if b"\x04" in code or b"\x03" in code:
            raise ValueError("code must not hold Ctrl-C/Ctrl-D")
        # a writer thread: QEMU takes UART input only as fast as the guest reads it (the pipe blocks)
        w = threading.Thread(target=self._send, args=(code + b"\x04",), daemon=True)
        w.start()
        self.read_until(b"OK", timeout, "raw REPL OK")
        out = self.read_until(b"\x04", timeout, "end of the guest's output", progress)
        err = self.read_until(b"\x04>", timeout, "end of the guest's error output")
        w.join(5)
        out = out.decode(errors="replace").replace("\r\n", "\n")
        if err:
            raise GuestError(
                "guest raised:\n%s\n--- printed before:\n%s"
                % (err.decode(errors="replace").replace("\r\n", "\n"), out[-4000:])
            )
        return out


def run(info, code, timeout=120, icount_shift=0):
    """Boot a fresh QEMU, run ``code``, return its stdout; QEMU is killed afterwards."""
    with Board(info, icount_shift) as b:
        return b.exec(code, timeout)
