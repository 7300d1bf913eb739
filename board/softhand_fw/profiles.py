# SPDX-License-Identifier: MIT
"""Board profiles: which pin carries which logical channel.

A channel is either an ``int`` (a native ADC-capable GPIO number) or ``("mux", n)``: channel ``n`` of a
CD74HC4067 16-way analog multiplexer whose common pin goes to ``adc_mux["sig"]`` and whose select lines
S0..S3 go to ``adc_mux["sel"]``. ``pressure`` is ``None`` when the hand has no pressure sensors.

Wiring (both profiles): every bend sensor and FSR sits between 3V3 and the ADC node, with the divider
resistor (``divider_ohm``, 47 kOhm by default, thesis 5.1.1) from the node to GND, so
V_O = V_I * R_E / (R_S + R_E) (the corrected thesis eq. 3.1). Valves are driven through a logic-level
MOSFET from the PWM pin (high = open). The button connects its pin to GND (internal pull-up).
The simulator emulates exactly these pins for the profile it is started with.
"""

PROFILES = {
    # Raspberry Pi Pico (RP2040): only 3 external ADC inputs, so all 9 analog channels go through one
    # CD74HC4067 on ADC0 (GP26). Select lines GP2..GP5, valves on GP10..GP12, button GP15, LED GP25.
    "pico": {
        "name": "pico",
        "adc_mux": {"sig": 26, "sel": (2, 3, 4, 5), "settle_us": 20},
        "bend": (("mux", 0), ("mux", 1), ("mux", 2)),
        "force": (("mux", 3), ("mux", 4), ("mux", 5)),
        "pressure": (("mux", 6), ("mux", 7), ("mux", 8)),
        "valves": (10, 11, 12),
        "button": 15,
        "led": 25,
        "divider_ohm": 47000,
    },
    # ESP32-S3 DevKitC: ten ADC1 inputs (GPIO1..GPIO10), enough for 9 native channels, no mux.
    # ADC1 only (ADC2 is unusable while Wi-Fi runs). Attenuation 11 dB for a 0..3.1 V range.
    "esp32s3": {
        "name": "esp32s3",
        "adc_mux": None,
        "bend": (1, 2, 3),
        "force": (4, 5, 6),
        "pressure": (7, 8, 9),
        "valves": (11, 12, 13),
        "button": 0,
        "led": 21,
        "divider_ohm": 47000,
    },
}

DEFAULT_PROFILE = "pico"
PROFILE_FILE = "/softhand_profile"


def select(name=None):
    """Return the profile dict: ``name``, else the one named in PROFILE_FILE, else DEFAULT_PROFILE."""
    if name is None:
        try:
            with open(PROFILE_FILE) as f:
                name = f.read().strip()
        except OSError:
            name = DEFAULT_PROFILE
    if name not in PROFILES:
        raise ValueError("unknown board profile %r (known: %s)" % (name, ", ".join(sorted(PROFILES))))
    return PROFILES[name]
