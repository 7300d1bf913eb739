"""Hardware abstraction: the only module family that touches ``machine``/``time``/``sys`` I/O.

Backend here: MicroPython's ``machine`` (the API subset in DESIGN "HAL"). A CircuitPython backend
(hal_circuitpy.py) can provide the same class names and methods:

- ``Clock(time_mod=None)``: ticks_us(), ticks_ms(), ticks_diff(a, b), ticks_add(a, d), sleep_us(n), sleep_ms(n)
  (ticks wrap at 2**30 as on a 32-bit board; always compare with ticks_diff).
- ``AnalogIn(machine, pin_id, atten=False)``: read_u16() -> 0..65535 from a native ADC pin.
  (mux.MuxChannel gives the same read_u16() for a CD74HC4067 channel.)
- ``Valve(machine, pin_id, freq_hz)``: duty_u16(v) sets the PWM duty (0 = valve closed = finger vented,
  the VQ110U is a normally closed 3/2 valve), last_u16 is what was last written; deinit().
- ``Button(machine, pin_id)``: pressed() -> 1 while pressed (pin to GND, internal pull-up), else 0.
- ``Led(machine, pin_id)``: set(on) with on in {0, 1}; only writes the pin when the level changes.
- ``Watchdog(machine, timeout_ms)``: feed(); watchdog.py decides when.
- ``Serial()``: non-blocking host link on sys.stdin / sys.stdout: read_into(buf) -> n bytes read
  (never blocks), writable() -> bool, write(buf, n).
- ``Board(profile, machine=None, clock=None)``: builds all of the above from a profile dict
  (profiles.py): .bend, .force, .press (3-tuples; .press is None without pressure sensors), .valves,
  .button, .led, .clock, .machine, .profile.

Every method used by the control step (read_u16, duty_u16, pressed, set, ticks_*) allocates nothing.
Tests inject fake ``machine`` objects (with Pin, ADC, PWM) and a fake ``time`` here.
"""
import sys

from . import config

try:
    from micropython import const
except ImportError:  # CPython
    def const(v):
        return v

# Constants of this stage only (named, with units; config.py holds the shared ones).


def _machine():
    import machine
    return machine


class Clock:
    """Monotonic time through ``time`` (or an injected object with the same functions).

    The functions are bound as attributes, not wrapped in methods: no extra call layer in the step, and
    less RAM than six Python methods.
    """

    def __init__(self, time_mod=None):
        if time_mod is None:
            import time as time_mod
        self.t = time_mod
        self.ticks_us = time_mod.ticks_us
        self.ticks_ms = time_mod.ticks_ms
        self.ticks_diff = time_mod.ticks_diff
        self.ticks_add = time_mod.ticks_add
        self.sleep_us = time_mod.sleep_us
        self.sleep_ms = time_mod.sleep_ms


class AnalogIn:
    """A native ADC input: read_u16() -> 0..65535 (whatever the converter's real resolution)."""

    def __init__(self, machine, pin_id, atten=False):
        pin = machine.Pin(pin_id)
        if atten:  # ESP32: 11 dB attenuation for a 0..3.1 V input range
            self.adc = machine.ADC(pin, atten=machine.ADC.ATTN_11DB)
        else:
            self.adc = machine.ADC(pin)

    def read_u16(self):
        return self.adc.read_u16()


class Valve:
    """One valve's PWM output (high = valve energised = supply to the finger)."""

    def __init__(self, machine, pin_id, freq_hz=config.PWM_FREQ_HZ):
        self.pwm = machine.PWM(machine.Pin(pin_id), freq=freq_hz, duty_u16=0)
        self.last_u16 = 0
        self.pwm.duty_u16(0)

    def duty_u16(self, v):
        if v != self.last_u16:  # PWM register writes only on change
            self.pwm.duty_u16(v)
            self.last_u16 = v

    def deinit(self):
        self.pwm.duty_u16(0)
        self.last_u16 = 0


class Button:
    """Push button from the pin to GND with the internal pull-up: pressed reads 0 on the pin."""

    def __init__(self, machine, pin_id):
        self.pin = machine.Pin(pin_id, machine.Pin.IN, machine.Pin.PULL_UP)

    def pressed(self):
        return 1 if self.pin.value() == 0 else 0


class Led:
    """Status LED on a push-pull output (high = on)."""

    def __init__(self, machine, pin_id):
        self.pin = machine.Pin(pin_id, machine.Pin.OUT, value=0)
        self.on = 0

    def set(self, on):
        if on != self.on:
            self.pin.value(on)
            self.on = on


