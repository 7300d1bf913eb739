# SPDX-License-Identifier: MIT
"""One finger's switching controller (thesis fig. 4.9 / 4.10), sensing to valve.

``Finger(index, sense, params)`` owns the stages of its signal path: sensing.FingerSensing (counts ->
angle, F_m), estimation.Estimator (F_i, F_c), contact.ContactDetector, pi.PI, valve.ValveDriver and
limits.Limits. ``update(dt_us)`` runs one allocation-free control step and leaves the results in int
attributes (state, status, target_mN, duty via .valve.out_u16, ...); it returns the fault code when the step
tripped one (hand.py then vents the whole hand), else 0. ``hand.Hand`` commands it with
approach(target), set_target(), release(), sweep(cycles), manual(duty), fault(code, ch), clear().

States (protocol.STATE_*) and what the valve does:

- IDLE: vented. Status IDLE, or NO_OBJECT after a grasp that found nothing (kept until the next command).
- APPROACH: thesis ramp: duty starts at ramp_start_u16 (0) and rises by ramp_step_u16 (2 %) every
  ramp_period_ms (200 ms) up to max_closure_u16 (90 %). Status MOVING. Contact (contact.py) switches to
  FORCE with the PI started bumplessly from the duty reached. At max closure for NO_OBJECT_MS without
  contact: status NO_OBJECT, RELEASE.
- FORCE: PI on target_mN - F_c (pi.py). Status CONTACT, HOLDING once |error| <= max(HOLD_TOL_MN,
  target / 10) for HOLD_MS, back to CONTACT when a new target is set, LOST when F_c collapses
  (contact.py); the PI keeps trying (it closes further), so a slipping object is chased rather than
  dropped, and the finger never opens without a command.
- RELEASE: vented for RELEASE_MS, then IDLE.
- FAULT: vented, latched until clear() (status FAULT; fault_code, fault_channel say why).
- SWEEP: calibration ramp (thesis 4.3): ramp up like APPROACH to sweep_max_u16 (90 %), back down by the
  same step to 0, rest SWEEP_REST_MS, ``cycles`` times; then IDLE with ``sweep_done`` set. Status MOVING.
- MANUAL: the `duty` command's duty, open loop. duty 0 -> IDLE.

Stiffness cue (thesis 5.6: the angle stays put on a rigid object while the contact force rises, and rises
with it on a soft one): after contact, once F_c has risen STIFF_DF_MN above its value at contact, the slope
d(angle)/d(F_c) in cdeg per N gives stiffness 1 (rigid, slope < STIFF_RIGID_CDEG_PER_N) or 2 (soft);
0 = not known yet. ``stiff_slope`` holds the slope.
"""
from softhand_shared import const, protocol

from . import config
from .contact import ContactDetector
from . import diagnostics
from .estimation import Estimator
from .limits import Limits
from .pi import PI
from .valve import ValveDriver

# Constants of this stage only (named, with units; config.py holds the shared ones).
_NO_OBJECT_MS = const(1000)  # at max closure this long without contact -> NO_OBJECT, vent
_RELEASE_MS = const(1000)  # venting time before a released finger reports IDLE
_HOLD_MS = const(100)  # ... for this long
_STIFF_DF_MN = const(300)  # stiffness cue once F_c rose this much after contact (thesis 5.6)
_STIFF_RIGID_CDEG_PER_N = const(300)  # slope below 3 deg per N of contact force = rigid, else soft

IDLE = protocol.STATE_IDLE
APPROACH = protocol.STATE_APPROACH
FORCE = protocol.STATE_FORCE
RELEASE = protocol.STATE_RELEASE
FAULT = protocol.STATE_FAULT
SWEEP = protocol.STATE_SWEEP
MANUAL = protocol.STATE_MANUAL

_STIFF_UNKNOWN = const(0)
_STIFF_RIGID = const(1)
_STIFF_SOFT = const(2)
STIFF_NAMES = ("unknown", "rigid", "soft")

try:
    from ._native_ctl import finger_update as _update
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _update = None  # no native emitter (CircuitPython, CPython): Finger.update_py


