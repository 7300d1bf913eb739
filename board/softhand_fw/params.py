"""Run-time tunable parameters (``set <key> <int>`` / ``get <key>`` / ``params``), with ranges.

One ``Params`` object is shared by every finger; its attributes are plain ints read by the control step.
``KEYS`` lists (key, attribute, lo, hi, meaning): the `set` command refuses keys not listed and values
outside [lo, hi] (ERR range) and changes nothing then. Defaults come from config.py.
"""
from . import config

KEYS = (
    ("kp", "kp_u16_per_N", 0, config.GAIN_MAX, "PI proportional gain, duty_u16 per N (thesis 10 %/N = 6554)"),
    ("ki", "ki_u16_per_Ns", 0, config.KI_MAX, "PI integral gain, duty_u16 per N s (thesis 1.5 %/(N s) = 983)"),
    ("ramp_step", "ramp_step_u16", 1, 13107, "approach/sweep ramp increment, duty_u16 (thesis 2 % = 1311)"),
    ("ramp_ms", "ramp_period_ms", 5, 2000, "approach/sweep ramp period, ms (thesis 200)"),
    ("ramp_start", "ramp_start_u16", 0, 32768, "approach starts at this duty_u16 (thesis 0)"),
    ("max_closure", "max_closure_u16", 0, 65535, "approach and PI output ceiling, duty_u16 (90 % = 58982)"),
    ("sweep_max", "sweep_max_u16", 0, 65535, "sweep ramp top, duty_u16 (thesis 80 % = 52428)"),
    ("max_duty", "max_duty_u16", 0, 65535, "fault MAX_DUTY above this output, duty_u16 (95 % = 62258)"),
    ("max_inflate_ms", "max_inflate_ms", 100, 600000, "fault INFLATION_TIME: open-loop inflation longer than this, ms"),
    ("ceiling", "ceiling_mN", 100, 50000, "fault FORCE_CEILING: contact force above this, mN"),
    ("max_pressure", "max_pressure_Pa", 1000, 500000, "fault PRESSURE: chamber pressure above this, Pa"),
    ("pi_bumpless", "pi_bumpless", 0, 1, "1: PI starts without the proportional kick (I = u0 - P(e0)); 0: thesis"),
    ("contact_n", "contact_samples", 1, 50, "consecutive steps above threshold for contact"),
    ("th1", "th1_mN", 0, 20000, "contact threshold finger 1, mN (0 = calibration's)"),
    ("th2", "th2_mN", 0, 20000, "contact threshold finger 2, mN (0 = calibration's)"),
    ("th3", "th3_mN", 0, 20000, "contact threshold finger 3, mN (0 = calibration's)"),
)


class Params:
    def __init__(self):
        self.kp_u16_per_N = config.KP_U16_PER_N
        self.ki_u16_per_Ns = config.KI_U16_PER_NS
        self.ramp_step_u16 = config.RAMP_STEP_U16
        self.ramp_period_ms = config.RAMP_PERIOD_MS
        self.ramp_start_u16 = 0
        self.max_closure_u16 = config.MAX_CLOSURE_U16
        self.sweep_max_u16 = config.SWEEP_MAX_U16
        self.max_duty_u16 = config.MAX_DUTY_U16
        self.max_inflate_ms = config.MAX_INFLATE_MS
        self.ceiling_mN = config.FORCE_CEILING_MN
        self.max_pressure_Pa = config.MAX_PRESSURE_PA
        self.contact_samples = config.CONTACT_SAMPLES
        self.pi_bumpless = 0
        self.th1_mN = 0
        self.th2_mN = 0
        self.th3_mN = 0

    def find(self, key):
        for k in KEYS:
            if k[0] == key:
                return k
        return None

    def as_dict(self):
        return {k[0]: getattr(self, k[1]) for k in KEYS}
