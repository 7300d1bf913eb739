# SPDX-License-Identifier: MIT
"""MicroPython backend of the HAL: the contract of hal_api.py on ``machine`` (Pin, ADC, PWM) and ``time``.

Every name and signature is hal_api's (tests/board/test_hal_api.py checks it); what is particular to this
port is said at each class. ``machine`` arguments are the ``machine`` module or a test fake with the same
Pin/ADC/PWM classes (tests inject one, and a fake ``time`` through ``Clock``). The watchdog is
``machine.WDT`` itself (watchdog.py calls it through ``Board.machine``): nothing to wrap here.
"""
import sys

from . import config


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
        # the converter's own read_u16 bound on the instance (as Clock does): the step calls it without a
        # Python method layer (~1,500 ARMv6-M instructions per read); the method below is the contract's
        self.read_u16 = self.adc.read_u16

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


def default_machine(clock):
    """MicroPython's own ``machine`` module (the simulator's VM puts its fake one on the path)."""
    import machine
    return machine


def calstore():
    """The calibration store of this port: calstore.py's file rules on the board's flash."""
    from . import calstore as cs
    return cs
