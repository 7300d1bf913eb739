# SPDX-License-Identifier: MIT
"""Run-time tunable parameters (``set <key> <int>`` / ``get <key>`` / ``params``), with ranges.

One ``Params`` object is shared by every finger; its attributes are plain ints read by the control step.
``KEYS`` lists (key, attribute, lo, hi): the `set` command refuses keys not listed and values
outside [lo, hi] (ERR range) and changes nothing then. Defaults come from config.py.
"""
from softhand_shared import const

from . import config

# Constants of this stage only (named, with units; config.py holds the shared ones).
_MAX_DUTY_U16 = const(62258)  # 95 %: the output check, independent of the controllers' own clamps
_MAX_INFLATE_MS = const(20000)  # open-loop inflation (approach, sweep, manual) longer than this = fault
_FORCE_CEILING_MN = const(5000)  # crush guard on the contact force (thesis 5.8: 2/2/4 N crushes cups)
_MAX_PRESSURE_PA = const(75000)
_FF_H_MAX = const(20000)     # ctl 2 plant slope, duty_u16 per N (= pi_ff._H_MAX: h * 50000 mN < 2**30)
_FF_TAU_MS = const(60)       # ctl 2 reference model / pulse time constant, ms (DESIGN "Force control")
_FF_KICK_PCT = const(40)     # ctl 2 fill / vent pulse, % of the feedforward duty step  # supply is 65 kPa in the thesis; above 75 kPa something is wrong

# (key, attribute, lo, hi). Meanings (units in the attribute names):
#   kp, ki: PI gains, duty_u16 per N / per N s (thesis 10 %/N = 6554, 1.5 %/(N s) = 983)
#   ramp_step, ramp_ms, ramp_start: approach/sweep ramp (thesis +2 % = 1311 every 200 ms, from 0; ramp_start
#        13763 = config.VALVE_MIN_DUTY_U16 starts the approach at the valve's flow threshold, 21 % at 60 Hz)
#   max_closure: approach and PI output ceiling (90 % = 58982); sweep_max: sweep top (thesis 4.3: 90 % = 58982)
#   max_duty: MAX_DUTY fault above this output (95 %); max_inflate_ms: INFLATION_TIME fault (open loop)
#   ceiling: FORCE_CEILING fault on F_c, mN; max_pressure: PRESSURE fault, Pa
#   pi_bumpless: 1 = PI starts without the proportional kick (I = u0 - P(e0)), 0 = thesis (I = u0)
#   contact_n: consecutive steps above threshold for contact; th1..th3: contact thresholds, mN (0 = calib's)
#   ctl: force controller (pi.py), 0 = thesis PI (kp, ki), 1 = two-degree-of-freedom PI (kp2, ti_ms, sp_pct,
#        hold_pct), 2 = feedforward + PI trim (kp2, ti_ms, hold_pct, ff_h, ff_tau, ff_kick); a change while
#        holding is bumpless
#   ff_h: ctl 2 nominal plant slope, duty_u16 per N (0 = the default, pi_ff._H_DEFAULT); ff_tau: its
#        reference-model / pulse time constant, ms; ff_kick: fill/vent pulse, % of the feedforward step
#   kp2: ctl 1 gain, duty_u16 per N; ti_ms: ctl 1 integral time, ms; sp_pct: setpoint weight of its P term, %;
#   hold_pct: ctl 1 gains in the quiet hold phase, % of the full ones (100 = no quiet phase)
#   est: contact-force estimator, 0 = thesis (F_m - F_i), 1 = FSR creep/hysteresis inverse first (estimation.py),
#        2 = 1 + the pressure channel fused while holding (estx.fuse_py)
#   det: contact detector, 0 = thesis threshold, 1 = per-angle-band thresholds + CUSUM (contact.py)
KEYS = (
    ("kp", "kp_u16_per_N", 0, config.GAIN_MAX),
    ("ki", "ki_u16_per_Ns", 0, config.KI_MAX),
    ("ramp_step", "ramp_step_u16", 1, 13107),
    ("ramp_ms", "ramp_period_ms", 5, 2000),
    ("ramp_start", "ramp_start_u16", 0, 32768),
    ("max_closure", "max_closure_u16", 0, 65535),
    ("sweep_max", "sweep_max_u16", 0, 65535),
    ("max_duty", "max_duty_u16", 0, 65535),
    ("max_inflate_ms", "max_inflate_ms", 100, 600000),
    ("ceiling", "ceiling_mN", 100, 50000),
    ("max_pressure", "max_pressure_Pa", 1000, 500000),
    ("pi_bumpless", "pi_bumpless", 0, 1),
    ("contact_n", "contact_samples", 1, 50),
    ("th1", "th1_mN", 0, 20000),
    ("th2", "th2_mN", 0, 20000),
    ("th3", "th3_mN", 0, 20000),
    ("ctl", "ctl", 0, 2),
    ("kp2", "kp2_u16_per_N", 0, config.GAIN_MAX),
    ("ti_ms", "ti_ms", config.TI_MIN_MS, config.TI_MAX_MS),
    ("sp_pct", "sp_pct", 0, 100),
    ("hold_pct", "hold_pct", 1, 100),
    ("ff_h", "ff_h", 0, _FF_H_MAX),
    ("ff_tau", "ff_tau", 5, 2000),
    ("ff_kick", "ff_kick", 0, 400),
    ("est", "est", 0, 2),
    ("det", "det", 0, 1),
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
        self.max_duty_u16 = _MAX_DUTY_U16
        self.max_inflate_ms = _MAX_INFLATE_MS
        self.ceiling_mN = _FORCE_CEILING_MN
        self.max_pressure_Pa = _MAX_PRESSURE_PA
        self.contact_samples = config.CONTACT_SAMPLES
        self.pi_bumpless = 0
        self.th1_mN = 0
        self.th2_mN = 0
        self.th3_mN = 0
        self.ctl = config.CTL_DEFAULT
        self.kp2_u16_per_N = config.KP2_U16_PER_N
        self.ti_ms = config.TI2_MS
        self.sp_pct = config.SP2_PCT
        self.hold_pct = config.HOLD2_PCT
        self.ff_h = 0                 # duty_u16 per N (attribute = key: one string less in a 132 KB heap)
        self.ff_tau = _FF_TAU_MS      # ms
        self.ff_kick = _FF_KICK_PCT   # %
        self.est = config.EST_DEFAULT
        self.det = config.DET_DEFAULT

