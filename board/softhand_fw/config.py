"""Named constants of the firmware, with units in their names (DESIGN "Timing constants").

Thesis numbers converted to the board's integer units: duty in duty_u16 (0..65535 = 0..100 %), force in mN,
time in us or ms. Values a lab user may tune at run time are only the *defaults* of softhand_fw.params.Params
(``set <key> <int>``); the rest are fixed here.
"""
try:
    from micropython import const
except ImportError:  # CPython (unit tests)
    def const(v):
        return v

# --- control loop -------------------------------------------------------------------------------------
CONTROL_PERIOD_US = const(5000)   # 200 Hz control step for the whole hand (thesis fed sensors at 100 Hz)
CONTROL_PERIOD_MS = const(5)
MAX_DT_US = const(20000)          # a step after a stall counts at most this much time (timers stay sane)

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
VALVE_HYST_U16 = const(1376)

# --- thesis approach / calibration ramp (thesis 5.5, 5.7: +2 % duty every 200 ms) ----------------------
RAMP_STEP_U16 = const(1311)       # 2 % of 65535
RAMP_PERIOD_MS = const(200)
MAX_CLOSURE_U16 = const(58982)    # 90 %: the approach never asks for more
SWEEP_MAX_U16 = const(52428)      # 80 %: the thesis's free-space sweep top (5.1.2, 5.1.3)
SWEEP_REST_MS = const(2000)       # vented pause between sweep cycles (finger returns to flat)
NO_OBJECT_MS = const(1000)        # at max closure this long without contact -> NO_OBJECT, vent
RELEASE_MS = const(1000)          # venting time before a released finger reports IDLE

# --- PI force controller (thesis eq. 3.15; gains of 5.7: Kp 10 %/N, Ki 1.5 %/(N s)) ---------------------
KP_U16_PER_N = const(6554)        # 10 % duty per N of error
KI_U16_PER_NS = const(983)        # 1.5 % duty per N s of accumulated error
GAIN_MAX = const(20000)           # largest settable kp_u16_per_N (a product with ERR_MAX_MN stays < 2**30)
KI_MAX = const(10000)             # largest settable ki_u16_per_Ns (see pi.py for the range argument)
ERR_MAX_MN = const(50000)         # the force error fed to the PI is clamped to +-50 N
HOLD_TOL_MN = const(100)          # "holding at target" when |error| <= max(HOLD_TOL_MN, target / 10) ...
HOLD_MS = const(100)              # ... for this long

# --- estimation and contact detection (thesis 3.3.3, 5.5) ----------------------------------------------
IIR_SHIFT = const(2)              # first-order low-pass, alpha = 1/4 per step: time constant ~17 ms
CONTACT_SAMPLES = const(3)        # F_c above threshold on 3 consecutive steps (15 ms) = contact
LOST_MS = const(200)              # F_c below half the contact level this long while holding = LOST
DEFAULT_THRESHOLD_MN = const(400) # used only if a calibration gives none (thesis finger 2: 0.4 N)
STIFF_DF_MN = const(300)          # stiffness cue once F_c rose this much after contact (thesis 5.6)
STIFF_RIGID_CDEG_PER_N = const(300)  # slope below 3 deg per N of contact force = rigid, else soft

# --- limits (faults vent and latch until `clear`) -----------------------------------------------------
MAX_DUTY_U16 = const(62258)       # 95 %: the output check, independent of the controllers' own clamps
MAX_INFLATE_MS = const(20000)     # open-loop inflation (approach, sweep, manual) longer than this = fault
FORCE_CEILING_MN = const(5000)    # crush guard on the contact force (thesis 5.8: 2/2/4 N crushes cups)
MAX_PRESSURE_PA = const(75000)    # supply is 65 kPa in the thesis; above 75 kPa something is wrong
PRESSURE_PMAX_PA = const(689476)  # ASDX 0..100 psi gauge full scale
RAIL_MARGIN = const(64)           # counts within 64 of 0 or 65535 = at a rail
RAIL_MS = const(50)               # ... for this long = open or shorted divider
PRESS_RAIL_LO = const(3277)       # ratiometric sensor output below 5 % or above 95 % of supply = broken
PRESS_RAIL_HI = const(62258)
LIMIT_SAMPLES = const(3)          # pressure / ceiling above limit on 3 consecutive steps trips

# --- button and LED (issue 5) -------------------------------------------------------------------------
BUTTON_DEBOUNCE_MS = const(20)    # the raw level must agree for 20 ms to change the debounced state
LONG_PRESS_MS = const(1000)       # held >= 1 s = long press (next preset), fired once while held
LED_SLOT_MS = const(100)          # LED patterns are 20 slots of 100 ms (a 2 s frame); see led.py

# --- watchdog (issue 5) -------------------------------------------------------------------------------
WDT_TIMEOUT_MS = const(2000)      # rp2 allows up to 8388 ms; esp32 any
WDT_FEED_MS = const(200)          # machine.Timer period that feeds while the loop is alive
HEARTBEAT_MAX_MS = const(1000)    # a main loop silent this long is stalled: stop feeding -> reset

# --- telemetry and serial -----------------------------------------------------------------------------
TELE_DEFAULT_HZ = const(100)      # what `tele` is usually asked for; the board starts with telemetry OFF
TELE_MAX_HZ = const(1000)         # accepted; records are produced at most once per control step
SERIAL_MAX_BYTES_PER_LOOP = const(256)
CALIB_MAX_BYTES = const(4096)      # = softhand_shared.calib.MAX_FILE_BYTES (a degree-10 file is ~1 KB)
