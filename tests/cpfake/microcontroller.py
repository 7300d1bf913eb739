# SPDX-License-Identifier: MIT
"""Fake CircuitPython ``microcontroller``: pins, delay_us, nvm, watchdog, cpu, reset (see _cpworld)."""

import _cpworld as W


class Pin:
    """A chip pin, named GPIO<n> in ``microcontroller.pin``; ``id`` is the backend's pin number."""

    def __init__(self, n):
        self.id = n
        self.claimed = None

    def __repr__(self):
        return "microcontroller.pin.GPIO%d" % self.id

    def claim(self, who):
        if self.claimed is not None:
            raise ValueError("%r in use" % self)
        self.claimed = who

    def release(self):
        self.claimed = None


class _PinNS:
    pass


pin = _PinNS()
for _n in range(49):  # RP2040 has GPIO0..29, ESP32-S3 GPIO0..48
    setattr(pin, "GPIO%d" % _n, Pin(_n))
del _n


def release_all():
    """What CircuitPython does between two runs of code.py (a reload): every pin is free again."""
    for k in range(49):
        getattr(pin, "GPIO%d" % k).release()


def delay_us(n):
    """Busy-wait ``n`` microseconds: on the backend, virtual time advances by n."""
    W.sleep_us(n)


class _Nvm:
    """bytearray-like nvm (slices, len; no resizing), RAM only: it survives rebuilding the controller
    inside one VM process, which is how the tests model a reset."""

    def __init__(self):
        self.buf = bytearray(b"\xff" * W.NVM_SIZE)
        self.writes = 0

    def __len__(self):
        return len(self.buf)

    def __getitem__(self, k):
        return self.buf[k]

    def __setitem__(self, k, v):
        if isinstance(k, slice):
            start = k.start or 0
            stop = len(self.buf) if k.stop is None else k.stop
            if start < 0 or stop > len(self.buf):
                raise IndexError("nvm index out of range")
            if stop - start != len(v):
                raise ValueError("nvm: slice and value lengths differ (no resizing)")
        self.buf[k] = v
        self.writes += 1

    def erase(self):
        """What a power cut in the middle of a sector write leaves: all 0xFF."""
        for i in range(len(self.buf)):
            self.buf[i] = 0xFF


nvm = _Nvm()


class _Watchdog:
    """microcontroller.watchdog: timeout (s), mode (None or WatchDogMode.*; setting one starts it),
    feed(), deinit(). With a backend that has a hardware watchdog (the simulator's machine.WDT) the
    expiry is real: the World resets the board. Otherwise tests ask expired()."""

    def __init__(self):
        self.timeout = 0
        self._mode = None
        self.feeds = 0
        self.last_ms = 0
        self.hw = None

    @property
    def mode(self):
        return self._mode

    @mode.setter
    def mode(self, v):
        if v is not None:
            if not self.timeout:
                raise ValueError("watchdog timeout must be set first")
            self.last_ms = W.now_ms()
            W.note("watchdog", v)
            if W.wdt_start is not None:
                self.hw = W.wdt_start(int(self.timeout * 1000))
        self._mode = v

    def feed(self):
        if self._mode is None:
            raise ValueError("WatchDogTimer is not initialized")
        self.feeds += 1
        self.last_ms = W.now_ms()
        if self.hw is not None:
            self.hw.feed()

    def deinit(self):
        self._mode = None
        if self.hw is not None and W.wdt_stop is not None:
            W.wdt_stop()
        self.hw = None

    def expired(self):
        """True if running and not fed for longer than its timeout."""
        return self._mode is not None and W.now_ms() - self.last_ms > self.timeout * 1000


watchdog = _Watchdog()


class _ResetReason:
    def __init__(self, name):
        self.name = name

    def __str__(self):
        return "microcontroller.ResetReason." + self.name


class _Cpu:
    @property
    def reset_reason(self):
        return _ResetReason(W.reset_reason)

    frequency = 125000000
    temperature = 27.0


cpu = _Cpu()


def reset():
    raise SystemExit("microcontroller.reset()")


def on_next_reset(mode):
    pass
