# SPDX-License-Identifier: MIT
"""The whole hand: three fingers, presets and targets, calibration, hand state, faults and events.

``Hand(board, params)``; ``step(dt_us)`` runs every finger's control step (finger.py) and aggregates,
allocation-free. Fingers 1 and 2 sit on one side, finger 3 opposite (thesis 4.1.1).

Targets and the two-side rule (thesis 5.8): the presets (protocol.PRESETS) obey F1 + F2 = F3 so the two
sides push equally; ``grasp_forces`` accepts any per-finger targets (a single-finger experiment needs
0/0/x), and reports ``balanced`` = (F1 + F2 == F3) so the host can warn. A target of 0 leaves that finger
vented (not used). Targets may change while holding (``set_targets``, thesis fig. 5.20 step references).

Faults: a limit trip on any finger vents the WHOLE hand (a grasp with one finger gone pushes the object
off the others) and latches until ``clear()``; ``fault_code``/``fault_finger``(1..3)/``fault_channel``
name the first trip. Calibration: without a valid one (``calib_ok`` 0, ``calib_reason`` says why) the
closed-loop commands are refused and the hand reports FAULT_CALIB in ``calib_fault`` (telemetry shows it as
the fault code while idle); sweep/raw/duty/vent still work on nominal sensor parameters. A valid
calibration taken from a fallback copy (``calib_source`` "good"/"bak") keeps ``calib_reason`` saying why
``/calib.json`` was refused.

Events for the host (EV lines) are queued in a preallocated ring (``ev``, 4 ints per event) by the step
and formatted by app.py outside it: EV_STATE (finger, state, status), EV_FAULT (finger, code, channel),
EV_SWEEP (finger), EV_STIFF (finger, stiffness, slope), EV_BUTTON (kind, action), EV_PRESET (index),
EV_OBJECT (class, slope cdeg/N, contact angle cdeg).

The `auto` grasp (preset protocol.PRESET_AUTO, issue 16): the approach runs with the preset's probe targets;
the main loop (controller.drain_events, outside the step: an import allocates) puts classify.py in
``clsmod`` while ``auto`` is set and drops it after; once classify.update has decided (~400 ms after finger 3's
contact), the class's targets replace the probe's (set_target, as a `target` command would) and EV_OBJECT
is queued. ``obj`` (classify.O_*: class, slope, contact angle, rise) keeps the result until the next grasp
(class -1 = not decided / not an auto grasp).
"""

from array import array

from softhand_shared import const, protocol

from . import config
from .estimation import FingerModel
from .finger import Finger, APPROACH, FORCE, RELEASE, FAULT, SWEEP, MANUAL, IDLE
from .sensing import FingerSensing

try:
    from ._native_ctl import hand_step as _step
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _step = None  # no native emitter (CircuitPython, CPython): Hand.step_py

EV_STATE = 1
EV_FAULT = 2
EV_SWEEP = 3
EV_STIFF = 4
EV_BUTTON = 5
EV_PRESET = 6
EV_OBJECT = 7
_EV_CAP = const(32)
NPRESETS = len(protocol.PRESET_NAMES)

# 1 << protocol.STATE_* (hand._aggregate; checked at import)
_M_APPROACH = const(1 << 1)
_M_FORCE = const(1 << 2)
_M_RELEASE = const(1 << 3)
_M_SWEEP = const(1 << 5)
_M_MANUAL = const(1 << 6)
if (_M_APPROACH, _M_FORCE, _M_RELEASE, _M_SWEEP, _M_MANUAL) != (1 << APPROACH, 1 << FORCE, 1 << RELEASE,
                                                                1 << SWEEP, 1 << MANUAL):
    raise ImportError("hand.py: state masks do not match protocol.STATE_*")

# Button actions reported in EV_BUTTON
_ACT_NONE = const(0)
_ACT_GRASP = const(1)
_ACT_RELEASE = const(2)
_ACT_PRESET = const(3)
_ACT_CLEAR = const(4)
_ACT_REFUSED = const(5)
ACT_NAMES = ("none", "grasp", "release", "next_preset", "clear", "refused")

