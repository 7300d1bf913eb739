# SPDX-License-Identifier: MIT
"""Physics of the simulated three-finger pneumatic hand: valves, pneumatic filter, bending, object, sensors.

Pure Python that runs unchanged on MicroPython and CPython (no numpy, no f-strings, own PRNG: simvm_rng),
so a (plant_seed, seed) pair gives the same hand and the same readings on both. All numbers come from
simvm_params (with their sources). Units: time in integer us for the clock, seconds (float) inside the
physics; pressure kPa; angle deg; force N.

Per finger (thesis chapter 4/5 and plant-parameters.md "A lumped plant"):

* Valve: 60 Hz PWM; the valve opens VALVE_OPEN_US after the command goes high (a shorter pulse gives no
  flow) and closes VALVE_CLOSE_US after it goes low. Open = supply (65 kPa) to the valve node, closed =
  the 3/2 valve vents that node.
* Pneumatics: valve node (tube + optional syringe, thesis 4.1.2 pneumatic LPF) -> restriction (pipe cleaner)
  -> chamber. Integrated with exact exponentials per node, operator-split per sub-step (~1 ms), so any step
  is stable and the 60 Hz ripple is resolved.
* Bending: first-order lag toward the free angle k x / (1 + x / sat) (x = pressure above a dead band);
  beyond 120 deg at high duty. Contact: the object pushes back with F = k d (1 + k2 d) for d = angle past
  the contact angle; the finger gives FINGER_N_PER_DEG per degree held short of its free angle; the
  linearised balance is integrated exactly, so a rigid can (k = 4 N/deg) stops the angle while the force
  rises and a woolly hat lets both rise (thesis 5.6).
* Cups yield above their crush force: a permanent set (contact angle moves in) and "deformed" stays.
* Object held between fingers 1+2 and 3 (thesis 4.1.1): lifted, it slides sideways until F1 + F2 = F3; it
  slips when mu * (F1 + F2 + F3) is less than the load from gravity, the lift's acceleration and the
  rotation's torque (thesis 5.8 protocol: lift 30 cm, rotate +-90 deg); slipping SLIP_DROP_M = dropped.
* Sensors (sense()): flex R = R0 (1 + s theta) (thesis eq. 3.3 inverted); FSR load = contact force +
  internal force g(theta) (thesis eq. 3.4, non-linear, per finger) + ripple shake, with hysteresis, creep
  drift and 0.15 N noise (thesis 5.1.3), conductance response F ~ G/80 uS with a 0.2 N turn-on; ASDX
  pressure output 10..90 % ratiometric; dividers as profiles.py documents; ADC codes (12 bit). The world
  adds the ADC's own per-read noise and DNL (simvm_world).
"""
import array
import math

from simvm_rng import Rng
import simvm_params as _P


class P:
    # the constants the physics needs, copied so simvm_params (the documented table) can be dropped
    # from the heap after set-up (simvm_world._release)
    BEND_SAT_KPA = _P.BEND_SAT_KPA
    CHAMBER_ML = _P.CHAMBER_ML
    DIVIDER_OHM = _P.DIVIDER_OHM
    ESP32_FULL_SCALE_V = _P.ESP32_FULL_SCALE_V
    ESP32_KNEE_V = _P.ESP32_KNEE_V
    ESP32_VREF_SPREAD = _P.ESP32_VREF_SPREAD
    FSR_HYST_TAU_S = _P.FSR_HYST_TAU_S
    FSR_LEAK_US = _P.FSR_LEAK_US
    FSR_NOISE_N = _P.FSR_NOISE_N
    FSR_NOISE_REL = _P.FSR_NOISE_REL
    FSR_NOISE_TAU_S = _P.FSR_NOISE_TAU_S
    FSR_TURN_ON_N = _P.FSR_TURN_ON_N
    FSR_US_PER_N = _P.FSR_US_PER_N
    G = _P.G
    GRIP_RADIUS_M = _P.GRIP_RADIUS_M
    LEAK_TAU_S = _P.LEAK_TAU_S
    LIFT_DEFAULT_S = _P.LIFT_DEFAULT_S
    LPF_DEFAULT_ML = _P.LPF_DEFAULT_ML
    OBJECT_MOBILITY = _P.OBJECT_MOBILITY
    PIPE_CLEANER_CM = _P.PIPE_CLEANER_CM
    PIPE_CLEANER_MS = _P.PIPE_CLEANER_MS
    PRESSURE_PMAX_KPA = _P.PRESSURE_PMAX_KPA
    PWM_FREQ_HZ = _P.PWM_FREQ_HZ
    ROTATE_DEFAULT_S = _P.ROTATE_DEFAULT_S
    SLIP_DROP_M = _P.SLIP_DROP_M
    SUPPLY_KPA = _P.SUPPLY_KPA
    TUBE_ML = _P.TUBE_ML
    VALVE_CLOSE_US = _P.VALVE_CLOSE_US
    VALVE_OPEN_US = _P.VALVE_OPEN_US
    VCC = _P.VCC
    VENT_OVER_FILL = _P.VENT_OVER_FILL
    VIB_DEG_PER_KPA = _P.VIB_DEG_PER_KPA
    VIB_TAU_S = _P.VIB_TAU_S