class Watchdog:
    """machine.WDT: once started it cannot be stopped on rp2/esp32 (see watchdog.py)."""

    def __init__(self, machine, timeout_ms):
        self.wdt = machine.WDT(timeout=timeout_ms)

    def feed(self):
        self.wdt.feed()


class Serial:
    """Host link on the REPL's stdin/stdout, never blocking the control loop.

    read_into(buf) reads the bytes that are already waiting (at most len(buf)), one at a time after a
    zero-timeout poll, so it cannot block. writable() asks poll whether stdout would take data now: a host
    that stopped reading (cable pulled, process killed) makes writes be skipped, not stall the loop (and
    so not starve the watchdog). On CPython (unit tests) stdin is not used.
    """

    def __init__(self, stdin=None, stdout=None):
        import select
        self.inp = stdin if stdin is not None else sys.stdin
        self.out = stdout if stdout is not None else sys.stdout
        self.inb = getattr(self.inp, "buffer", self.inp)
        self.outb = getattr(self.out, "buffer", self.out)
        self.one = bytearray(1)
        self.pin = select.poll()
        self.pin.register(self.inp, select.POLLIN)
        self.pout = select.poll()
        try:
            self.pout.register(self.out, select.POLLOUT)
        except Exception:  # some ports cannot poll stdout: assume writable
            self.pout = None
        self.mp = sys.implementation.name == "micropython"
        self.dropped = 0

    def _ready(self, p):
        for _ in p.ipoll(0) if self.mp else p.poll(0):
            return True
        return False

    def read_into(self, buf):
        n = 0
        lim = len(buf)
        while n < lim and self._ready(self.pin):
            if self.inb.readinto(self.one) != 1:
                break
            buf[n] = self.one[0]
            n += 1
        return n

    def writable(self):
        if self.pout is None:
            return True
        return self._ready(self.pout)

    def write(self, buf, n):
        """Write the first n bytes of buf if stdout can take them now; else count a drop. -> bool."""
        if not self.writable():
            self.dropped += 1
            return False
        if self.mp:
            self.outb.write(buf, n)
        else:
            self.outb.write(memoryview(buf)[:n])
            self.outb.flush()
        return True


class Board:
    """All hardware of one profile (profiles.py), built on ``machine`` (or an injected fake)."""

    def __init__(self, profile, machine=None, clock=None):
        from . import mux as muxmod
        m = machine if machine is not None else _machine()
        self.machine = m
        self.profile = profile
        self.clock = clock if clock is not None else Clock()
        atten = profile.get("adc_atten", profile.get("name") == "esp32s3")
        self.mux = None
        if profile.get("adc_mux"):
            mp = profile["adc_mux"]
            self.mux = muxmod.Mux(m, self.clock, mp["sig"], mp["sel"], mp.get("settle_us", 20), atten)

        def chan(c):
            if isinstance(c, tuple) and c[0] == "mux":
                if self.mux is None:
                    raise ValueError("profile uses a mux channel but has no adc_mux")
                return muxmod.MuxChannel(self.mux, c[1])
            return AnalogIn(m, c, atten)

        self.bend = tuple(chan(c) for c in profile["bend"])
        self.force = tuple(chan(c) for c in profile["force"])
        p = profile.get("pressure")
        self.press = tuple(chan(c) for c in p) if p else None
        self.valves = tuple(Valve(m, v, profile.get("pwm_freq_hz", config.PWM_FREQ_HZ)) for v in profile["valves"])
        self.button = Button(m, profile["button"]) if profile.get("button") is not None else None
        self.led = Led(m, profile["led"]) if profile.get("led") is not None else None

    def vent_all(self):
        for v in self.valves:
            v.duty_u16(0)


# CircuitPython has no ``machine``: its backend (hal_circuitpy.py) provides the same classes. The
# MicroPython VM tests of that backend (tests/cpfake: a machine.py that refuses to import, as on
# CircuitPython) take the same path; CPython (host unit tests) never does: it injects fake machines.
def _circuitpython():
    if sys.implementation.name in ("circuitpython", "cpython"):
        return sys.implementation.name == "circuitpython"
    try:
        import machine  # noqa: F401
    except ImportError:
        return True
    return False


CIRCUITPYTHON = _circuitpython()
if CIRCUITPYTHON:
    from .hal_circuitpy import Clock, AnalogIn, Valve, Button, Led, Watchdog, Serial, Board  # noqa: F401,F811
