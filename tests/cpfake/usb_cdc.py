# SPDX-License-Identifier: MIT
"""Fake ``usb_cdc``: ``console`` = a usb_cdc.Serial on the VM's stdin/stdout (non-blocking via poll).

in_waiting / readinto / write / connected / timeout / write_timeout like CircuitPython's. ``data`` is
None (boot.py did not enable the second port).
"""

import sys


class Serial:
    def __init__(self, inp=None, out=None):
        import select

        self.inp = inp if inp is not None else sys.stdin
        self.out = out if out is not None else sys.stdout
        self.inb = getattr(self.inp, "buffer", self.inp)
        self.outb = getattr(self.out, "buffer", self.out)
        self.poll = select.poll()
        self.poll.register(self.inp, select.POLLIN)
        self.timeout = 1.0
        self.write_timeout = None
        self.connected = True
        self.one = bytearray(1)
        self.pending = bytearray()

    def _fill(self):
        while self.poll.poll(0):
            if self.inb.readinto(self.one) != 1:
                break
            self.pending.append(self.one[0])
            if len(self.pending) >= 256:
                break

    @property
    def in_waiting(self):
        self._fill()
        return len(self.pending)

    def readinto(self, buf):
        self._fill()
        n = min(len(buf), len(self.pending))
        if n == 0:
            return None
        buf[0:n] = self.pending[0:n]
        self.pending = self.pending[n:]
        return n

    def read(self, n=1):
        b = bytearray(n)
        k = self.readinto(b) or 0
        return bytes(b[:k])

    def write(self, buf):
        self.outb.write(buf)
        return len(buf)

    def reset_input_buffer(self):
        self._fill()
        self.pending = bytearray()

    def flush(self):
        pass


console = Serial()
data = None


def enable(console=True, data=False):
    pass