del _P

PS, PC, PSLOW, TH, FC, NOISE, ENV, TLOAD, MAXFC = 0, 1, 2, 3, 4, 5, 6, 7, 8   # Finger.s indices

CH_BEND = 0      # channel index = kind * 3 + finger - 1; 9 = not connected
CH_FORCE = 3
CH_PRESS = 6
N_CH = 10

# Integration sub-step. Every node is integrated with exact exponentials and the valve's open time inside
# a sub-step is placed exactly (closed, open, closed), so the pneumatics stay exact for steps much longer
# than their time constants, and the bending/contact balance is integrated exactly for the sub-step's
# pressure. 5 ms = one sub-step per 200 Hz control period (the firmware samples at exactly those
# instants); 3.3 per 60 Hz PWM period. It keeps the whole hand cheap enough for >= 20x real time with the
# firmware running (issue 3); tests and benchmarks that sample faster get shorter steps automatically.
SUBSTEP_US = 5000

FAULT_KINDS = ("leak", "stuck_open", "stuck_closed", "open", "short", "stuck_adc", "noise", "clear")


cold_import = None      # simvm_world's (set when it is imported: the VM); plain import on CPython


def _params():
    if cold_import is not None:
        return cold_import("simvm_params")
    import simvm_params
    return simvm_params


def min_jerk(t, t0, dur):
    """Minimum-jerk profile: (s, ds/dt, d2s/dt2) for a unit move from t0 lasting dur (seconds)."""
    if dur <= 0.0 or t >= t0 + dur:
        return 1.0, 0.0, 0.0
    if t <= t0:
        return 0.0, 0.0, 0.0
    x = (t - t0) / dur
    x2 = x * x
    s = x2 * x * (10.0 - 15.0 * x + 6.0 * x2)
    v = 30.0 * x2 * (1.0 - 2.0 * x + x2) / dur
    a = (60.0 * x - 180.0 * x2 + 120.0 * x2 * x) / (dur * dur)
    return s, v, a


class Move:
    """One axis of the hand's motion (lift height in m, or rotation in deg): min-jerk between targets."""

    def __init__(self, value=0.0):
        self.a = value
        self.b = value
        self.t0 = 0.0
        self.dur = 0.0

    def start(self, t, target, dur):
        self.a = self.value(t)
        self.b = float(target)
        self.t0 = t
        self.dur = dur

    def value(self, t):
        s, v, a = min_jerk(t, self.t0, self.dur)
        return self.a + (self.b - self.a) * s

    def vel_acc(self, t):
        s, v, a = min_jerk(t, self.t0, self.dur)
        d = self.b - self.a
        return d * v, d * a

    def moving(self, t):
        return self.dur > 0.0 and self.t0 <= t < self.t0 + self.dur

    def state(self):
        return [self.a, self.b, self.t0, self.dur]

    def restore(self, s):
        self.a, self.b, self.t0, self.dur = s[0], s[1], s[2], s[3]


