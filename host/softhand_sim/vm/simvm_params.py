# SPDX-License-Identifier: MIT
"""Every number of the simulated hand in one place, with where it comes from.

Sources: "thesis X.Y" = thesis-force-control-soft-hands.txt (section); "datasheet" = the parts named in
/work/shared/reference/plant-parameters.md; "unverified" = a plausible default chosen so the plant shows the
thesis's behaviour, not a measured fact. Units are in the names (SI unless said: kPa, ml, deg, N, s).

``hand(plant_seed)`` draws the part-to-part spread of the three fingers (thesis 5.3: the hand-made fingers
differ), ``object_params(kind, seed, overrides)`` the object (one cup differs from the next: thesis 5.8
made 10 attempts per force level). Both are pure functions of their seeds, the same on MicroPython and
CPython (simvm_rng).
"""
from simvm_rng import Rng

# --- pneumatics -------------------------------------------------------------------------------------------
SUPPLY_KPA = 65.0            # thesis 5.1.2 / 5.7: regulated 65 kPa input
PWM_FREQ_HZ = 60             # thesis 4.1.2
VALVE_OPEN_US = 3500         # SMC VQ110U: opens ~3.5 ms after the command (datasheet, unverified)
VALVE_CLOSE_US = 2000        # ... closes ~2 ms after (datasheet, unverified); shorter pulses give no flow
TUBE_ML = 1.0                # valve outlet + tubing dead volume (unverified)
CHAMBER_ML = 6.0             # finger chamber (90 mm PneuFlex-type finger, thesis 4.1.1; volume unverified)
# Valve orifice: fill time constant per ml of volume behind it; venting through the exhaust is slower.
# Chosen so 0..80 % duty gives ~0..52 kPa with the thesis's 65 kPa supply (thesis 5.1.2 says 0..60 kPa)
# and the unfiltered chamber ripples by tens of kPa at 60 Hz (thesis Fig. 5.5). unverified.
FILL_MS_PER_ML = 0.85
VENT_OVER_FILL = 1.6
# Pneumatic low-pass filter (thesis 4.1.2, 5.2): syringe = capacitance, pipe cleaner = restriction.
LPF_DEFAULT_ML = 30          # thesis 5.2 chose 30 ml (20 ml faster but rippling more, 40 ml slow)
PIPE_CLEANER_MS = 25.0       # restriction time constant into the chamber (unverified; thesis: length hardly matters)
PIPE_CLEANER_CM = 10.0       # nominal length; the restriction scales with length ** 0.25 (weak, thesis 5.2)
LEAK_TAU_S = 0.05            # injected "leak" fault: chamber vents with this time constant (unverified)

# --- bending (thesis 5.1.2, 5.6; angle/pressure slope unverified) ----------------------------------------
BEND_DEG_PER_KPA = 3.0       # quasi-static free bending slope above the dead band
BEND_DEAD_KPA = 6.0          # silicone needs some pressure before it bends
BEND_SAT_KPA = 220.0         # mild stiffening: angle = k x / (1 + x / sat); 65 kPa -> ~135 deg (> 120, thesis 5.3)
BEND_TAU_S = 0.08            # first-order lag of the silicone finger (unverified; the thesis's 100 ms ramps lag visibly)
FINGER_N_PER_DEG = 0.12      # force the finger exerts per degree it is held short of its free angle
                             # (unverified; gives ~2.5 N at ~50 % duty on a can touched at 40 %, thesis 5.7)
VIB_N_PER_KPA = 0.05         # FSR shake per kPa of pressure ripple (unfiltered chamber, thesis 5.2 Fig. 5.6)
VIB_DEG_PER_KPA = 0.15       # bend-sensor shake per kPa of ripple
VIB_TAU_S = 0.008            # high-pass (~20 Hz corner) isolating the 60 Hz ripple from slow inflation (unverified)