# Refusal codes of the command methods (commands.py words them)
R_OK = 0
R_CALIB = 1          # no valid calibration
R_FAULT = 2          # a fault is latched
R_BUSY = 3           # hand not idle
R_RANGE = 4          # a target outside 0..ceiling-1
R_ZERO = 5           # every target 0
R_NOT_GRASPING = 6   # target change while not grasping
R_FINGER_ZERO = 7    # target 0 for a finger that is grasping


class Hand:
    def __init__(self, board, params):
        self.board = board
        self.params = params
        self.models = tuple(FingerModel() for _ in range(3))
        press = board.press
        self.fingers = tuple(
            Finger(i, FingerSensing(board.bend[i], board.force[i], press[i] if press else None, self.models[i]),
                   board.valves[i], params)
            for i in range(3))
        self.state = IDLE
        self.fault_code = 0
        self.fault_finger = 0
        self.fault_channel = 0
        self.calib_ok = 0
        self.calib_reason = "no calibration loaded"
        self.calib_checksum = ""
        self.calib_source = ""
        self.preset_idx = protocol.PRESET_AUTO   # the button's default (a calibration's "preset" may change it)
        self.last_preset = 0       # preset the button uses after numeric targets
        self.targets = array("i", [0, 0, 0])
        self.ev = config.int_array(_EV_CAP * 4)
        self.ev_head = 0
        self.ev_tail = 0
        self.ev_lost = 0
        self.obj = array("i", [-1, 0, 0, 0, 0])   # the auto grasp's class and cues (classify.O_*)
        self.auto = 0              # 1 while an auto grasp waits for its classification
        self.clsmod = None         # classify.py while loaded
        self.stored = []           # presets stored on flash (presets.py): (name, f1, f2, f3), index NPRESETS + k

    # ---- events (ring buffer, allocation-free) ------------------------------------------------------
    def push_ev(self, kind, a, b, c):
        nxt = (self.ev_head + 1) % _EV_CAP
        if nxt == self.ev_tail:
            self.ev_lost += 1
            return
        j = self.ev_head * 4
        self.ev[j] = kind
        self.ev[j + 1] = a
        self.ev[j + 2] = b
        self.ev[j + 3] = c
        self.ev_head = nxt

    def pop_ev(self):
        """-> index into self.ev of the oldest event, or -1. Call ev_done() after reading it."""
        if self.ev_tail == self.ev_head:
            return -1
        return self.ev_tail * 4

    def ev_done(self):
        self.ev_tail = (self.ev_tail + 1) % _EV_CAP

    # ---- calibration ------------------------------------------------------------------------------
    def apply_calibration(self, obj, reason=None, source=""):
        """Install a validated calibration object (or None with a reason: nominal parameters, no model).

        With a valid object, ``reason`` is calstore's note when it is a fallback copy (``calib_reason``
        then says why ``/calib.json`` itself was refused); "" otherwise."""
        if obj is None:
            for m in self.models:
                m.set_nominal()
            self.calib_ok = 0
            self.calib_reason = reason or "no calibration"
            self.calib_checksum = ""
        else:
            for i in range(3):
                self.models[i].apply(obj["fingers"][i], obj["divider_ohm"])
            self.calib_ok = 1
            self.calib_reason = reason or ""
            self.calib_checksum = obj.get("checksum", "")
            p = obj.get("preset")
            if p in protocol.PRESET_NAMES:
                self.preset_idx = protocol.PRESET_NAMES.index(p)
        self.calib_source = source
        for f in self.fingers:
            f.est.reset()

    # ---- queries ----------------------------------------------------------------------------------
    def idle(self):
        """True when no finger is actuated (all IDLE or RELEASE) and there is no fault."""
        if self.fault_code:
            return False
        for f in self.fingers:
            if f.state != IDLE and f.state != RELEASE:
                return False
        return True

    def grasping(self):
        for f in self.fingers:
            if f.state == APPROACH or f.state == FORCE:
                return True
        return False

    def holding(self):
        """All used fingers HOLDING at target."""
        n = 0
        for f in self.fingers:
            if f.state == FORCE:
                if f.status != protocol.STATUS_HOLDING:
                    return False
                n += 1
            elif f.state == APPROACH:
                return False
        return n > 0

    def no_object(self):
        for f in self.fingers:
            if f.status == protocol.STATUS_NO_OBJECT:
                return True
        return False

    def lost(self):
        for f in self.fingers:
            if f.status == protocol.STATUS_LOST:
                return True
        return False

    def display_fault(self):
        """Fault code to show: the latched one, else CALIB when there is no valid calibration.
        (softhand_fw._native.tele_fill inlines this rule.)"""
        if self.fault_code:
            return self.fault_code
        return 0 if self.calib_ok else protocol.FAULT_CALIB

    # ---- commands: return R_OK or an R_* refusal code; allocation-free (the button calls them in the step);
    # commands.py turns a refusal into an ERR line. A refusal changes nothing.
    def check_targets(self, t1, t2, t3):
        lim = self.params.ceiling_mN
        if t1 < 0 or t2 < 0 or t3 < 0 or t1 >= lim or t2 >= lim or t3 >= lim:
            return R_RANGE
        if t1 == 0 and t2 == 0 and t3 == 0:
            return R_ZERO
        return R_OK

    def grasp_forces(self, t1, t2, t3, preset_idx=protocol.PRESET_CUSTOM):
        if not self.calib_ok:
            return R_CALIB
        if self.fault_code:
            return R_FAULT
        if not self.idle():
            return R_BUSY
        err = self.check_targets(t1, t2, t3)
        if err:
            return err
        self.preset_idx = preset_idx if preset_idx >= 0 else protocol.PRESET_CUSTOM
        self.auto = 0
        self.obj[0] = -1
        tg = self.targets
        tg[0] = t1
        tg[1] = t2
        tg[2] = t3
        for i in range(3):
            f = self.fingers[i]
            if tg[i] > 0:
                f.approach(tg[i])
            else:
                f.target_mN = 0
                f.status = protocol.STATUS_IDLE
        return R_OK

    def npresets(self):
        """Built-in presets, then the stored ones: what a long press cycles through."""
        return NPRESETS + len(self.stored)

    def preset_name(self, idx):
        if idx < 0:
            return "custom"
        if idx < NPRESETS:
            return protocol.PRESET_NAMES[idx]
        k = idx - NPRESETS
        return self.stored[k][0] if k < len(self.stored) else "?"

    def grasp_preset(self, idx):
        if idx >= NPRESETS:
            p = self.stored[idx - NPRESETS]
            return self.grasp_forces(p[1], p[2], p[3], idx)
        t = protocol.PRESETS[protocol.PRESET_NAMES[idx]]
        err = self.grasp_forces(t[0], t[1], t[2], idx)
        if err == R_OK and idx == protocol.PRESET_AUTO:
            self.auto = 1
        return err

    def active_preset(self):
        return self.preset_idx if self.preset_idx >= 0 else self.last_preset

    def set_targets(self, t1, t2, t3):
        if not self.calib_ok:
            return R_CALIB
        if not self.grasping():
            return R_NOT_GRASPING
        err = self.check_targets(t1, t2, t3)
        if err:
            return err
        fs = self.fingers
        for i in range(3):
            t = t1 if i == 0 else (t2 if i == 1 else t3)
            if (fs[i].state == APPROACH or fs[i].state == FORCE) and t == 0:
                return R_FINGER_ZERO
        if self.preset_idx >= 0:
            self.last_preset = self.preset_idx
        self.preset_idx = protocol.PRESET_CUSTOM
        self.auto = 0              # the user's targets win over a pending classification
        for i in range(3):
            t = t1 if i == 0 else (t2 if i == 1 else t3)
            self.targets[i] = t
            f = fs[i]
            if f.state == APPROACH or f.state == FORCE:
                f.set_target(t)
        return R_OK

    def release(self):
        self.auto = 0
        for f in self.fingers:
            if f.state != IDLE:
                f.release()

    def vent_all(self):
        """Every valve to 0 now (any state; the fault latch is kept)."""
        for f in self.fingers:
            f.vent()
            if f.state != FAULT and f.state != IDLE:
                f.release()

    def clear(self):
        for f in self.fingers:
            if f.state == FAULT:
                f.clear()
        self.fault_code = 0
        self.fault_finger = 0
        self.fault_channel = 0

    def fault_all(self, code, finger, channel):
        if not self.fault_code:
            self.fault_code = code
            self.fault_finger = finger
            self.fault_channel = channel
            self.push_ev(EV_FAULT, finger, code, channel)
        for f in self.fingers:
            if f.state != FAULT:
                f.fault(code, 0)

    # ---- button (button.py calls these from the step) -----------------------------------------------
    def button_short(self):
        """Short press: grasp with the active preset when idle, release when grasping. -> _ACT_*"""
        if self.fault_code or not self.calib_ok:
            act = _ACT_REFUSED
        elif self.grasping():
            self.release()
            act = _ACT_RELEASE
        elif self.idle():
            err = self.grasp_preset(self.active_preset())
            act = _ACT_GRASP if err == R_OK else _ACT_REFUSED
        else:  # sweep or manual in progress: the button stops it
            self.release()
            act = _ACT_RELEASE
        self.push_ev(EV_BUTTON, 1, act, 0)
        return act

    def button_long(self):
        """Long press: clear a latched fault, else next preset (only while idle). -> _ACT_*"""
        if self.fault_code:
            self.clear()
            act = _ACT_CLEAR
        elif self.idle():
            self.preset_idx = (self.active_preset() + 1) % (NPRESETS + len(self.stored))
            self.push_ev(EV_PRESET, self.preset_idx, 0, 0)
            act = _ACT_PRESET
        else:
            act = _ACT_REFUSED
        self.push_ev(EV_BUTTON, 2, act, 0)
        return act

    # ---- the control step -------------------------------------------------------------------------
    def step_py(self, dt_us):
        """The reference; ``step`` is softhand_fw._native_ctl.hand_step, its machine-code twin, where the port has
        viper (tests/test_fw_native.py)."""
        fs = self.fingers
        for i in range(3):
            f = fs[i]
            code = f.update(dt_us)
            if code:
                self.fault_all(code, i + 1, f.fault_channel)
        for i in range(3):
            f = fs[i]
            if f.changed:
                f.changed = 0
                self.push_ev(EV_STATE, i + 1, f.state, f.status)
                if f.stiffness and f.state == FORCE and not f.stiff_reported:
                    f.stiff_reported = 1
                    self.push_ev(EV_STIFF, i + 1, f.stiffness, f.stiff_slope)
            if f.sweep_done:
                f.sweep_done = 0
                self.push_ev(EV_SWEEP, i + 1, 0, 0)
        if self.auto and self.clsmod is not None:
            self._auto_step()
        self.state = self._aggregate()

    step = _step if _step is not None else step_py

    def _auto_step(self):
        o = self.obj
        cm = self.clsmod
        c = cm.update(o, self.fingers, self.no_object())
        if c == cm.CLS_PENDING:
            return
        self.auto = 0
        if c != cm.CLS_NONE:
            tg = self.targets
            cm.targets(c, self.params.ceiling_mN, tg, o[2], o[4])
            for i in range(3):
                f = self.fingers[i]
                if f.state == APPROACH or f.state == FORCE:
                    f.set_target(tg[i])
        self.push_ev(EV_OBJECT, c, o[1], o[2])

    def _aggregate(self):
        # (softhand_fw._native_ctl.hand_step inlines this rule)
        # priority: FAULT, SWEEP, MANUAL, APPROACH (until every used finger touched), FORCE, RELEASE, IDLE;
        # one bit per finger state present (protocol.STATE_* values 0..6), so no call per state
        if self.fault_code:
            return FAULT
        fs = self.fingers
        m = (1 << fs[0].state) | (1 << fs[1].state) | (1 << fs[2].state)
        if m & _M_SWEEP:
            return SWEEP
        if m & _M_MANUAL:
            return MANUAL
        if m & _M_APPROACH:
            return APPROACH
        if m & _M_FORCE:
            return FORCE
        if m & _M_RELEASE:
            return RELEASE
        return IDLE


if _step is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del Hand.step_py               # the kernel runs instead: free the reference's bytecode