class Finger:
    """One finger's parameters (``prm``, from simvm_params.hand) and state. The continuously changing
    state lives unboxed in ``s`` (array of doubles, indices PS, PC, PSLOW, TH, FC, NOISE, ENV, TLOAD,
    MAXFC): storing a float there leaves no long-lived float object behind, so the simulator does not
    fragment the heap the firmware allocates from (and no property functions cost heap either)."""

    def __init__(self, prm):
        self.prm = prm
        # s[PS] valve node pressure kPa, s[PC] chamber kPa, s[PSLOW] slow-filtered chamber (ripple
        # reference) kPa, s[TH] true angle deg, s[FC] true contact force N, s[NOISE] FSR noise N,
        # s[ENV] hysteresis envelope N, s[TLOAD] time under load s, s[MAXFC] largest contact force N
        self.s = array.array("d", bytes(8 * 9))
        self.jig = None       # finger held at this angle by a jig (calibrate bend)
        self.load_n = 0.0     # known external load on the FSR (calibrate force)
        self.valve = 0        # 0 ok, 1 stuck open, 2 stuck closed
        self.leak = False

    def internal_n(self, theta):
        """Bend-induced FSR load g(theta) in N (thesis 3.3): non-linear, per finger, 0 when flat."""
        if theta <= 0.0:
            return 0.0
        p = self.prm
        g = p["internal_g_n"] * math.pow(theta / 120.0, p["internal_p"])
        g += p["internal_bump_n"] * math.sin(math.pi * theta / p["internal_bump_w_deg"])
        return g if g > 0.0 else 0.0

    def state(self):
        return [list(self.s), self.jig, self.load_n, self.valve, self.leak]

    def restore(self, st):
        for i in range(len(st[0])):
            self.s[i] = st[0][i]
        self.jig, self.load_n, self.valve, self.leak = st[1], st[2], st[3], st[4]