# --- sensors ----------------------------------------------------------------------------------------------
VCC = 3.3
DIVIDER_OHM = 47000          # thesis 5.1.1 recommended 47 kOhm; profiles.py divider_ohm
FLEX_R0_OHM = 30000.0        # thesis Fig. 3.2: ~30 kOhm flat
FLEX_R90_OHM = 70000.0       # ... ~70 kOhm at 90 deg -> R = R0 (1 + s theta)
FLEX_SPREAD = 0.08           # part-to-part (Spectra Symbol +-30 % on new parts; thesis lot closer, unverified)
FSR_US_PER_N = 80.0          # Interlink 400 series, Adafruit fit F[N] ~ G[uS] / 80 (datasheet)
FSR_TURN_ON_N = 0.2          # turn-on ~0.2 N (datasheet); below it the conductance falls steeply
FSR_LEAK_US = 0.05           # unloaded > 10 MOhm (datasheet): 20 MOhm
FSR_GAIN_SPREAD = 0.06       # part-to-part +-6 % (datasheet)
FSR_NOISE_N = 0.15           # thesis 5.1.3: 15.97 g std on a 108.2 g load: the cap, in N ...
FSR_NOISE_REL = 0.148        # ... of a noise multiplicative in the conductance (15.97 / 107.65)
FSR_NOISE_TAU_S = 0.02       # noise correlation time: slow wander as in the thesis's 100 Hz traces (unverified)
FSR_HYST = 0.10              # ~+10 % on unloading (datasheet)
FSR_HYST_TAU_S = 3.0         # how long the loading history is remembered (unverified)
FSR_DRIFT_PER_DECADE = 0.03  # < 5 % per decade of time under load (datasheet)
# internal (bend-induced) force F_i(theta), thesis 3.3 / 5.3: non-linear, different on each finger,
# still rising beyond 120 deg. g(theta) = G (theta/120)^p + B sin(pi theta / W) for theta > 0.
INTERNAL_G_N = (2.2, 4.5)    # value at 120 deg, uniform range (thesis Fig. 5.9 reaches a few N; unverified)
INTERNAL_P = (1.5, 2.6)      # exponent range (non-linear; thesis Fig. 3.5)
INTERNAL_BUMP_N = (-0.35, 0.35)
INTERNAL_BUMP_W_DEG = (110.0, 170.0)
PRESSURE_PMAX_KPA = 689.476  # ASDX AVX100PGAA5, 0..100 psi gauge (thesis 4.1.2 footnote)
# ratiometric 10..90 % of supply (Honeywell transfer function)

# --- ADC (RP2040 by default) ------------------------------------------------------------------------------
ADC_BITS = 12
ADC_NOISE_LSB = 2.8          # ENOB ~8.7 (pico-feedback #91)
ADC_DNL_CODES = (512, 1536, 2560, 3584)  # RP2040-E11 differential non-linearity spikes
ADC_DNL_HALF_WIDTH = 3       # those codes swallow +-3 neighbours (DNL ~ +6 LSB)
ESP32_VREF_SPREAD = 0.06     # ESP32: reference 1.0..1.2 V part to part (ESP-IDF docs)
ESP32_FULL_SCALE_V = 3.1     # 11 dB attenuation
ESP32_KNEE_V = 2.45          # above ~2450 mV the 11 dB range compresses (ESP-IDF docs)

# --- hand motion (thesis 5.8: lift 30 cm, rotate +-90 deg about x) --------------------------------------
G = 9.81
LIFT_DEFAULT_S = 1.0         # minimum-jerk move durations (unverified: a person moving a handle)
ROTATE_DEFAULT_S = 1.0
GRIP_RADIUS_M = 0.05         # distance of the object's centre from the rotation axis (unverified)
SLIP_DROP_M = 0.02           # slipping this far out of the grip = dropped
OBJECT_MOBILITY = 30.0       # deg/(N s): a lifted object slides sideways until F1 + F2 = F3 (thesis 5.8)

# --- objects ----------------------------------------------------------------------------------------------
# contact_deg: finger angle at first touch; k_n_per_deg: object stiffness seen at the finger
# (force per degree the finger pushes past contact); k2: stiffening per degree; crush_n: yield force
# (mean, std; None = never yields in the hand's range); mu: friction coefficient against silicone;
# mass_kg; lever: torque arm of gravity about the grip in units of the contact patch (how hard a rotated
# object twists out of the grip; unverified); spreads are drawn from ``seed``.
# Tuned so thesis tables 5.1/5.2 come out plausibly: plastic cup held without damage at 0.5/0.5/1 N,
# paper cup at 1/1/2 N, both crushed at 2/2/4 N, 0.25/0.25/0.5 N drops the paper cup (and often the
# plastic one); eggs never break (thesis 5.8). Contact angles: thesis 5.5/5.6 (can touched at 40 % duty,
# plastic cup lets the finger reach only ~30 deg).
OBJECTS = {
    "rigid": dict(contact_deg=55.0, k_n_per_deg=4.0, k2=0.0, crush_n=None, mu=0.45, mass_kg=0.30,
                  lever=2.0, post_yield=1.0),
    "soft": dict(contact_deg=45.0, k_n_per_deg=0.035, k2=0.02, crush_n=None, mu=0.9, mass_kg=0.08,
                 lever=2.0, post_yield=1.0),
    "plastic_cup": dict(contact_deg=22.0, k_n_per_deg=0.12, k2=0.0, crush_n=(1.55, 0.30), mu=(0.6, 0.08),
                        mass_kg=0.010, lever=(5.5, 1.2), post_yield=0.45),
    "paper_cup": dict(contact_deg=20.0, k_n_per_deg=0.20, k2=0.0, crush_n=(2.45, 0.40), mu=(0.30, 0.04),
                      mass_kg=0.012, lever=(6.5, 1.2), post_yield=0.45),
    "egg": dict(contact_deg=28.0, k_n_per_deg=1.5, k2=0.0, crush_n=None, mu=0.5, mass_kg=0.006,
                lever=1.5, post_yield=1.0),
}
OBJECT_ANGLE_SPREAD_DEG = 2.0   # placement varies a little between attempts