class Finger:
    def __init__(self, index, sense, hal_valve, params):
        self.index = index            # 0..2 (finger number - 1)
        self.params = params
        self.sense = sense
        self.est = Estimator(sense.model)    # est.model: the finger's calibration (threshold_mN)
        self.det = ContactDetector()
        self.pi = PI(params.max_closure_u16)   # force controller; ctl_params() sets its gains
        self.valve = ValveDriver(hal_valve)
        self.limits = Limits(params)
        self.diag = diagnostics.new()    # plausibility checks' state (noise, stuck input, leak, stuck valve)
        self.state = IDLE
        self.status = protocol.STATUS_IDLE
        self.target_mN = 0
        self.req_u16 = 0              # duty requested by the state machine (before valve.py's rounding)
        self.t_ms = 0                 # time in the current state / phase
        self.ramp_ms = 0
        self.at_max_ms = 0
        self.hold_ms = 0
        self.cycles = 0
        self.sweep_phase = 0          # 0 ramping up, 1 ramping down, 2 resting vented
        self.sweep_done = 0
        self.manual_u16 = 0
        self.fault_code = 0
        self.fault_channel = 0
        self.stiffness = _STIFF_UNKNOWN
        self.stiff_slope = 0
        self.stiff_reported = 0
        self.c_angle = 0              # angle and F_c at the moment of contact
        self.c_fc = 0
        self.changed = 0              # state or status changed this step (for EV events)
        # 29 attributes: MicroPython's instance map holds exactly 29 before it grows to 37 (+128 bytes per
        # finger on a 64-bit VM); tests/test_fw_heap.py runs at the edge of its 128 KB
        self.ctl_params()

    # ---- commands (from hand.py; may run outside the step) -----------------------------------------
    def _enter(self, state, status):
        self.state = state
        self.status = status
        self.t_ms = 0
        self.changed = 1

    def approach(self, target_mN):
        self.target_mN = target_mN
        self.det.reset()
        if self.est.model.x is not None:
            self.est.model.x.reset(self.est.model)
        self.det.n_samples = self.params.contact_samples
        self.limits.reset()
        self.ctl_params()
        self.req_u16 = self.params.ramp_start_u16
        self.ramp_ms = 0
        self.at_max_ms = 0
        self.hold_ms = 0
        self.stiffness = _STIFF_UNKNOWN
        self.stiff_slope = 0
        self.stiff_reported = 0
        self._enter(APPROACH, protocol.STATUS_MOVING)

    def ctl_params(self):
        """Set the force controller's parameterisation and gains from params (``ctl`` 0: thesis PI, 1: the
        two-degree-of-freedom PI, pi.py); a change while in FORCE is bumpless."""
        p = self.params
        if p.ctl == 2:
            self.pi.set_ff(p.kp2_u16_per_N, p.ti_ms, p.hold_pct, p.ff_h, p.ff_tau, p.ff_kick)
        elif p.ctl:
            self.pi.set_2dof(p.kp2_u16_per_N, p.ti_ms, p.sp_pct, p.hold_pct)
        else:
            self.pi.set_thesis(p.kp_u16_per_N, p.ki_u16_per_Ns)
        self.pi.u_max = p.max_closure_u16

    def set_target(self, target_mN):
        self.target_mN = target_mN
        self.hold_ms = 0
        if self.state == FORCE and self.status == protocol.STATUS_HOLDING:
            self.status = protocol.STATUS_CONTACT
            self.changed = 1

    def release(self):
        if self.state != FAULT:
            self.req_u16 = 0
            st = protocol.STATUS_NO_OBJECT if self.status == protocol.STATUS_NO_OBJECT else protocol.STATUS_IDLE
            self._enter(RELEASE, st)

    def sweep(self, cycles):
        self.cycles = cycles
        self.sweep_phase = 0
        self.sweep_done = 0
        self.req_u16 = 0
        self.ramp_ms = 0
        self.limits.reset()
        self._enter(SWEEP, protocol.STATUS_MOVING)

    def manual(self, duty_u16):
        self.manual_u16 = duty_u16
        if duty_u16 <= 0:
            self.req_u16 = 0
            self._enter(IDLE, protocol.STATUS_IDLE)
        else:
            if self.state != MANUAL:
                self.limits.reset()
                self._enter(MANUAL, protocol.STATUS_MOVING)
            self.req_u16 = duty_u16

    def fault(self, code, channel):
        self.fault_code = code
        self.fault_channel = channel
        self.req_u16 = 0
        self.valve.vent()
        self._enter(FAULT, protocol.STATUS_FAULT)

    def clear(self):
        self.fault_code = 0
        self.fault_channel = 0
        self.limits.reset()
        self.req_u16 = 0
        self._enter(IDLE, protocol.STATUS_IDLE)

    def vent(self):
        self.req_u16 = 0
        self.valve.vent()

    def threshold_mN(self):
        p = self.params
        t = p.th1_mN if self.index == 0 else (p.th2_mN if self.index == 1 else p.th3_mN)
        return t if t > 0 else self.est.model.threshold_mN

    # ---- the control step ---------------------------------------------------------------------------
    def update_py(self, dt_us):
        """One control step: sense, estimate, check limits, run the state machine, write the valve; -> the
        fault code if this step tripped one (the finger is then in FAULT), else 0.
        The reference; ``update`` is softhand_fw._native_ctl.finger_update, its machine-code twin (with the
        approach, force and ramp steps inlined), where the port has viper (tests/test_fw_native.py)."""
        dt_ms = dt_us // 1000
        s = self.sense
        s.read()
        e = self.est
        x = self.est.model.x                 # issue 14: softhand_fw.estx with a v2 calibration, else None
        est = 0
        if x is not None:
            est = self.params.est
            if est != self.est.model.ext[10]:     # estx.X_SEL: thesis (0) or corrected (1) F_i in use
                x.select(self.est.model, est)
        e.update(s.angle_cdeg, s.fm_mN)
        if est:
            x.correct(e, dt_ms, self.status, s.press_Pa)   # FSR creep/hysteresis inverse (est 2: + pressure)
        st = self.state
        if st != FAULT:
            code = diagnostics.screen(self, dt_ms)    # limits + diagnostics: a fault, -1 hold, 0 go on
            if code > 0:
                self.fault(code, self.limits.channel)
                return code               # a new fault: hand.py vents the whole hand
            if code:
                # an input at a rail: a glitch or a broken divider (ADC_RAIL within RAIL_MS). Until that is
                # decided, do not act on it: an open flex divider reads as 360 deg, F_i jumps by newtons and
                # the PI would squeeze for those 50 ms (it crushed a held cup in the simulator). Hold the valve.
                self.valve.set(self.req_u16)
                return 0
        self.t_ms += dt_ms
        if st == APPROACH:
            self._approach(dt_ms)
        elif st == FORCE:
            self._force(dt_ms)
        elif st == RELEASE:
            self.req_u16 = 0
            if self.t_ms >= _RELEASE_MS:
                self.state = IDLE
                self.changed = 1
        elif st == SWEEP:
            self._sweep(dt_ms)
        elif st == MANUAL:
            self.req_u16 = self.manual_u16
        else:  # IDLE, FAULT
            self.req_u16 = 0
        req = self.req_u16
        if self.state != FAULT:
            code = self.limits.check_output(self, req)
            if code:
                self.fault(code, self.limits.channel)
                return code
        self.valve.set(req)
        return 0

    update = _update if _update is not None else update_py

    def hold_tol_mN(self):
        """The 'at target' band in mN: max(HOLD_TOL_MN, target / 10) (HOLDING status, leak check)."""
        tol = self.target_mN // 10
        return tol if tol > config.HOLD_TOL_MN else config.HOLD_TOL_MN

    def _ramp(self, dt_ms, top):
        self.ramp_ms += dt_ms
        p = self.params
        if self.ramp_ms >= p.ramp_period_ms:
            self.ramp_ms -= p.ramp_period_ms
            d = self.req_u16 + p.ramp_step_u16
            self.req_u16 = d if d < top else top

    def _approach(self, dt_ms):
        p = self.params
        e = self.est
        m = self.est.model
        if (m.x.bands(self.det, e.fc_mN, e.angle_cdeg, m, self.target_mN, dt_ms) if p.det and m.x is not None
                else self.det.update(e.fc_mN, self.threshold_mN(), self.target_mN, dt_ms)):  # det 1: estx
            if self.params.pi_bumpless:
                self.pi.reset_bumpless(self.req_u16, self.target_mN, e.fc_mN)
            else:
                self.pi.reset(self.req_u16)  # thesis 5.7: the PI adds to the duty reached at contact
            self.c_angle = e.angle_cdeg
            self.c_fc = e.fc_mN
            self.hold_ms = 0
            self.state = FORCE
            self.status = protocol.STATUS_CONTACT
            self.t_ms = 0
            self.changed = 1
            self._force(dt_ms)
            return
        self._ramp(dt_ms, p.max_closure_u16)
        if self.req_u16 >= p.max_closure_u16:
            self.at_max_ms += dt_ms
            if self.at_max_ms >= _NO_OBJECT_MS:
                self.req_u16 = 0
                self.state = RELEASE
                self.status = protocol.STATUS_NO_OBJECT
                self.t_ms = 0
                self.changed = 1

    def _force(self, dt_ms):
        e = self.est
        fc = e.fc_mN
        self.det.update(fc, self.threshold_mN(), self.target_mN, dt_ms)
        self.req_u16 = self.pi.update(self.target_mN, fc)
        st = self.status
        if self.det.lost:
            if st != protocol.STATUS_LOST:
                self.status = protocol.STATUS_LOST
                self.hold_ms = 0
                self.changed = 1
        else:
            err = self.pi.e
            if err < 0:
                err = -err
            tol = self.hold_tol_mN()
            if err <= tol:
                if self.hold_ms < _HOLD_MS:
                    self.hold_ms += dt_ms
                if self.hold_ms >= _HOLD_MS and st != protocol.STATUS_HOLDING:
                    self.status = protocol.STATUS_HOLDING
                    self.changed = 1
            else:
                self.hold_ms = 0
                if st == protocol.STATUS_LOST:
                    self.status = protocol.STATUS_CONTACT
                    self.changed = 1
        if self.stiffness == _STIFF_UNKNOWN:
            df = fc - self.c_fc
            if df >= _STIFF_DF_MN:
                da = e.angle_cdeg - self.c_angle
                if da < 0:
                    da = -da
                # cdeg per N = da * 1000 / df; da <= 54000 so da * 1000 < 2**30
                slope = (da * 1000) // df
                self.stiff_slope = slope
                self.stiffness = _STIFF_RIGID if slope < _STIFF_RIGID_CDEG_PER_N else _STIFF_SOFT
                self.changed = 1

    def _sweep(self, dt_ms):
        # thesis 4.3 "Record the data": +2 % every 200 ms up to 90 %, then -2 % every 200 ms back to 0 %,
        # and up again; slow both ways, so every sample is quasi-static and the calibrated angle range
        # covers all the approach can reach (its max closure is the same 90 %)
        p = self.params
        if self.sweep_phase == 0:
            if self.req_u16 >= p.sweep_max_u16:
                self.sweep_phase = 1
            else:
                self._ramp(dt_ms, p.sweep_max_u16)
        elif self.sweep_phase == 1:
            self.ramp_ms += dt_ms
            if self.ramp_ms >= p.ramp_period_ms:
                self.ramp_ms -= p.ramp_period_ms
                d = self.req_u16 - p.ramp_step_u16
                self.req_u16 = d if d > 0 else 0
                if d <= 0:
                    self.sweep_phase = 2
                    self.t_ms = 0
        else:
            self.req_u16 = 0
            if self.t_ms >= config.SWEEP_REST_MS:
                self.cycles -= 1
                self.ramp_ms = 0
                self.t_ms = 0
                if self.cycles <= 0:
                    self.sweep_done = 1
                    self.state = IDLE
                    self.status = protocol.STATUS_IDLE
                    self.changed = 1
                else:
                    self.sweep_phase = 0


if _update is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del Finger.update_py               # the kernel runs instead: free the reference's bytecode
