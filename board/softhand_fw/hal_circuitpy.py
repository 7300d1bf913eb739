"""CircuitPython backend of the HAL (issue 8): the classes of hal.py on analogio, pwmio, digitalio, keypad.

CircuitPython has no ``machine`` module. When hal.py finds none (and is not on CPython) it takes
``Clock``, ``AnalogIn``, ``Valve``, ``Button``, ``Led``, ``Watchdog``, ``Serial`` and ``Board`` from here,
so app.py, mux.py, watchdog.py and every estimation/control module run unchanged; calstore.py likewise
takes its ``load``/``store`` from :func:`calstore_backend`. Same signatures and units as hal.py:

- ``Clock()``: ticks_us/ticks_ms wrap at 2**30 like MicroPython's, built from ``supervisor.ticks_ms()``
  (which wraps at 2**29 ms): so ticks_us has 1 ms resolution here (CircuitPython has no microsecond tick
  that does not allocate: time.monotonic_ns() returns a long int). sleep_us(n) busy-waits with
  ``microcontroller.delay_us`` below 1 ms (the mux's 20 us settle) and sleeps with ``time.sleep`` on
  preallocated float constants above (so USB keeps being serviced and nothing is allocated).
- ``AnalogIn(machine, pin, atten)``: ``analogio.AnalogIn(pin).value``, 0..65535 (attenuation is the
  port's business: CircuitPython's ESP32 ADC already reads the full 0..3.1 V range).
- ``Valve(machine, pin, freq_hz)``: ``pwmio.PWMOut(pin, frequency=60, duty_cycle=0)``; duty_u16(v) writes
  ``duty_cycle`` (same 0..65535 scale as machine.PWM.duty_u16) only on change.
- ``Button(machine, pin)``: ``keypad.Keys((pin,), value_when_pressed=False, pull=True)``; pressed() drains
  its events with ``get_into`` (no allocation) and returns 1 while pressed. keypad debounces in the
  background (20 ms scan); button.py's own debounce stays, it costs 20 ms of latency and nothing else.
- ``Led(machine, pin)``: ``digitalio.DigitalInOut`` output, written only on change.
- ``Watchdog(machine, timeout_ms)``: ``microcontroller.watchdog`` in RESET mode, timeout in seconds.
- ``Serial()``: the USB console (``usb_cdc.console``, the port the REPL and the host share) with zero
  read timeout; same read_into/writable/write(buf, n) as hal.Serial.
- ``Board(profile, machine=None, clock=None)``: as hal.Board. Its ``.machine`` is a small stand-in
  (:class:`Machine`: ``Pin`` outputs for the mux select lines, ``WDT``, a polled ``Timer``,
  ``reset_cause()``) so mux.Mux and watchdog.Watchdog work without change.

Pins: a profile's integer ``n`` is ``microcontroller.pin.GPIO<n>``, the chip's own pin name, identical on
every RP2040 and ESP32-S3 board (docs/wiring.md). Everything the control step calls (read_u16,
duty_u16, pressed, set, ticks_*) allocates nothing.
"""
import sys

try:
    from micropython import const
except ImportError:  # CPython (tools that import the module to read it)
    def const(v):
        return v

PWM_FREQ_HZ = const(60)       # thesis 4.1.2: valves at 60 Hz (same value as hal.py's)
# MicroPython's ticks period is 2**30. 2**30 itself is NOT a small int on a 32-bit port (they end at
# 2**30 - 1), and any arithmetic with it would allocate a big int: the tick code below only ever uses
# the mask 2**30 - 1 and the half period 2**29, and keeps every intermediate within +-2**30.
_MASK30 = const(0x3FFFFFFF)
_HALF30 = const(0x20000000)
_CP_WRAP_MS = const(0x20000000)   # supervisor.ticks_ms() period, 2**29
_LO_BITS = const(19)          # ticks_us split: lo < 2**19, lo * 1000 < 2**29 (see Clock.ticks_us)
_LO_MASK = const(0x7FFFF)     # 2**19 - 1
_HI_MASK = const(0x7FF)       # 2**11 - 1
# time.sleep() takes seconds as a float; floats are heap objects, so the sleeps the main loop asks for
# (whole milliseconds up to one control period and then some) use these preallocated constants.
_SLEEP_S = tuple(i / 1000 for i in range(21))


def gpio(n):
    """The ``microcontroller.pin`` object of GPIO number ``n`` (int); ValueError if the chip lacks it."""
    import microcontroller
    p = getattr(microcontroller.pin, "GPIO%d" % n, None)
    if p is None:
        raise ValueError("this board has no GPIO%d (check the profile)" % n)
    return p