def _draw(rng, v):
    """A (mean, std) tuple -> a clipped normal draw; a plain number -> itself."""
    if isinstance(v, tuple):
        x = rng.gauss(v[0], v[1])
        lo = v[0] - 2.5 * v[1]
        if x < lo:
            x = lo
        return x
    return v


def hand(plant_seed):
    """Per-finger parameters of the hand ``plant_seed`` (a list of 3 dicts, finger 1..3)."""
    out = []
    for i in range(3):
        r = Rng(0x51A7, plant_seed, i + 1)
        r0 = FLEX_R0_OHM * (1.0 + r.gauss(0.0, FLEX_SPREAD))
        r90 = FLEX_R90_OHM * (1.0 + r.gauss(0.0, FLEX_SPREAD))
        if r90 < r0 * 1.6:
            r90 = r0 * 1.6
        f = dict(
            finger=i + 1,
            r0_ohm=r0,
            flex_s_per_deg=(r90 / r0 - 1.0) / 90.0,
            bend_deg_per_kpa=BEND_DEG_PER_KPA * (1.0 + r.gauss(0.0, 0.07)),
            bend_dead_kpa=BEND_DEAD_KPA * (1.0 + r.gauss(0.0, 0.15)),
            bend_tau_s=BEND_TAU_S * (1.0 + r.gauss(0.0, 0.1)),
            finger_n_per_deg=FINGER_N_PER_DEG * (1.0 + r.gauss(0.0, 0.1)),
            fill_ms_per_ml=FILL_MS_PER_ML * (1.0 + r.gauss(0.0, 0.08)),
            fsr_gain=1.0 + r.gauss(0.0, FSR_GAIN_SPREAD),
            internal_g_n=r.uniform(INTERNAL_G_N[0], INTERNAL_G_N[1]),
            internal_p=r.uniform(INTERNAL_P[0], INTERNAL_P[1]),
            internal_bump_n=r.uniform(INTERNAL_BUMP_N[0], INTERNAL_BUMP_N[1]),
            internal_bump_w_deg=r.uniform(INTERNAL_BUMP_W_DEG[0], INTERNAL_BUMP_W_DEG[1]),
            hyst=FSR_HYST * (1.0 + r.gauss(0.0, 0.2)),
            drift_per_decade=FSR_DRIFT_PER_DECADE * r.uniform(0.3, 1.0),
            vib_n_per_kpa=VIB_N_PER_KPA * (1.0 + r.gauss(0.0, 0.2)),
        )
        out.append(f)
    return out


def object_params(kind, seed, overrides=None):
    """Parameters of one object instance (dict) or None for kind "none"; ``overrides`` wins."""
    if kind in (None, "none"):
        return None
    if kind not in OBJECTS:
        raise ValueError("unknown object kind %r" % (kind,))
    base = OBJECTS[kind]
    r = Rng(0x0B1E, seed)
    o = {"kind": kind}
    for k in ("contact_deg", "k_n_per_deg", "k2", "crush_n", "mu", "mass_kg", "lever", "post_yield"):
        o[k] = _draw(r, base[k])
    ang = o["contact_deg"]
    o["contact_deg"] = [ang + r.gauss(0.0, OBJECT_ANGLE_SPREAD_DEG * 0.5) for _ in range(3)]
    if overrides:
        for k in overrides:
            if k == "kind":
                continue
            v = overrides[k]
            if k == "contact_deg" and not isinstance(v, (list, tuple)):
                v = [float(v)] * 3
            o[k] = v
    return o
