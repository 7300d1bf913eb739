# SPDX-License-Identifier: MIT
"""The HAL contract: the names, signatures and units every backend provides (openbricks' ``interfaces.py``).

Two backends fill it in: ``hal_machine`` (MicroPython's ``machine`` API, DESIGN "HAL") and ``hal_circuitpy``
(CircuitPython: analogio, pwmio, digitalio, keypad, supervisor, microcontroller). ``hal.backend()`` picks one,
once, in ``app.build()``; ``hal.Board`` builds a profile's hardware from it. The rest of the firmware only
ever sees these objects (and ``Board.machine``, below), so every estimation and control module runs
unchanged on both ports.

This module is documentation and the reference of tests/board/test_hal_api.py (which checks that both
backends export exactly these names with these signatures); the firmware never imports it, so it costs a
board no heap.

Rules for every backend: everything the control step calls (``read_u16``, ``duty_u16``, ``pressed``,
``set``, ``ticks_*``) allocates nothing; ticks wrap at 2**30 as on a 32-bit MicroPython board and are
only ever compared with ``ticks_diff``; no method blocks for longer than it says.
"""


class Clock:
    """Monotonic time. ``time_mod``: an object with the functions of MicroPython's ``time`` (virtual time in
    tests); None = the port's own clock."""

    def __init__(self, time_mod=None):
        pass

    def ticks_us(self):
        """-> int in [0, 2**30): microseconds, wrapping."""

    def ticks_ms(self):
        """-> int in [0, 2**30): milliseconds, wrapping."""

    def ticks_diff(self, a, b):
        """-> a - b in (-2**29, 2**29] for ticks a, b of the same counter."""

    def ticks_add(self, a, d):
        """-> the tick a + d (|d| < 2**29), wrapped."""

    def sleep_us(self, n):
        """Wait n microseconds (n <= 0: return at once). The simulator's virtual time advances only here."""

    def sleep_ms(self, n):
        """Wait n milliseconds."""


class AnalogIn:
    """A native ADC input on pin ``pin_id`` (int, the chip's GPIO number). ``atten``: ESP32's 11 dB
    attenuation for a 0..3.1 V range (backends whose ADC already reads the full range ignore it)."""

    def __init__(self, machine, pin_id, atten=False):
        pass

    def read_u16(self):
        """-> 0..65535, whatever the converter's real resolution."""


class Valve:
    """One valve's PWM output at ``freq_hz`` (Hz; 60 in the thesis, 4.1.2). Built vented (duty 0)."""

    def __init__(self, machine, pin_id, freq_hz=60):
        pass

    def duty_u16(self, v):
        """Set the duty 0..65535 (0 = valve closed = finger vented: the VQ110U is normally closed 3/2).
        Writes the hardware only when v changes; ``last_u16`` is the value last written."""

    def deinit(self):
        """Duty 0."""


class Button:
    """Push button from pin ``pin_id`` to GND, internal pull-up."""

    def __init__(self, machine, pin_id):
        pass

    def pressed(self):
        """-> 1 while pressed, else 0."""


class Led:
    """Status LED on a push-pull output (high = on)."""

    def __init__(self, machine, pin_id):
        pass

    def set(self, on):
        """on in {0, 1}; writes the pin only when the level changes."""


class Serial:
    """The host link, on the port the REPL uses (USB serial); never blocks the control loop."""

    def __init__(self):
        pass

    def read_into(self, buf):
        """Read the bytes already waiting, at most len(buf), into buf -> n (0 when none; never waits)."""

    def writable(self):
        """-> True if the host would take a write now."""

    def write(self, buf, n):
        """Write the first n bytes of buf if the host can take them now, else count a drop in ``dropped``.
        -> True if written."""


def default_machine(clock):
    """The object ``Board.machine`` is when no machine is injected: MicroPython's ``machine`` module, or
    a stand-in with the few names the firmware reaches through it: ``Pin(id, Pin.OUT, value=v)`` (mux
    select lines), ``Timer(id, mode=Timer.PERIODIC, period=ms, callback=f)`` and ``WDT(timeout=ms)``
    (watchdog.py), ``reset_cause()`` (the boot event)."""


def calstore():
    """The calibration store module of this port: an object with ``load(path, fs)``,
    ``store(path, text, fs, obj=None)``, ``calib_module()`` and ``unload()`` (calstore.py's contract)."""


# Every name above, in one tuple (the conformance test compares backends against it).
NAMES = ("Clock", "AnalogIn", "Valve", "Button", "Led", "Serial", "default_machine", "calstore")
