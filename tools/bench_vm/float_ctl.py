# SPDX-License-Identifier: MIT
"""FLOAT baseline of the firmware's control step, for the benchmarks only (never deployed).

The same math and the same structure as board/softhand_fw (sensing -> estimation -> contact + PI + valve +
limits -> telemetry record), written the plain way a first MicroPython port would be: floats in SI-ish
units (ohm, degrees, newtons, seconds, duty as a float 0..65535), no fixed point. It reads the SAME
hal.AnalogIn / hal.Valve / button / LED objects as the fixed-point controller, so the two differ only in
the arithmetic. Every float result is a heap object on MicroPython (micropython-notes.md), so this step
allocates; the benchmark measures how much and what it costs in instructions (GC included).

Only the states a grasp uses are implemented (IDLE, APPROACH, FORCE, RELEASE, FAULT): the benchmark's
steps run in APPROACH and FORCE. Method references as in the fixed-point modules:

- sensing: corrected thesis eq. 3.2 R_S = R_E (V_I / V_O - 1), eq. 3.3 two-point angle map, FSR
  conductance -> F_m with the calibration's gain/offset (softhand_shared.sensors does the same in ints);
- estimation: median of 3 + first-order IIR (alpha 1/4), F_i = polynomial of thesis eq. 3.10 in the
  scaled domain x = (theta - centre) / half clamped to [-1, 1] (Horner, float), F_c = F_m - F_i (eq. 3.13);
- control: contact after n samples above threshold (thesis 3.3.3), PI of eq. 3.15 with conditional
  integration anti-windup, the valve's minimum-pulse rule (config.VALVE_MIN_DUTY_U16), the limits.
"""

from array import array

from softhand_shared import protocol as P

from softhand_fw import config
from softhand_fw.estimation import med3  # the firmware's own median of 3 (compares only: floats work)


def _cfg(name, default):
    # the firmware's value when config.py still exports it (some became module-private consts to save RAM)
    return getattr(config, name, default)


# The firmware's constants (config.py; limits.py keeps the rail/limit ones private), same values here.
CONTROL_PERIOD_US = _cfg("CONTROL_PERIOD_US", 5000)
MAX_DT_US = _cfg("MAX_DT_US", 20000)
PRESSURE_PMAX_PA = _cfg("PRESSURE_PMAX_PA", 689476)
VALVE_MIN_DUTY_U16 = _cfg("VALVE_MIN_DUTY_U16", 13763)
VALVE_HYST_U16 = _cfg("VALVE_HYST_U16", 1376)
CONTACT_SAMPLES = _cfg("CONTACT_SAMPLES", 3)
LOST_MS = _cfg("LOST_MS", 200)
HOLD_TOL_MN = _cfg("HOLD_TOL_MN", 100)
HOLD_MS = _cfg("HOLD_MS", 100)
NO_OBJECT_MS = _cfg("NO_OBJECT_MS", 1000)
RELEASE_MS = _cfg("RELEASE_MS", 1000)
DEFAULT_THRESHOLD_MN = _cfg("DEFAULT_THRESHOLD_MN", 400)
RAIL_MARGIN = _cfg("RAIL_MARGIN", 64)
RAIL_MS = _cfg("RAIL_MS", 50)
LIMIT_SAMPLES = _cfg("LIMIT_SAMPLES", 3)

IDLE = P.STATE_IDLE
APPROACH = P.STATE_APPROACH
FORCE = P.STATE_FORCE
RELEASE = P.STATE_RELEASE
FAULT = P.STATE_FAULT
_HI = 65535 - RAIL_MARGIN


