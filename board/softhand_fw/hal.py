# SPDX-License-Identifier: MIT
"""The port boundary: which HAL backend this port uses, and the one ``Board`` built on it.

The contract every backend fills in (names, signatures, units) is hal_api.py. Two backends:

- ``hal_machine``: MicroPython's ``machine``/``time`` (DESIGN "HAL"); the unix VM with a fake ``machine``
  (the simulator, tests) takes this path too;
- ``hal_circuitpy``: CircuitPython, which has no ``machine`` module (issue 8).

``app.build()`` calls :func:`backend` once and hands the module to :class:`Board`; nothing here or in a
backend rebinds another module's names at import, so what runs is what the reader sees.
"""
from . import config


def circuitpython():
    """True on CircuitPython, and on the MicroPython VM tests of that backend (tests/cpfake: a ``machine``
    that refuses to import, as on CircuitPython). CPython (host unit tests) is never CircuitPython: it
    injects fake machines."""
    import sys
    if sys.implementation.name in ("circuitpython", "cpython"):
        return sys.implementation.name == "circuitpython"
    try:
        import machine  # noqa: F401
    except ImportError:
        return True
    return False


def backend():
    """The HAL backend module of this port (hal_machine or hal_circuitpy; see hal_api.py)."""
    if circuitpython():
        from . import hal_circuitpy as be
    else:
        from . import hal_machine as be
    return be


class Board:
    """All hardware of one profile (profiles.py) on backend ``hal`` (a module with hal_api's names).

    ``machine``: injected (a test fake) or None = ``hal.default_machine(clock)``; ``clock``: a Clock (virtual
    time in tests) or None = ``hal.Clock()``. Attributes: ``.bend``, ``.force`` (3-tuples of inputs with
    read_u16() -> 0..65535), ``.press`` (same, or None without pressure sensors), ``.valves`` (3 Valves),
    ``.button``/``.led`` (or None), ``.mux`` (mux.Mux or None), ``.clock``, ``.machine``, ``.profile`` and
    ``.hal`` (the backend, e.g. for its Serial).
    """

    def __init__(self, profile, hal, machine=None, clock=None):
        self.hal = hal
        self.profile = profile
        self.clock = clock if clock is not None else hal.Clock()
        m = machine if machine is not None else hal.default_machine(self.clock)
        self.machine = m
        # ESP32's ADC needs 11 dB attenuation for the 0..3.1 V range; a backend whose ADC reads it already
        # (CircuitPython's) ignores the flag
        atten = profile.get("adc_atten", profile.get("name") == "esp32s3")
        self.mux = None
        if profile.get("adc_mux"):
            from . import mux as muxmod
            mp = profile["adc_mux"]
            self.mux = muxmod.Mux(m, self.clock, hal.AnalogIn(m, mp["sig"], atten), mp["sel"],
                                  mp.get("settle_us", 20))

        def chan(c):
            if isinstance(c, tuple) and c[0] == "mux":
                if self.mux is None:
                    raise ValueError("profile uses a mux channel but has no adc_mux")
                return muxmod.MuxChannel(self.mux, c[1])
            return hal.AnalogIn(m, c, atten)

        self.bend = tuple(chan(c) for c in profile["bend"])
        self.force = tuple(chan(c) for c in profile["force"])
        p = profile.get("pressure")
        self.press = tuple(chan(c) for c in p) if p else None
        freq = profile.get("pwm_freq_hz", config.PWM_FREQ_HZ)
        self.valves = tuple(hal.Valve(m, v, freq) for v in profile["valves"])
        self.button = hal.Button(m, profile["button"]) if profile.get("button") is not None else None
        self.led = hal.Led(m, profile["led"]) if profile.get("led") is not None else None

    def vent_all(self):
        for v in self.valves:
            v.duty_u16(0)
