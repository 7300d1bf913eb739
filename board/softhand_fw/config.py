# SPDX-License-Identifier: MIT
"""Named constants of the firmware, with units in their names (DESIGN "Timing constants").

Thesis numbers converted to the board's integer units: duty in duty_u16 (0..65535 = 0..100 %), force in mN,
time in us or ms. Values a lab user may tune at run time are only the *defaults* of softhand_fw.params.Params
(``set <key> <int>``); the rest are fixed here. A constant that only one stage uses is a private
``const`` at the top of that stage's file (valve.py, limits.py, finger.py, ...): no module global and no
interned name in a 128 KB heap. The DESIGN's timing constants and those the host reads stay here.
"""
from softhand_shared import const

# --- control loop -------------------------------------------------------------------------------------
CONTROL_PERIOD_US = const(5000)   # 200 Hz control step for the whole hand (thesis fed sensors at 100 Hz)
CONTROL_PERIOD_MS = const(5)

# --- valves (thesis 4.1.2: one solenoid valve per finger, 60 Hz PWM; SMC VQ110U timing) ----------------
PWM_FREQ_HZ = const(60)
PWM_PERIOD_US = const(16667)      # 1 / 60 Hz
VALVE_OPEN_US = const(3500)       # pulses shorter than this give no flow on the real valve
VALVE_CLOSE_US = const(2000)      # the valve closes ~2 ms after the command goes low
# Smallest duty whose on-time reaches VALVE_OPEN_US: ceil(3500 / 16667 * 65536) = 13763 (21.0 %).
VALVE_MIN_DUTY_U16 = const(13763)
# Hysteresis below the minimum pulse: once on, the valve stays at the minimum until the request falls
# below VALVE_MIN_DUTY_U16 - VALVE_HYST_U16 (about 0.35 ms of on-time), so a request hovering at the
# threshold does not chatter between "no flow" and "minimum flow".

# --- thesis approach / calibration ramp (thesis 5.5, 5.7: +2 % duty every 200 ms) ----------------------
RAMP_STEP_U16 = const(1311)       # 2 % of 65535
RAMP_PERIOD_MS = const(200)
MAX_CLOSURE_U16 = const(58982)    # 90 %: the approach never asks for more
SWEEP_MAX_U16 = const(58982)      # 90 %: the thesis's calibration sweep top (4.3), = MAX_CLOSURE_U16
SWEEP_REST_MS = const(500)        # vented pause at 0 % between sweep cycles (thesis: straight back up)

# --- PI force controller (thesis eq. 3.15; gains of 5.7: Kp 10 %/N, Ki 1.5 %/(N s)) ---------------------
KP_U16_PER_N = const(6554)        # 10 % duty per N of error
KI_U16_PER_NS = const(983)        # 1.5 % duty per N s of accumulated error
GAIN_MAX = const(20000)           # largest settable kp_u16_per_N (a product with ERR_MAX_MN stays < 2**30)
KI_MAX = const(10000)             # largest settable ki_u16_per_Ns (see pi.py for the range argument)
# ctl = 1 (pi.py set_2dof, issue 15): two-degree-of-freedom PI; defaults chosen on the simulated hand (DESIGN)
CTL_DEFAULT = const(1)            # param ctl: 0 = thesis PI, 1 = two-degree-of-freedom PI
EST_DEFAULT = const(1)            # param est: 0 = thesis F_c = F_m - F_i, 1 = creep/hysteresis inverse (issue 14)
DET_DEFAULT = const(1)            # param det: 0 = thesis threshold, 1 = angle bands + CUSUM (issue 14)
KP2_U16_PER_N = const(6554)       # 10 % duty per N (the thesis's Kp)
TI2_MS = const(120)               # integral time, ms (thesis Ki per 10 ms sample would be 67 ms: DESIGN)
SP2_PCT = const(50)               # setpoint weight b of the P term, %
HOLD2_PCT = const(10)             # gains in the quiet hold phase, % of the full ones
TI_MIN_MS = const(20)             # settable integral time range (pi.py's range argument needs >= 20 ms)
TI_MAX_MS = const(10000)
HOLD_TOL_MN = const(100)          # "holding at target" when |error| <= max(HOLD_TOL_MN, target / 10) ...

# --- estimation and contact detection (thesis 3.3.3, 5.5) ----------------------------------------------
CONTACT_SAMPLES = const(3)        # F_c above threshold on 3 consecutive steps (15 ms) = contact

# --- limits (faults vent and latch until `clear`) -----------------------------------------------------

# --- button and LED (issue 5) -------------------------------------------------------------------------

# --- watchdog (issue 5) -------------------------------------------------------------------------------

# --- telemetry and serial -----------------------------------------------------------------------------
_TELE_DEFAULT_HZ = const(100)     # what `tele` is usually asked for; the board starts with telemetry OFF
_SERIAL_MAX_BYTES_PER_LOOP = const(256)
CALIB_MAX_BYTES = const(4096)      # = softhand_shared.calib.MAX_FILE_BYTES (a degree-10 file is ~1 KB)


def int_array(n):
    """array('i') of n zeros, without first building a list of n ints (on a fragmented 128 KB heap a
    temporary 8n-byte block can be the allocation that fails)."""
    from array import array
    try:
        return array("i", bytes(4 * n))   # MicroPython: the bytes are copied raw (int32 items)
    except TypeError:
        return array("i", [0] * n)        # CPython refuses bytes for typecode "i"