class Plant:
    """The hand and the object. ``duty`` (list of 3 duty_u16) is written by the world; ``step_to(t_us)``
    integrates; ``sense(codes)`` writes 12-bit ADC codes (before ADC noise) per channel into ``codes``.

    Options (dict): lpf_ml (0/None = no filter; default 30), pipe_cleaner_cm, supply_kpa, pressure_sensor
    (bool, default True), adc ("rp2040" | "esp32s3"), substep_us (default SUBSTEP_US), divider_ohm,
    object ({"kind": ..., overrides...} or None).
    """

    def __init__(self, plant_seed=1, seed=1, options=None):
        o = options or {}
        self.plant_seed = int(plant_seed)
        self.seed = int(seed)
        self.hand = _params().hand(self.plant_seed)
        self.fingers = [Finger(p) for p in self.hand]
        self.rng = Rng(0x5E4, self.seed)
        self.duty = [0, 0, 0]
        self.t_us = 0
        self.sense_us = 0
        lpf = o.get("lpf_ml", P.LPF_DEFAULT_ML)
        self.lpf_ml = float(lpf) if lpf else 0.0
        self.pipe_cm = float(o.get("pipe_cleaner_cm", P.PIPE_CLEANER_CM))
        self.supply = float(o.get("supply_kpa", P.SUPPLY_KPA))
        self.pressure_sensor = bool(o.get("pressure_sensor", True))
        self.adc = o.get("adc", "rp2040")
        self.sub_us = int(o.get("substep_us", SUBSTEP_US))
        self.re = float(o.get("divider_ohm", P.DIVIDER_OHM))
        self.period_us = 1000000 // P.PWM_FREQ_HZ
        self.ch_fault = [0] * N_CH        # 0 ok, 1 open, 2 short, 3 stuck
        self._fault_until = 0             # latest noise-burst end (us): the slow sensing path until then
        g = Rng(0x6A55, self.seed)       # unit normals for the FSR noise process (one PRNG draw each)
        # filled in place: a list of 256 fresh floats would be scattered across the heap between the
        # garbage of their own computation and fragment it for the firmware
        self._gauss = array.array("d", bytes(8 * 256))
        for i in range(256):
            self._gauss[i] = g.gauss()
        self.burst_until = [0] * N_CH     # noise burst end (us)
        self.burst_lsb = [0.0] * N_CH
        self.vref = 1.0
        if self.adc == "esp32s3":
            self.vref = 1.0 + Rng(0xAD0, self.plant_seed).gauss(0.0, P.ESP32_VREF_SPREAD * 0.5)
        self.z = Move(0.0)       # lift height, m
        self.rot = Move(0.0)     # rotation about x, deg
        self.obj = None
        self.events = []         # (t_s, text) of notable physical events (yield, slip, drop)
        self._setup_pneumatics()
        self.place(o.get("object"))

    # ----- configuration ----------------------------------------------------------------------------
    def _setup_pneumatics(self):
        # node volumes and time constants per finger (thesis 4.1.2 Fig. 4.7; values simvm_params)
        self._fac = None
        self._sense_k = None
        self._vals = array.array("d", bytes(8 * 9))
        self.pn = []
        for f in self.fingers:
            fill = f.prm["fill_ms_per_ml"] * 1e-3
            if self.lpf_ml > 0.0:
                vs = P.TUBE_ML + self.lpf_ml
                vc = P.CHAMBER_ML
                tau_r = P.PIPE_CLEANER_MS * 1e-3 * math.pow(self.pipe_cm / P.PIPE_CLEANER_CM, 0.25)
            else:
                # no filter: the short tube makes valve outlet and chamber one node (tau_r = 0 = merged)
                vs = P.TUBE_ML + P.CHAMBER_ML
                vc = P.CHAMBER_ML
                tau_r = 0.0
            tau_fill = fill * vs
            tau_vent = tau_fill * P.VENT_OVER_FILL
            self.pn.append([vs, vc, tau_fill, tau_vent, tau_r])

    def place(self, spec):
        """Put an object in the hand's reach: spec {"kind": ..., overrides} or None/"none" to remove."""
        if isinstance(spec, str):
            spec = {"kind": spec}
        kind = spec.get("kind", "none") if spec else "none"
        self.place_prm(_params().object_params(kind, self.seed, spec))

    def place_prm(self, prm):
        """Put an object with resolved parameters (simvm_params.object_params) in reach; None removes."""
        if prm is None:
            self.obj = None
            return
        crush = prm["crush_n"]
        self.obj = {
            "prm": prm,
            "theta_c": array.array("d", prm["contact_deg"]),
            "crush": [crush, crush, crush],
            # m[0] sideways offset (deg of finger angle) towards finger 3, m[1] slip m, m[2] slip speed m/s
            "m": array.array("d", bytes(24)),
            "deformed": False, "dropped": False, "released": False,
            "gripped": False, "was_gripped": False,
        }

    def remove(self):
        self.obj = None

    def fault(self, kind, finger=None, channel=None, until_us=0, lsb=300.0):
        """Inject a fault. kind: leak | stuck_open | stuck_closed (finger 1..3) | open | short |
        stuck_adc | noise (channel index 0..8) | clear (everything)."""
        if kind == "clear":
            for f in self.fingers:
                f.valve = 0
                f.leak = False
            for i in range(N_CH):
                self.ch_fault[i] = 0
                self.burst_until[i] = 0
            self._fault_until = 0
            return
        if kind in ("leak", "stuck_open", "stuck_closed"):
            f = self.fingers[int(finger) - 1]
            if kind == "leak":
                f.leak = True
            else:
                f.valve = 1 if kind == "stuck_open" else 2
            return
        ch = int(channel)
        if kind == "open":
            self.ch_fault[ch] = 1
        elif kind == "short":
            self.ch_fault[ch] = 2
        elif kind == "stuck_adc":
            self.ch_fault[ch] = 3
        elif kind == "noise":
            self.burst_until[ch] = until_us
            self.burst_lsb[ch] = float(lsb)
            if until_us > self._fault_until:
                self._fault_until = until_us
        else:
            raise ValueError("unknown fault kind %r" % (kind,))

    def lift(self, height_m, dur_s=P.LIFT_DEFAULT_S):
        self.z.start(self.t_us * 1e-6, height_m, dur_s)

    def rotate(self, deg, dur_s=P.ROTATE_DEFAULT_S):
        self.rot.start(self.t_us * 1e-6, deg, dur_s)

    # ----- integration ------------------------------------------------------------------------------
    def _open_us(self, t0, t1, duty, T):
        """Time (us) the valve is open within [t0, t1) (t1 - t0 <= T) for a PWM duty_u16; every PWM period
        starts at k*T; the valve opens VALVE_OPEN_US after the rising edge, closes VALVE_CLOSE_US after
        the falling one (so a pulse shorter than the opening delay gives no flow at all)."""
        h = duty * T // 65536
        if h < P.VALVE_OPEN_US:
            return 0
        b = h + P.VALVE_CLOSE_US
        if b >= T:
            return t1 - t0         # off-time shorter than the closing delay: never closes
        a = P.VALVE_OPEN_US
        p0 = t0 % T
        p1 = p0 + (t1 - t0)
        # overlap of [p0, p1) with the open windows [a, b) and [a + T, b + T)
        lo = a if a > p0 else p0
        hi = b if b < p1 else p1
        o = hi - lo if hi > lo else 0
        self._pre = lo - p0 if o else 0      # closed time before the open part (exact ordering)
        if p1 > T + a:
            lo = a + T if a + T > p0 else p0
            hi = b + T if b + T < p1 else p1
            if hi > lo:
                o += hi - lo
        return o

    def quiet(self):
        """True when nothing can change: valves shut, everything vented and flat, hand at rest."""
        for i in range(3):
            f = self.fingers[i]
            s = f.s
            if self.duty[i] or f.valve == 1 or s[1] > 1e-4 or s[0] > 1e-4 or s[3] > 1e-4 or s[4] > 0.0:
                return False
            if f.jig is not None and f.jig != s[3]:   # a jig moved the finger (calibrate bend)
                return False
        t = self.t_us * 1e-6
        return not (self.z.moving(t) or self.rot.moving(t))

    def step_to(self, t_us):
        """Integrate up to t_us (int), in sub-steps of at most substep_us."""
        if t_us <= self.t_us:
            return
        if self.quiet():
            self.t_us = t_us
            return
        sub = self.sub_us
        while self.t_us < t_us:
            h = t_us - self.t_us
            if h > sub:
                h = sub
            self._substep(self.t_us, h)
            self.t_us += h

    def _factors(self, h):
        """exp(-h/tau) of every fixed time constant, per finger, for a sub-step of h us (cached for the
        standard sub-step: the exponentials are most of the cost of a step)."""
        hs = h * 1e-6
        exp = math.exp
        out = []
        for i in range(3):
            f = self.fingers[i]
            vs, vc, tau_fill, tau_vent, tau_r = self.pn[i]
            out.append((exp(-hs / tau_fill), exp(-hs / tau_vent), exp(-hs / tau_r) if tau_r > 0.0 else 0.0,
                        exp(-hs / P.LEAK_TAU_S), 1.0 - exp(-hs / P.VIB_TAU_S), exp(-hs / f.prm["bend_tau_s"])))
        return out

    def _substep(self, t0, h):
        """Advance every finger ``h`` us from ``t0``: its pneumatics, then its bending (against the object
        when there is one), then the object itself."""
        hs = h * 1e-6
        obj = self.obj
        if obj is not None and obj["dropped"]:
            obj = None
        if h == self.sub_us:
            fac = self._fac
            if fac is None:
                fac = self._fac = self._factors(h)
        else:
            fac = self._factors(h)
        fingers = self.fingers
        duty = self.duty
        for i in range(3):
            f = fingers[i]
            s = f.s
            self._pneumatics(f, self.pn[i], fac[i], duty[i], t0, h)
            # --- bending with contact (linearised torque balance, exact exponential) ---
            if f.jig is not None:
                s[3] = f.jig
                s[4] = 0.0
                continue
            free = self._free_angle(f.prm, s[1])
            th = s[3]
            if obj is not None:
                th, fc = self._contact(i, f.prm, obj, free, th, t0, hs, fac[i][5])
            else:
                th = free + (th - free) * fac[i][5]
                fc = 0.0
            s[3] = th
            s[4] = fc
            if fc > s[8]:
                s[8] = fc
        if obj is not None:
            self._object(t0 * 1e-6 + hs, hs)

    def _pneumatics(self, f, pn, fac, duty, t0, h):
        """Valve node and chamber of finger ``f`` over ``h`` us (exact exponentials, operator split):
        s[0] valve-node and s[1] chamber pressure (kPa), s[2] its slow average (the vibration model)."""
        exp = math.exp
        e_fill, e_vent, e_r, e_leak, e_slow, _ = fac
        s = f.s
        Ps = self.supply
        v = f.valve
        if v == 1:
            o = h
        elif v == 2:
            o = 0
        else:
            o = self._open_us(t0, t0 + h, duty, self.period_us)
        ps = s[0]
        if o == h:
            ps = Ps + (ps - Ps) * e_fill
        elif o == 0:
            ps = ps * e_vent
        else:                      # valve edges inside this sub-step: closed, open, closed, in order
            pre = self._pre if v == 0 else 0
            if pre > 0:
                ps = ps * exp(-pre * 1e-6 / pn[3])
            ps = Ps + (ps - Ps) * exp(-o * 1e-6 / pn[2])
            post = h - o - pre
            if post > 0:
                ps = ps * exp(-post * 1e-6 / pn[3])
        if e_r > 0.0:
            vs = pn[0]
            vc = pn[1]
            vt = vs + vc
            pc = s[1]
            m = (vs * ps + vc * pc) / vt
            d = (ps - pc) * e_r
            ps = m + d * vc / vt
            pc = m - d * vs / vt
        else:
            pc = ps
        if f.leak:
            pc = pc * e_leak
            if e_r <= 0.0:
                ps = pc
        s[0] = ps
        s[1] = pc
        s[2] += (pc - s[2]) * e_slow

    def _free_angle(self, prm, pc):
        """The finger's free (no contact) equilibrium angle in degrees at chamber pressure ``pc`` kPa."""
        x = pc - prm["bend_dead_kpa"]
        return prm["bend_deg_per_kpa"] * x / (1.0 + x / P.BEND_SAT_KPA) if x > 0.0 else 0.0

    def _contact(self, i, prm, obj, free, th, t0, hs, e_tau):
        """Finger ``i``'s angle after ``hs`` s against the object (contact force k d (1 + k2 d) against the
        finger's stiffness), and its contact force in N: (angle_deg, force_n)."""
        exp = math.exp
        a = prm["finger_n_per_deg"]
        tau = prm["bend_tau_s"]
        op = obj["prm"]
        k = op["k_n_per_deg"]
        k2 = op["k2"]
        u = obj["m"][0]
        tc = obj["theta_c"][i] + (u if i < 2 else -u)
        dl = th - tc
        if dl > 0.0:
            f0 = k * dl * (1.0 + k2 * dl)
            kl = k * (1.0 + 2.0 * k2 * dl)
            eq = (a * free - f0 + kl * th) / (a + kl)
            r = hs * (a + kl) / (tau * a)
            th = eq + (th - eq) * exp(-r) if r < 30.0 else eq
        else:
            th_free = free + (th - free) * e_tau
            if th_free > tc:
                eq = (a * free + k * tc) / (a + k)
                r = hs * (a + k) / (tau * a)
                th = eq + (th - eq) * exp(-r) if r < 30.0 else eq
                if th < tc:
                    th = tc
            else:
                th = th_free
        fc = 0.0
        dl = th - tc
        if dl > 0.0:
            fc = k * dl * (1.0 + k2 * dl)
            cr = obj["crush"][i]
            if cr is not None and fc > cr:
                fc = self._yield(i, obj, op, k, dl, cr, t0)
        return th, fc

    def _yield(self, i, obj, op, k, dl, cr, t0):
        """The thin wall yields under finger ``i``: permanent set so the force falls to post_yield * crush;
        pushed on, the folded wall yields again at 80 % of the first crush force (a saw-tooth plateau), and
        the cup stays deformed (thesis 5.8). Returns the contact force after the yield (N)."""
        c0 = op["crush_n"]
        post = op["post_yield"] * c0
        d_new = post / k
        obj["theta_c"][i] += dl - d_new
        obj["crush"][i] = c0 * 0.8
        if not obj["deformed"]:
            obj["deformed"] = True
            self.events.append((t0 * 1e-6, "deformed finger %d at %.2f N" % (i + 1, cr)))
        return post

    def _object(self, t, hs):
        obj = self.obj
        op = obj["prm"]
        om = obj["m"]                  # [u, slip, slip_v]
        f1 = self.fingers[0].s[4]
        f2 = self.fingers[1].s[4]
        f3 = self.fingers[2].s[4]
        f12 = f1 + f2
        gripped = f12 > 0.02 and f3 > 0.02
        obj["gripped"] = gripped
        if gripped:
            obj["was_gripped"] = True
        zm = self.z
        if zm.b < 0.005 and t >= zm.t0 + zm.dur:
            z = zm.b                   # at rest on the table (the common case: no min-jerk maths)
        else:
            z = zm.value(t)
        if z < 0.005:
            om[1] = 0.0
            om[2] = 0.0
            return
        # lifted: the object is carried only by friction
        if not gripped and not obj["was_gripped"]:
            self._drop(t, "not gripped when lifted")
            return
        du = hs * P.OBJECT_MOBILITY * (f12 - f3)
        u = om[0] + du
        if u > 15.0:
            u = 15.0
        elif u < -15.0:
            u = -15.0
        om[0] = u
        vz, az = self.z.vel_acc(t)
        phi = self.rot.value(t) * (math.pi / 180.0)
        w, al = self.rot.vel_acc(t)
        w *= math.pi / 180.0
        al *= math.pi / 180.0
        lever = op["lever"]
        ge = P.G + az
        demand = op["mass_kg"] * (ge * (abs(math.cos(phi)) + lever * abs(math.sin(phi)))
                                  + lever * P.GRIP_RADIUS_M * abs(al) + P.GRIP_RADIUS_M * w * w)
        cap = op["mu"] * (f12 + f3) if gripped else 0.0
        if demand > cap:
            om[2] += (demand - cap) / op["mass_kg"] * hs
            om[1] += om[2] * hs
            if om[1] > P.SLIP_DROP_M:
                self._drop(t, "slipped: grip %.3f N < load %.3f N" % (cap, demand))
        else:
            om[2] = 0.0

    def _drop(self, t, why):
        obj = self.obj
        tot = self.fingers[0].s[FC] + self.fingers[1].s[FC] + self.fingers[2].s[FC]
        obj["dropped"] = True
        obj["released"] = tot < 0.05 and obj["was_gripped"]
        obj["gripped"] = False
        self.events.append((t, "dropped: " + why))
        for f in self.fingers:
            f.s[FC] = 0.0

    # ----- sensors ----------------------------------------------------------------------------------
    def _adc_code(self, v):
        """12-bit code (float, before the ADC's own noise) for a node voltage v (V)."""
        if self.adc == "esp32s3":
            v = v * self.vref
            if v > P.ESP32_KNEE_V:
                v = P.ESP32_KNEE_V + (v - P.ESP32_KNEE_V) * 0.55
            c = v / P.ESP32_FULL_SCALE_V * 4095.0
        else:
            c = v / P.VCC * 4095.0
        if c < 0.0:
            return 0.0
        if c > 4095.0:
            return 4095.0
        return c

    def _sense_consts(self):
        """Per-finger sensor constants as tuples (dict lookups out of the per-refresh path)."""
        out = []
        for f in self.fingers:
            q = f.prm
            out.append((q["r0_ohm"], q["flex_s_per_deg"], q["vib_n_per_kpa"], q["hyst"], q["drift_per_decade"],
                        q["fsr_gain"], q["internal_g_n"], q["internal_p"], q["internal_bump_n"],
                        math.pi / q["internal_bump_w_deg"]))
        return out

    def sense(self, codes):
        """Write each channel's 12-bit code (int, before per-read ADC noise) into ``codes`` (len >= 10)."""
        dt_us = self.t_us - self.sense_us
        self.sense_us = self.t_us
        if dt_us < 0:
            dt_us = 0
        dt = dt_us * 1e-6
        sc = self._sense_k
        if sc is None or sc[0] != dt_us:     # the refresh interval is usually constant (5 ms): cache
            en = math.exp(-dt / P.FSR_NOISE_TAU_S)
            sc = self._sense_k = (dt_us, en, math.sqrt(1.0 - en * en),
                                  math.exp(-dt / P.FSR_HYST_TAU_S), self._sense_consts())
        en = sc[1]
        sn = sc[2]
        eh = sc[3]
        kk = sc[4]
        re = self.re
        k12 = 4095.0 / P.VCC
        kdiv = 4095.0 * re                   # node code = 4095 R_E / (R_sensor + R_E) (profiles.py wiring)
        g_on = P.FSR_US_PER_N * P.FSR_TURN_ON_N
        gcap = P.FSR_US_PER_N * P.FSR_NOISE_N
        f_on = P.FSR_TURN_ON_N
        rng = self.rng
        gt = self._gauss
        faults = self._any_fault()
        rp = self.adc != "esp32s3"
        pmax = P.PRESSURE_PMAX_KPA
        vals = self._vals
        for i in range(3):
            f = self.fingers[i]
            s = f.s
            r0, sdeg, vib, hyst, drift, gain, gi, gp, gb, gw = kk[i]
            ripple = s[1] - s[2]
            th = s[3]
            tm = th + P.VIB_DEG_PER_KPA * ripple
            if tm < -5.0:
                tm = -5.0
            vb = kdiv / (r0 * (1.0 + sdeg * tm) + re)
            # FSR load: contact + bend-induced internal force g(theta) (thesis eq. 3.4) + ripple shake
            if th > 0.0:
                g = gi * math.pow(th * (1.0 / 120.0), gp) + gb * math.sin(gw * th)
                load = s[4] + (g if g > 0.0 else 0.0) + vib * ripple + f.load_n
            else:
                load = s[4] + vib * ripple + f.load_n
            if load < 0.0:
                load = 0.0
            env = s[6] * eh
            if load > env:
                env = load
            s[6] = env
            fh = load + hyst * (env - load)
            if load > f_on:
                s[7] += dt
                fh = fh * (1.0 + drift * math.log10(1.0 + s[7]))
            else:
                s[7] = 0.0
            rn = rng.next_u32()
            s[5] = s[5] * en + sn * gt[rn & 255]        # unit-variance noise process
            fe = gain * fh
            if fe >= f_on:
                gu = P.FSR_US_PER_N * fe
            elif fe > 0.0:
                r = fe / f_on
                gu = g_on * r * r * r
            else:
                gu = 0.0
            # contact-resistance noise is multiplicative in the conductance: 14.8 % (thesis 5.1.3: 15.97 g
            # std on 107.65 g), capped at 0.15 N worth (the 216 g reading was no noisier); an unloaded
            # strip is a quiet open circuit
            gn = P.FSR_NOISE_REL * gu
            if gn > gcap:
                gn = gcap
            gu += s[5] * gn
            if gu < 0.0:
                gu = 0.0
            gu += P.FSR_LEAK_US
            vf = kdiv * gu / (1e6 + re * gu)
            if self.pressure_sensor:
                vp = k12 * P.VCC * (0.1 + 0.8 * s[1] / pmax)
            else:
                vp = 0.0
            if faults or not rp:
                vals[i] = vb / k12
                vals[3 + i] = vf / k12
                vals[6 + i] = vp / k12
            else:
                codes[i] = int(vb + 0.5)
                codes[3 + i] = int(vf + 0.5)
                codes[6 + i] = int(vp + 0.5)
        if faults or not rp:
            self._sense_slow(codes, vals, rp, k12)
        codes[9] = 0

    def _any_fault(self):
        if self._fault_until > self.t_us:
            return True
        for v in self.ch_fault:
            if v:
                return True
        return False

    def _sense_slow(self, codes, vals, rp, k12):
        """Channel faults, noise bursts and the ESP32 ADC curve (volts in ``vals``)."""
        rng = self.rng
        vcc = P.VCC
        for ch in range(9):
            flt = self.ch_fault[ch]
            if flt == 3:
                continue                     # stuck ADC channel: keeps its last code
            if flt == 1:
                v = 0.0                      # open sensor: R_E pulls the node to GND
            elif flt == 2:
                v = vcc                      # shorted sensor: node at 3V3
            else:
                v = vals[ch]
            c = v * k12 if rp else self._adc_code(v)
            if self.burst_until[ch] > self.t_us:
                c += self.burst_lsb[ch] * rng.gauss4()
            c = int(c + 0.5)
            if c < 0:
                c = 0
            elif c > 4095:
                c = 4095
            codes[ch] = c

    # ----- truth and state --------------------------------------------------------------------------
    def truth(self):
        """Per-finger true force/angle/pressure and the object's state (for results and benchmarks)."""
        t = self.t_us * 1e-6
        d = {"t": self.t_us * 1e-6,
             "force_n": [f.s[FC] for f in self.fingers],
             "angle_deg": [f.s[TH] for f in self.fingers],
             "pressure_kpa": [f.s[PC] for f in self.fingers],
             "duty_u16": list(self.duty),
             "lift_m": self.z.value(t), "rotation_deg": self.rot.value(t)}
        d["object"] = self.object_state()
        return d

    def object_state(self):
        o = self.obj
        if o is None:
            return "none"
        if o["dropped"]:
            return "released" if o["released"] else "dropped"
        if o["deformed"]:
            return "deformed"
        if o["gripped"]:
            return "held"
        return "released" if o["was_gripped"] else "free"

    def state(self):
        o = None
        if self.obj is not None:
            o = dict(self.obj)
            o["theta_c"] = list(o["theta_c"])
            o["m"] = list(o["m"])
        return {"t_us": self.t_us, "sense_us": self.sense_us, "duty": list(self.duty),
                "fingers": [f.state() for f in self.fingers], "rng": self.rng.s, "obj": o,
                "z": self.z.state(), "rot": self.rot.state(), "ch_fault": list(self.ch_fault),
                "burst_until": list(self.burst_until), "burst_lsb": list(self.burst_lsb),
                "events": [list(e) for e in self.events[-50:]]}

    def restore(self, s):
        self.t_us = int(s["t_us"])
        self.sense_us = int(s["sense_us"])
        self.duty = [0, 0, 0]        # every reset vents: PWM outputs start low
        for f, fs in zip(self.fingers, s["fingers"]):
            f.restore(fs)
        self.rng.s = int(s["rng"])
        o = s["obj"]
        if o is not None:
            o["theta_c"] = array.array("d", o["theta_c"])
            o["m"] = array.array("d", o["m"])
        self.obj = o
        self.z.restore(s["z"])
        self.rot.restore(s["rot"])
        self.ch_fault = list(s["ch_fault"])
        self.burst_until = list(s["burst_until"])
        self._fault_until = max(self.burst_until) if self.burst_until else 0
        self.burst_lsb = list(s["burst_lsb"])
        self.events = [tuple(e) for e in s.get("events", [])]
