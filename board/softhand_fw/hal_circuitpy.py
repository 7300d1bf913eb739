# SPDX-License-Identifier: MIT
"""CircuitPython backend of the HAL (issue 8): hal_api's contract on analogio, pwmio, digitalio, keypad.

CircuitPython has no ``machine`` module; hal.backend() picks this module there (and in the MicroPython VM
tests of it, tests/cpfake), so app.py, mux.py, watchdog.py and every estimation/control module run
unchanged. Names and signatures are hal_api's (tests/board/test_hal_api.py checks it); particular to
this port:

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
- ``Serial()``: the USB console (``usb_cdc.console``, the port the REPL and the host share) with zero
  read timeout.
- ``default_machine(clock)``: :class:`Machine`, a small stand-in (``Pin`` outputs for the mux select
  lines, ``WDT`` on ``microcontroller.watchdog``, a polled ``Timer``, ``reset_cause()``) so hal.Board,
  mux.Mux and watchdog.Watchdog work without change.
- ``calstore()``: calstore_nvm (the calibration's copy in ``microcontroller.nvm``).

Pins: a profile's integer ``n`` is ``microcontroller.pin.GPIO<n>``, the chip's own pin name, identical on
every RP2040 and ESP32-S3 board (docs/wiring.md). Everything the control step calls (read_u16,
duty_u16, pressed, set, ticks_*) allocates nothing.
"""
from softhand_shared import const

PWM_FREQ_HZ = const(60)       # thesis 4.1.2: valves at 60 Hz (same value as config.PWM_FREQ_HZ)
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
        """machine.WDT(timeout=ms): starts ``microcontroller.watchdog`` (see :class:`_WDT`)."""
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
    """machine.WDT(timeout=ms) on ``microcontroller.watchdog`` in RESET mode (starts at once).

    CircuitPython stops it itself when code.py ends normally, by Ctrl-C or by a reload (a file written
    to the drive), so the REPL stays usable; code.py ending with any other exception leaves it running,
    and the board resets WDT_TIMEOUT_MS later (shared-module/watchdog/__init__.c, watchdog_reset)."""

    def __init__(self, timeout):
        import microcontroller
        import watchdog
        self.wdt = microcontroller.watchdog
        self.wdt.timeout = timeout / 1000
        self.wdt.mode = watchdog.WatchDogMode.RESET   # starts it
        self.wdt.feed()

    def feed(self):
        self.wdt.feed()


def default_machine(clock):
    """The :class:`Machine` stand-in (CircuitPython has no ``machine`` module)."""
    return Machine(clock)


def calstore():
    """The calibration store of this port: calstore_nvm (a copy in ``microcontroller.nvm`` over the file
    rules, because CIRCUITPY is read-only to code)."""
    from . import calstore_nvm
    return calstore_nvm