class FSensing:
    """Counts -> angle_deg (float, degrees) and fm_N (float, newtons); press_Pa (float)."""

    def __init__(self, bend_in, force_in, press_in, fc, divider_ohm):
        self.bend_in = bend_in
        self.force_in = force_in
        self.press_in = press_in
        self.re = float(divider_ohm)
        self.r0 = float(fc["bend"]["r0_ohm"])
        self.r90 = float(fc["bend"]["r90_ohm"])
        self.gain_N_per_uS = fc["fsr"]["mN_per_uS_q8"] / 256.0 / 1000.0
        self.off_uS = float(fc["fsr"]["offset_uS"])
        self.bend_raw = 0
        self.force_raw = 0
        self.press_raw = -1
        self.angle_deg = 0.0
        self.fm_N = 0.0
        self.press_Pa = 0.0

    def _r(self, c):
        if c <= 0:
            return 2.68e8
        if c >= 65535:
            return 0.0
        return self.re * (65535.0 / c - 1.0)  # corrected eq. 3.2

    def read(self):
        b = self.bend_in.read_u16()
        f = self.force_in.read_u16()
        self.bend_raw = b
        self.force_raw = f
        a = (self._r(b) - self.r0) / (self.r90 - self.r0) * 90.0  # eq. 3.3
        if a > 360.0:
            a = 360.0
        elif a < -180.0:
            a = -180.0
        self.angle_deg = a
        r = self._r(f)
        g_uS = 1e9 if r <= 1e-3 else 1e6 / r
        fm = (g_uS - self.off_uS) * self.gain_N_per_uS
        self.fm_N = 0.0 if fm < 0.0 else (100.0 if fm > 100.0 else fm)
        if self.press_in is not None:
            p = self.press_in.read_u16()
            self.press_raw = p
            self.press_Pa = (p - 6554) * (PRESSURE_PMAX_PA / 52428.0)


class FEstimator:
    """Median of 3 + IIR on angle and F_m, then F_i (eq. 3.10, float Horner) and F_c (eq. 3.13), newtons."""

    def __init__(self, fc):
        p = fc["internal"]
        self.coefs = [c / 64.0 / 1000.0 for c in p["coef_q6"]]  # N per monomial of x
        self.degree = p["degree"]
        self.center = p["center_cdeg"] / 100.0
        self.half = p["half_cdeg"] / 100.0
        self.a_f = 0.0
        self.fm_f = 0.0
        self.fm_1 = self.fm_2 = 0.0
        self.an_1 = self.an_2 = 0.0
        self.primed = 0
        self.angle_deg = 0.0
        self.fm_N = 0.0
        self.fi_N = 0.0
        self.fc_N = 0.0

    def update(self, angle_deg, fm_N):
        f1 = self.fm_1
        f2 = self.fm_2
        self.fm_2 = f1
        self.fm_1 = fm_N
        g1 = self.an_1
        g2 = self.an_2
        self.an_2 = g1
        self.an_1 = angle_deg
        if not self.primed:
            self.a_f = angle_deg
            self.fm_f = fm_N
            self.fm_2 = fm_N
            self.an_2 = angle_deg
            self.primed = 1
        else:
            fm_N = med3(fm_N, f1, f2)
            angle_deg = med3(angle_deg, g1, g2)
            self.a_f += (angle_deg - self.a_f) * 0.25
            self.fm_f += (fm_N - self.fm_f) * 0.25
        a = self.a_f
        self.angle_deg = a
        self.fm_N = self.fm_f
        x = (a - self.center) / self.half
        if x > 1.0:
            x = 1.0
        elif x < -1.0:
            x = -1.0
        c = self.coefs
        k = self.degree
        acc = c[k]
        k -= 1
        while k >= 0:
            acc = acc * x + c[k]
            k -= 1
        if acc > 100.0:
            acc = 100.0
        elif acc < -100.0:
            acc = -100.0
        self.fi_N = acc
        self.fc_N = self.fm_f - acc