class Clock:
    """ticks_us/ticks_ms (wrapping at 2**30) from ``supervisor.ticks_ms()`` (wrapping at 2**29).

    ``ticks_ms`` counts the 2**29 wraps it sees, so it is a 2**30-periodic millisecond counter as on
    MicroPython; it must be called at least once per 2**29 ms (6.2 days), which the main loop does 200
    times a second. ``ticks_us`` = ticks_ms * 1000 modulo 2**30: consistent across the ms wrap because
    2**30 * 1000 is a multiple of 2**30. ``timers``: :class:`Timer` objects polled on every call.
    """

    def __init__(self, time_mod=None, supervisor_mod=None, micro_mod=None):
        if time_mod is None:
            import time as time_mod
        if supervisor_mod is None:
            import supervisor as supervisor_mod
        if micro_mod is None:
            import microcontroller as micro_mod
        self.t = time_mod
        self.sup = supervisor_mod
        self.delay_us = micro_mod.delay_us
        self.last_raw = self.sup.ticks_ms()
        self.wrap = 0          # 0 or _CP_WRAP_MS: the bit 29 supervisor.ticks_ms lacks
        self.timers = []

    def ticks_ms(self):
        raw = self.sup.ticks_ms()
        if raw < self.last_raw:          # supervisor.ticks_ms wrapped at 2**29
            self.wrap ^= _CP_WRAP_MS
        self.last_raw = raw
        now = raw | self.wrap            # raw < 2**29, so | is + without leaving the small-int range
        if self.timers:
            self._poll(now)
        return now

    def ticks_us(self):
        # (ms * 1000) mod 2**30 without forming ms * 1000 (up to 2**40): ms = hi * 2**19 + lo gives
        # a = ((hi * 1000) mod 2**11) * 2**19 < 2**30 and b = lo * 1000 < 2**29; (a + b) mod 2**30 is
        # taken as s = (a - 2**29) + b in [-2**29, 2**30 - 1), then +-2**29 (a + b itself could overflow).
        ms = self.ticks_ms()
        a = (((ms >> _LO_BITS) * 1000) & _HI_MASK) << _LO_BITS
        s = (a - _HALF30) + (ms & _LO_MASK) * 1000
        if s >= _HALF30:
            return s - _HALF30
        return s + _HALF30

    def ticks_diff(self, a, b):
        """a - b in (-2**29, 2**29] modulo 2**30, like time.ticks_diff (a, b ticks in [0, 2**30))."""
        d = (a - b) & _MASK30
        if d >= _HALF30:
            return (d - _HALF30) - _HALF30
        return d

    def ticks_add(self, a, d):
        """a + d modulo 2**30 (|d| < 2**29), via (a - 2**29 + d) so no sum leaves +-2**30."""
        r = ((a - _HALF30) + d) & _MASK30
        if r >= _HALF30:
            return r - _HALF30
        return r + _HALF30

    def sleep_us(self, n):
        if n <= 0:
            return
        if n < 1000:
            self.delay_us(n)     # short settle waits (mux): busy-wait, integer, no allocation
            return
        self.sleep_ms(n // 1000)
        r = n % 1000
        if r:
            self.delay_us(r)

    def sleep_ms(self, n):
        if n <= 0:
            return
        while n > 0:
            k = n if n < 20 else 20
            self.t.sleep(_SLEEP_S[k])   # lets CircuitPython run USB and other background tasks
            n -= k
            if self.timers:
                self.ticks_ms()         # polls the timers between chunks of a long sleep

    def _poll(self, now_ms):
        for tm in self.timers:
            if self.ticks_diff(now_ms, tm.due_ms) >= 0:
                tm.due_ms = self.ticks_add(tm.due_ms, tm.period_ms)
                if self.ticks_diff(now_ms, tm.due_ms) >= 0:  # fell behind: no burst of catch-up calls
                    tm.due_ms = self.ticks_add(now_ms, tm.period_ms)
                tm.callback(tm)


class AnalogIn:
    """A native ADC input: read_u16() -> 0..65535 (analogio's ``value`` has that scale already)."""

    def __init__(self, machine, pin_id, atten=False):
        import analogio
        self.adc = analogio.AnalogIn(gpio(pin_id))

    def read_u16(self):
        return self.adc.value


class Valve:
    """One valve's PWM output at ``freq_hz`` (high = valve energised = supply to the finger)."""

    def __init__(self, machine, pin_id, freq_hz=PWM_FREQ_HZ):
        import pwmio
        self.pwm = pwmio.PWMOut(gpio(pin_id), frequency=freq_hz, duty_cycle=0)
        self.last_u16 = 0

    def duty_u16(self, v):
        if v != self.last_u16:  # register write only on change
            self.pwm.duty_cycle = v
            self.last_u16 = v

    def deinit(self):
        self.pwm.duty_cycle = 0
        self.last_u16 = 0


class Button:
    """Push button from the pin to GND, internal pull-up, debounced by ``keypad.Keys``."""

    def __init__(self, machine, pin_id):
        import keypad
        self.keys = keypad.Keys((gpio(pin_id),), value_when_pressed=False, pull=True)
        self.ev = keypad.Event()
        self.state = 0

    def pressed(self):
        q = self.keys.events
        while q.get_into(self.ev):   # reuses self.ev: no allocation
            self.state = 1 if self.ev.pressed else 0
        return self.state


class Led:
    """Status LED on a push-pull output (high = on)."""

    def __init__(self, machine, pin_id):
        import digitalio
        self.pin = digitalio.DigitalInOut(gpio(pin_id))
        self.pin.switch_to_output(value=False)
        self.on = 0

    def set(self, on):
        if on != self.on:
            self.pin.value = on == 1
            self.on = on


class Watchdog:
    """``microcontroller.watchdog`` in RESET mode.

    CircuitPython stops it itself when code.py ends normally, by Ctrl-C or by a reload (a file written
    to the drive), so the REPL stays usable; code.py ending with any other exception leaves it running,
    and the board resets WDT_TIMEOUT_MS later (shared-module/watchdog/__init__.c, watchdog_reset)."""

    def __init__(self, machine, timeout_ms):
        import microcontroller
        import watchdog
        self.wdt = microcontroller.watchdog
        self.wdt.timeout = timeout_ms / 1000
        self.wdt.mode = watchdog.WatchDogMode.RESET   # starts it
        self.wdt.feed()

    def feed(self):
        self.wdt.feed()


class Serial:
    """Host link on the USB console (``usb_cdc.console``), never blocking the control loop.

    read_into(buf) takes only what ``in_waiting`` says has arrived. write(buf, n) skips the write (and
    counts a drop) when no host has the port open; otherwise it writes with a 2 ms write timeout, so a host
    that stopped reading costs at most that, never a stall. ``port``: an object with the usb_cdc.Serial
    API (in_waiting, readinto, write, connected, timeout, write_timeout), for tests.
    """

    def __init__(self, port=None):
        if port is None:
            import usb_cdc
            port = usb_cdc.console
            if port is None:
                raise OSError("usb_cdc.console is disabled (boot.py): no host link")
        self.port = port
        port.timeout = 0
        port.write_timeout = 0.002
        self.mv = None
        self.mv_of = None
        self.dropped = 0

    def read_into(self, buf):
        k = self.port.in_waiting
        if not k:
            return 0
        if k >= len(buf):
            return self.port.readinto(buf) or 0
        if self.mv_of is not buf:
            self.mv = memoryview(buf)
            self.mv_of = buf
        return self.port.readinto(self.mv[:k]) or 0

    def writable(self):
        return bool(self.port.connected)

    def write(self, buf, n):
        """Write the first n bytes of buf if a host is connected; else count a drop. -> bool."""
        if not self.port.connected:
            self.dropped += 1
            return False
        if n == len(buf):
            w = self.port.write(buf)
        else:
            # usb_cdc.Serial.write has no length argument: a memoryview slice (one small object) is
            # the cheapest way to send part of a buffer; the view of the buffer itself is kept.
            if self.mv_of is not buf:
                self.mv = memoryview(buf)
                self.mv_of = buf
            w = self.port.write(self.mv[:n])
        if w is not None and w < n:
            self.dropped += 1
            return False
        return True


class _OutPin:
    """machine.Pin-like push-pull output on digitalio (only what mux.Mux uses: value(v))."""

    def __init__(self, pin_id, value=0):
        import digitalio
        self.io = digitalio.DigitalInOut(gpio(pin_id))
        self.io.switch_to_output(value=bool(value))

    def value(self, v=None):
        if v is None:
            return 1 if self.io.value else 0
        self.io.value = bool(v)


class Timer:
    """machine.Timer stand-in (CircuitPython has no timer callbacks): polled by Clock on every tick read.

    Only PERIODIC mode. The callback runs inside Clock.ticks_ms()/sleep_ms(), i.e. from the main loop,
    like a MicroPython soft timer runs between bytecodes; a loop stuck where it reads no clock runs none,
    which is exactly what watchdog.py needs to stop feeding.
    """
    PERIODIC = 1
    ONE_SHOT = 0

    def __init__(self, clock, period, callback):
        self.clock = clock
        self.period_ms = period
        self.callback = callback
        self.due_ms = clock.ticks_add(clock.ticks_ms(), period)
        clock.timers.append(self)

    def deinit(self):
        if self in self.clock.timers:
            self.clock.timers.remove(self)


class _PinFactory:
    """``machine.Pin`` stand-in: Pin(id, Pin.OUT, value=v) -> an output (all mux.Mux asks for)."""
    OUT = 1
    IN = 0
    PULL_UP = 1

    def __call__(self, pin_id, mode=1, pull=None, value=0):
        if mode != 1:
            raise ValueError("CircuitPython backend: only output pins here (the button is keypad's)")
        return _OutPin(pin_id, value)


class _TimerFactory:
    """``machine.Timer`` stand-in: Timer(id, mode=PERIODIC, period=ms, callback=f) -> a polled Timer."""
    PERIODIC = Timer.PERIODIC
    ONE_SHOT = Timer.ONE_SHOT

    def __init__(self, clock):
        self.clock = clock

    def __call__(self, timer_id=-1, mode=1, period=1000, callback=None):
        if mode != Timer.PERIODIC:
            raise ValueError("CircuitPython backend: only PERIODIC timers")
        return Timer(self.clock, period, callback)


class Machine:
    """The few ``machine`` names the rest of the firmware reaches through ``Board.machine``:
    ``Pin`` (mux select outputs), ``Timer`` and ``WDT`` (watchdog.py), ``reset_cause()`` (app.py)."""

    def __init__(self, clock):
        self.clock = clock
        self.Pin = _PinFactory()
        self.Timer = _TimerFactory(clock)

    def WDT(self, timeout=5000):
        return _WDT(timeout)

    def reset_cause(self):
        """microcontroller.cpu.reset_reason as its name (e.g. "POWER_ON", "WATCHDOG"), or -1."""
        try:
            import microcontroller
            r = microcontroller.cpu.reset_reason
        except Exception:
            return -1
        s = str(r)
        return s[s.rfind(".") + 1:]


class _WDT:
    """machine.WDT(timeout=ms) on microcontroller.watchdog."""

    def __init__(self, timeout):
        self.w = Watchdog(None, timeout)

    def feed(self):
        self.w.feed()


class Board:
    """All hardware of one profile (profiles.py) on CircuitPython's modules; same attributes as hal.Board."""

    def __init__(self, profile, machine=None, clock=None):
        from . import mux as muxmod
        self.profile = profile
        self.clock = clock if clock is not None else Clock()
        m = machine if machine is not None else Machine(self.clock)
        self.machine = m
        self.mux = None
        if profile.get("adc_mux"):
            mp = profile["adc_mux"]
            # mux.Mux reaches hal.AnalogIn (this module's, when this backend is active) and m.Pin
            self.mux = muxmod.Mux(m, self.clock, mp["sig"], mp["sel"], mp.get("settle_us", 20), False)

        def chan(c):
            if isinstance(c, tuple) and c[0] == "mux":
                if self.mux is None:
                    raise ValueError("profile uses a mux channel but has no adc_mux")
                return muxmod.MuxChannel(self.mux, c[1])
            return AnalogIn(m, c)

        self.bend = tuple(chan(c) for c in profile["bend"])
        self.force = tuple(chan(c) for c in profile["force"])
        p = profile.get("pressure")
        self.press = tuple(chan(c) for c in p) if p else None
        self.valves = tuple(Valve(m, v, profile.get("pwm_freq_hz", PWM_FREQ_HZ)) for v in profile["valves"])
        self.button = Button(m, profile["button"]) if profile.get("button") is not None else None
        self.led = Led(m, profile["led"]) if profile.get("led") is not None else None

    def vent_all(self):
        for v in self.valves:
            v.duty_u16(0)


# ----------------------------------------------------------------------------------------------------
# Calibration store: CIRCUITPY is read-only to code (unless boot.py remounted it, and then the USB host
# cannot write it), so the board keeps its calibration in microcontroller.nvm.
#
# nvm record: b"SHC1", payload length (u16 LE), 2 zero bytes, CRC-32 of the payload (u32 LE), CRC-32 of the
# calib.json text it was taken over from (u32 LE, 0 = none), then the payload (calibration text).
# Written in ONE slice assignment: CircuitPython erases and programs the nvm sector in one call, so a power
# cut leaves the old record or an erased one (bad magic), and then calib.json is used.

NVM_MAGIC = b"SHC1"
NVM_HEADER = 16


def _u32(b, i):
    return b[i] | (b[i + 1] << 8) | (b[i + 2] << 16) | (b[i + 3] << 24)


def _put_u32(b, i, v):
    for k in range(4):
        b[i + k] = (v >> (8 * k)) & 0xFF


def _crc(data):
    from softhand_shared import calib
    return int(calib.crc32_hex(data), 16)


def nvm_read(nvm):
    """(payload bytes, source crc) of a valid nvm record, or (None, 0)."""
    if nvm is None or len(nvm) < NVM_HEADER:
        return None, 0
    h = bytes(nvm[0:NVM_HEADER])
    if h[0:4] != NVM_MAGIC:
        return None, 0
    n = h[4] | (h[5] << 8)
    if n == 0 or NVM_HEADER + n > len(nvm):
        return None, 0
    data = bytes(nvm[NVM_HEADER:NVM_HEADER + n])
    if _crc(data) != _u32(h, 8):
        return None, 0
    return data, _u32(h, 12)


def nvm_write(nvm, data, src_crc):
    """Store ``data`` (bytes) in ``nvm`` with ``src_crc``; read it back. -> None or a reason."""
    if nvm is None:
        return "this board has no microcontroller.nvm"
    n = len(data)
    if NVM_HEADER + n > len(nvm) or n > 0xFFFF:
        return "calibration is %d bytes, nvm holds %d" % (n, len(nvm) - NVM_HEADER)
    rec = bytearray(NVM_HEADER + n)
    rec[0:4] = NVM_MAGIC
    rec[4] = n & 0xFF
    rec[5] = n >> 8
    _put_u32(rec, 8, _crc(data))
    _put_u32(rec, 12, src_crc)
    rec[NVM_HEADER:] = data
    nvm[0:NVM_HEADER + n] = rec
    back, src = nvm_read(nvm)
    if back != bytes(data) or src != src_crc:
        return "nvm read-back differs"
    return None


def _read_file(path):
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError:
        return None


class CalStore:
    """calstore.load/store for CircuitPython: ``calib.json`` on the drive + a copy in nvm.

    Rule: the host writes ``/calib.json`` (``softhand calibrate flash --circuitpy``), the board writes nvm
    (``calib commit`` over serial). At boot, a valid file whose CRC differs from the one the nvm record
    was taken from is newer than the record: it is copied into nvm and used (source "file"). Otherwise a
    valid nvm record is used (source "nvm"). Otherwise calstore's file rules apply (``.new``/``.good``/``.bak``).
    ``store`` writes nvm with the CRC of the current file, so that file does not override it later; if the
    drive happens to be writable for code (boot.py remounted it), the file is also replaced, so what the
    drive shows is what the board uses.
    """

    def __init__(self, file_load, file_store, nvm=None):
        if nvm is None:
            try:
                import microcontroller
                nvm = microcontroller.nvm
            except ImportError:
                nvm = None
        self.nvm = nvm
        self.file_load = file_load
        self.file_store = file_store
        self.file_reason = None   # why the last store could not write calib.json (EROFS: drive read-only)

    def load(self, path, fs=None):
        from softhand_shared import calib
        data = _read_file(path)
        rec, src = nvm_read(self.nvm)
        file_reason = None
        if data is not None:
            fcrc = _crc(data)
            if rec is None or fcrc != src:
                obj, file_reason = calib.loads(data)
                if obj is not None:
                    nvm_write(self.nvm, data, fcrc)   # failure only costs re-importing next boot
                    return obj, None, "file"
        if rec is not None:
            obj, reason = calib.loads(rec)
            if obj is not None:
                return obj, None, "nvm"
        if fs is None:
            import os as fs
        obj, reason, source = self.file_load(path, fs)
        if obj is None and file_reason:
            reason = "%s: %s" % (path, file_reason)
        return obj, reason, source

    def store(self, path, text, fs=None, obj=None):
        """Same contract as calstore.store: -> (obj, None) or (None, reason). ``obj``: already parsed."""
        if isinstance(text, str):
            text = text.encode()
        if obj is None:
            from softhand_shared import calib
            obj, reason = calib.loads(text)
            if obj is None:
                return None, reason
        if fs is None:
            import os as fs
        fobj, self.file_reason = self.file_store(path, text, fs, obj)   # fails (read-only drive) unless remounted
        cur = _read_file(path)
        src = _crc(cur) if cur is not None else 0
        err = nvm_write(self.nvm, text, src)
        if err is not None and fobj is None:
            return None, err
        return obj, None


def calstore_backend(file_load, file_store):
    """What calstore.py uses on CircuitPython: (load, store) of a :class:`CalStore` over its file rules."""
    cs = CalStore(file_load, file_store)
    return cs.load, cs.store


def is_circuitpython():
    return sys.implementation.name == "circuitpython"