class FPI:
    """PI on the contact-force error (eq. 3.15), duty as a float 0..u_max in duty_u16 units."""

    def __init__(self, kp_u16_per_N, ki_u16_per_Ns, u_max):
        self.kp = float(kp_u16_per_N)
        self.ki_dt = ki_u16_per_Ns * (CONTROL_PERIOD_US * 1e-6)
        self.u_max = float(u_max)
        self.i = 0.0
        self.u = 0.0
        self.e = 0.0

    def reset(self, u0):
        self.i = min(max(float(u0), 0.0), self.u_max)
        self.u = self.i
        self.e = 0.0

    def update(self, target_N, fc_N):
        e = target_N - fc_N
        e = 50.0 if e > 50.0 else (-50.0 if e < -50.0 else e)
        self.e = e
        p = self.kp * e
        u = p + self.i
        if not ((u >= self.u_max and e > 0.0) or (u <= 0.0 and e < 0.0)):
            i = self.i + self.ki_dt * e
            self.i = 0.0 if i < 0.0 else (self.u_max if i > self.u_max else i)
            u = p + self.i
        u = 0.0 if u < 0.0 else (self.u_max if u > self.u_max else u)
        self.u = u
        return u


class FValve:
    """The valve's minimum-pulse rule (valve.py) on a float request; writes an int duty_u16."""

    def __init__(self, hw):
        self.hw = hw
        self.on = 0
        self.out_u16 = 0

    def set(self, req):
        if req <= 0.0:
            out = 0
        elif req >= VALVE_MIN_DUTY_U16:
            out = int(req)
        elif self.on and req >= VALVE_MIN_DUTY_U16 - VALVE_HYST_U16:
            out = VALVE_MIN_DUTY_U16
        else:
            out = 0
        self.on = 1 if out > 0 else 0
        self.out_u16 = out
        self.hw.duty_u16(out)

    def vent(self):
        self.on = 0
        self.out_u16 = 0
        self.hw.duty_u16(0)


class FFinger:
    def __init__(self, index, sense, est, valve, params, threshold_N):
        self.index = index
        self.params = params
        self.sense = sense
        self.est = est
        self.valve = valve
        self.pi = FPI(params.kp_u16_per_N, params.ki_u16_per_Ns, params.max_closure_u16)
        self.threshold_N = threshold_N
        self.state = IDLE
        self.status = P.STATUS_IDLE
        self.target_N = 0.0
        self.req = 0.0
        self.t_s = 0.0
        self.ramp_s = 0.0
        self.at_max_s = 0.0
        self.hold_s = 0.0
        self.above = 0
        self.contact = 0
        self.low_s = 0.0
        self.lost = 0
        self.rail_s = 0.0
        self.ceil_n = 0
        self.press_n = 0
        self.inflate_s = 0.0
        self.fault_code = 0

    def approach(self, target_N):
        self.target_N = target_N
        self.above = 0
        self.contact = 0
        self.lost = 0
        self.req = float(self.params.ramp_start_u16)
        self.ramp_s = 0.0
        self.at_max_s = 0.0
        self.state = APPROACH
        self.status = P.STATUS_MOVING
        self.t_s = 0.0

    def _contact(self, fc, dt_s):
        th = self.threshold_N
        if fc > th:
            if self.above < CONTACT_SAMPLES:
                self.above += 1
        else:
            self.above = 0
        if not self.contact:
            if self.above >= CONTACT_SAMPLES:
                self.contact = 1
                self.low_s = 0.0
            return self.contact
        level = th if th < self.target_N else self.target_N
        if fc < level * 0.5:
            self.low_s += dt_s
            if self.low_s >= LOST_MS * 1e-3:
                self.lost = 1
        else:
            self.low_s = 0.0
            self.lost = 0
        return self.contact

    def _limits(self, dt_s):
        s = self.sense
        b = s.bend_raw
        if b <= RAIL_MARGIN or b >= _HI or s.force_raw >= _HI:
            self.rail_s += dt_s
            if self.rail_s >= RAIL_MS * 1e-3:
                return P.FAULT_ADC_RAIL
        else:
            self.rail_s = 0.0
        if s.press_raw >= 0 and s.press_Pa > self.params.max_pressure_Pa:
            self.press_n += 1
            if self.press_n >= LIMIT_SAMPLES:
                return P.FAULT_PRESSURE
        else:
            self.press_n = 0
        st = self.state
        if (st == APPROACH or st == FORCE) and self.est.fc_N > self.params.ceiling_mN * 1e-3:
            self.ceil_n += 1
            if self.ceil_n >= LIMIT_SAMPLES:
                return P.FAULT_FORCE_CEILING
        else:
            self.ceil_n = 0
        if st == APPROACH and self.valve.out_u16 > 0:
            self.inflate_s += dt_s
            if self.inflate_s > self.params.max_inflate_ms * 1e-3:
                return P.FAULT_INFLATION_TIME
        else:
            self.inflate_s = 0.0
        return 0

    def update(self, dt_us):
        dt_s = dt_us * 1e-6
        s = self.sense
        s.read()
        e = self.est
        e.update(s.angle_deg, s.fm_N)
        st = self.state
        if st != FAULT:
            code = self._limits(dt_s)
            if code:
                self.fault_code = code
                self.state = FAULT
                self.status = P.STATUS_FAULT
                self.valve.vent()
                return
        self.t_s += dt_s
        p = self.params
        if st == APPROACH:
            if self._contact(e.fc_N, dt_s):
                self.pi.reset(self.req)
                self.state = FORCE
                self.status = P.STATUS_CONTACT
                self.hold_s = 0.0
                self._force(dt_s)
            else:
                self.ramp_s += dt_s
                if self.ramp_s >= p.ramp_period_ms * 1e-3:
                    self.ramp_s -= p.ramp_period_ms * 1e-3
                    self.req = min(self.req + p.ramp_step_u16, float(p.max_closure_u16))
                if self.req >= p.max_closure_u16:
                    self.at_max_s += dt_s
                    if self.at_max_s >= NO_OBJECT_MS * 1e-3:
                        self.req = 0.0
                        self.state = RELEASE
                        self.status = P.STATUS_NO_OBJECT
                        self.t_s = 0.0
        elif st == FORCE:
            self._force(dt_s)
        elif st == RELEASE:
            self.req = 0.0
            if self.t_s >= RELEASE_MS * 1e-3:
                self.state = IDLE
        else:
            self.req = 0.0
        if self.req > p.max_duty_u16:
            self.fault_code = P.FAULT_MAX_DUTY
            self.state = FAULT
            self.valve.vent()
            return
        self.valve.set(self.req)

    def _force(self, dt_s):
        fc = self.est.fc_N
        self._contact(fc, dt_s)
        self.req = self.pi.update(self.target_N, fc)
        if self.lost:
            self.status = P.STATUS_LOST
            self.hold_s = 0.0
        else:
            err = abs(self.pi.e)
            tol = self.target_N * 0.1
            if tol < HOLD_TOL_MN * 1e-3:
                tol = HOLD_TOL_MN * 1e-3
            if err <= tol:
                self.hold_s += dt_s
                if self.hold_s >= HOLD_MS * 1e-3:
                    self.status = P.STATUS_HOLDING
            else:
                self.hold_s = 0.0


class FHand:
    """Three FFingers with the aggregate state the LED driver and telemetry read (hand.Hand's subset)."""

    def __init__(self, board, params, calib):
        press = board.press
        self.fingers = tuple(
            FFinger(
                i,
                FSensing(
                    board.bend[i],
                    board.force[i],
                    press[i] if press else None,
                    calib["fingers"][i],
                    calib["divider_ohm"],
                ),
                FEstimator(calib["fingers"][i]),
                FValve(board.valves[i]),
                params,
                calib["fingers"][i].get("threshold_mN", DEFAULT_THRESHOLD_MN) * 1e-3,
            )
            for i in range(3)
        )
        self.state = IDLE
        self.fault_code = 0
        self.fault_finger = 0
        self.calib_ok = 1
        self.preset_idx = P.PRESET_CUSTOM

    def grasp(self, t1_N, t2_N, t3_N):
        for f, t in zip(self.fingers, (t1_N, t2_N, t3_N)):
            if t > 0:
                f.approach(t)

    def lost(self):
        for f in self.fingers:
            if f.status == P.STATUS_LOST:
                return True
        return False

    def no_object(self):
        for f in self.fingers:
            if f.status == P.STATUS_NO_OBJECT:
                return True
        return False

    def active_preset(self):
        return 0

    def display_fault(self):
        return self.fault_code

    def step(self, dt_us):
        fs = self.fingers
        for i in range(3):
            f = fs[i]
            f.update(dt_us)
            if f.fault_code and not self.fault_code:
                self.fault_code = f.fault_code
                self.fault_finger = i + 1
        st = IDLE
        for s in (FAULT, APPROACH, FORCE, RELEASE):
            if fs[0].state == s or fs[1].state == s or fs[2].state == s:
                st = s
                break
        self.state = st


def fill(v, hand, seq, t_ms):
    """The integer wire record (protocol layout) from the float state: the conversions are part of the cost."""
    v[P.TH_SEQ] = seq
    v[P.TH_T_MS] = t_ms
    v[P.TH_HAND_STATE] = hand.state
    v[P.TH_FAULT_CODE] = hand.display_fault()
    v[P.TH_FAULT_FINGER] = hand.fault_finger
    v[P.TH_PRESET] = hand.preset_idx
    fs = hand.fingers
    for i in range(3):
        f = fs[i]
        j = P.TELE_FINGER_BASE + i * P.TELE_FINGER_STRIDE
        e = f.est
        s = f.sense
        v[j + P.TF_STATE] = f.state
        v[j + P.TF_STATUS] = f.status
        v[j + P.TF_ANGLE_CDEG] = int(e.angle_deg * 100.0)
        v[j + P.TF_FM_MN] = int(e.fm_N * 1000.0)
        v[j + P.TF_FI_MN] = int(e.fi_N * 1000.0)
        v[j + P.TF_FC_MN] = int(e.fc_N * 1000.0)
        v[j + P.TF_TARGET_MN] = int(f.target_N * 1000.0)
        v[j + P.TF_DUTY_U16] = f.valve.out_u16
        v[j + P.TF_BEND_RAW] = s.bend_raw
        v[j + P.TF_FORCE_RAW] = s.force_raw
        v[j + P.TF_PRESS_RAW] = s.press_raw


class FController:
    """Controller.step's shape (dt bookkeeping, button, hand, LED, record) around FHand."""

    def __init__(self, fixed_ctl, calib):
        self.board = fixed_ctl.board
        self.clock = fixed_ctl.clock
        self.hand = FHand(self.board, fixed_ctl.params, calib)
        self.button = fixed_ctl.button
        self.led = fixed_ctl.led
        self.tele = array("i", [0] * P.TELE_NFIELDS)
        self.enc = fixed_ctl.enc
        self.started = 0
        self.last_us = 0
        self.t_s = 0.0
        self.seq = 0
        self.steps = 0

    def step(self, now_us):
        if self.started:
            dt = self.clock.ticks_diff(now_us, self.last_us)
            if dt < 0:
                dt = 0
            elif dt > MAX_DT_US:
                dt = MAX_DT_US
        else:
            dt = CONTROL_PERIOD_US
            self.started = 1
        self.last_us = now_us
        self.t_s += dt * 1e-6
        t_ms = int(self.t_s * 1000.0)
        h = self.hand
        if self.button is not None:
            self.button.update(dt // 1000)  # events ignored: the benchmark never presses it
        h.step(dt)
        if self.led is not None:
            self.led.update(h, t_ms)
        fill(self.tele, h, self.seq, t_ms)
        self.steps += 1
