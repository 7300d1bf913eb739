# SPDX-License-Identifier: MIT
"""Host commands (DESIGN "Wire protocol"): one line in, one reply line out.

``Commands(ctl)``.handle(line_bytes) -> reply bytes (``OK <cmd> {json}`` or ``ERR <cmd|?> <code> <msg>``).
Every argument is parsed and range-checked before anything changes, so a refused command changes nothing.
Runs in the main loop between control steps (it may allocate; the control step does not).

| command | does | refused with |
|---|---|---|
| hello | protocol/firmware version, board profile, calibration validity | |
| status | hand + per-finger state, status, forces, stiffness, fault, loop figures | |
| grasp <preset> / grasp f1 f2 f3 | closed-loop grasp (targets mN, 0 = finger unused) | calib, state, range |
| target f1 f2 f3 | new targets while grasping (step references) | calib, state, range |
| release | vent every finger (RELEASE, then IDLE) | |
| clear | clear a latched fault | |
| tele <hz> | telemetry rate 0 (off, the boot default) .. 1000 Hz | range |
| set <key> <int> / get <key> / params | tunables of params.py | unknown, range |
| sweep <1|2|3|all> <cycles> | thesis calibration ramp, open loop, cycles 1..100 | state, range |
| raw | 16-sample average of every raw ADC channel | |
| duty <finger> <u16> | manual open-loop duty 0..max_closure (0 vents) | state, range |
| vent | every valve to 0 now (a fault stays latched) | |
| calib begin <nbytes> <crc32hex> / data <hex> / commit / abort / show | calibration upload | busy, range, parse, calib, io |
"""
import json

from softhand_shared import const, protocol

from . import config
from .finger import STIFF_NAMES
from .hand import R_OK, R_CALIB, R_FAULT, R_BUSY, R_RANGE, R_ZERO, R_NOT_GRASPING, R_FINGER_ZERO
from .params import KEYS

# Constants of this stage only (named, with units; config.py holds the shared ones).
_TELE_MAX_HZ = const(1000)  # accepted; records are produced at most once per control step


P = protocol


class Commands:
    def __init__(self, ctl):
        self.ctl = ctl
        self.up = None        # calibration upload buffer (bytearray) while one is open
        self.up_n = 0
        self.up_crc = ""

    def handle(self, line):
        name = "?"
        try:
            name, args = P.parse_command(line)
            return P.format_ok(name, json.dumps(self.dispatch(name, args)))
        except P.ProtocolError as e:
            return P.format_err(e.cmd if name == "?" else name, e.code, e.message)
        except MemoryError:
            self.up = None
            return P.format_err(name, P.ERR_BUSY, "out of memory")
        except Exception as e:  # a fault in a command must not stop the controller (and drop the object);
            # KeyboardInterrupt is not an Exception: Ctrl-C still reaches the REPL
            return P.format_err(name, P.ERR_IO, "internal error: %r" % (e,))

    # ---- helpers ----------------------------------------------------------------------------------
    def _ok_or_raise(self, r):
        if r == R_OK:
            return
        h = self.ctl.hand
        if r == R_CALIB:
            raise P.ProtocolError(P.ERR_CALIB, h.calib_reason)
        if r == R_FAULT:
            raise P.ProtocolError(P.ERR_STATE, "fault %s latched; send clear" % P.FAULT_NAMES[h.fault_code])
        if r == R_BUSY:
            raise P.ProtocolError(P.ERR_STATE, "hand is %s; release first or use target" % P.STATE_NAMES[h.state])
        if r == R_RANGE:
            raise P.ProtocolError(P.ERR_RANGE, "targets must be 0..%d mN (below the force ceiling)" % (self.ctl.params.ceiling_mN - 1))
        if r == R_ZERO:
            raise P.ProtocolError(P.ERR_RANGE, "at least one target must be above 0")
        if r == R_NOT_GRASPING:
            raise P.ProtocolError(P.ERR_STATE, "not grasping (hand is %s)" % P.STATE_NAMES[h.state])
        if r == R_FINGER_ZERO:
            raise P.ProtocolError(P.ERR_RANGE, "a grasping finger's target must stay above 0")
        raise P.ProtocolError(P.ERR_STATE, "refused (%d)" % r)

    def _targets(self, args):
        lim = self.ctl.params.ceiling_mN - 1
        return [P.parse_int(args[i], 0, lim, "f%d_mN" % (i + 1)) for i in range(3)]

    def _finger_json(self, f):
        e = f.est
        return {"state": P.STATE_NAMES[f.state], "status": P.STATUS_NAMES[f.status],
                "angle_cdeg": e.angle_cdeg, "fm_mN": e.fm_mN, "fi_mN": e.fi_mN, "fc_mN": e.fc_mN,
                "target_mN": f.target_mN, "duty_u16": f.valve.out_u16, "threshold_mN": f.threshold_mN(),
                "stiffness": STIFF_NAMES[f.stiffness], "stiff_cdeg_per_N": f.stiff_slope,
                "fault": P.FAULT_NAMES[f.fault_code], "detector": P.DETECTOR_NAMES[
                    (f.est.model.ext[15] or 1) if f.est.model.ext is not None and f.det.contact else f.det.contact]}

    # ---- commands ---------------------------------------------------------------------------------
    def dispatch(self, name, args):
        """Run one parsed command; -> the reply's JSON object. (An if-chain, not getattr on method names:
        RAM on a 128 KB board.)"""
        if name == "hello":
            return self.cmd_hello(args)
        if name == "status":
            return self.cmd_status(args)
        if name == "grasp":
            return self.cmd_grasp(args)
        if name == "target":
            return self.cmd_target(args)
        if name == "release":
            return self.cmd_release(args)
        if name == "clear":
            return self.cmd_clear(args)
        if name == "tele":
            return self.cmd_tele(args)
        if name == "set":
            return self.cmd_set(args)
        if name == "get":
            return self.cmd_get(args)
        if name == "params" or name == "sweep" or name == "raw" or name == "duty":
            # calibration/bench tools: caltools.py, loaded for the command and dropped after it (RAM)
            from . import caltools
            try:
                return caltools.run(self, name, args)
            finally:
                self.ctl.forget("softhand_fw.caltools")
        if name == "vent":
            return self.cmd_vent(args)
        if name == "calib":
            return self.cmd_calib(args)
        if name == "presets":
            # stored presets (issue 16): presets.py, loaded for the command and dropped after it (RAM)
            from . import presets
            try:
                return presets.run(self, args)
            finally:
                for m in ("softhand_fw.presets", "softhand_fw.calstore", "softhand_shared.presetfile",
                          "softhand_shared.calib"):
                    self.ctl.forget(m)
        raise P.ProtocolError(P.ERR_UNKNOWN, name)

    def cmd_hello(self, args):
        c = self.ctl
        h = c.hand
        return {"proto": P.PROTOCOL_VERSION, "fw": c.fw_version(), "board": c.board.profile.get("name", "?"),
                "calib": bool(h.calib_ok), "calib_reason": h.calib_reason, "tele_hz": c.tele_hz,
                "period_us": config.CONTROL_PERIOD_US}

    def cmd_status(self, args):
        c = self.ctl
        h = c.hand
        from .limits import CH_NAMES
        return {"state": P.STATE_NAMES[h.state], "fault": P.FAULT_NAMES[h.display_fault()],
                "fault_finger": h.fault_finger, "fault_channel": CH_NAMES[h.fault_channel],
                "preset": h.preset_name(h.active_preset()), "preset_idx": h.preset_idx,
                "targets": list(h.targets), "balanced": h.targets[0] + h.targets[1] == h.targets[2],
                "calib": bool(h.calib_ok), "calib_reason": h.calib_reason, "calib_source": h.calib_source,
                "fingers": [self._finger_json(f) for f in h.fingers],
                "steps": c.steps, "overruns": c.overruns, "max_step_us": c.max_step_us,
                "tele_hz": c.tele_hz, "tele_dropped": c.tele_dropped, "ev_lost": h.ev_lost,
                "button_presses": c.button.presses if c.button else 0,
                # the auto grasp's class and cues (issue 16); None: no auto grasp since the last grasp
                "object": None if h.obj[0] < 0 and not h.auto else {
                    "class": P.OBJECT_CLASS_NAMES[h.obj[0]] if h.obj[0] >= 0 else "pending",
                    "slope_cdeg_per_N": h.obj[1], "contact_cdeg": h.obj[2], "rise_mN": h.obj[3],
                    "bend": "pending" if h.obj[0] < 0 else ("nominal" if h.obj[4] else "captured")}}

    def cmd_grasp(self, args):
        h = self.ctl.hand
        if len(args) == 1:
            idx = P.PRESET_NAMES.index(args[0]) if args[0] in P.PRESETS else -1
            for k in range(len(h.stored)):    # a preset stored on flash (issue 16)
                if h.stored[k][0] == args[0]:
                    idx = len(P.PRESET_NAMES) + k
            if idx < 0:
                raise P.ProtocolError(P.ERR_RANGE, "unknown preset %s (one of %s)" % (
                    args[0], " ".join(h.preset_name(i) for i in range(h.npresets()))))
            self._ok_or_raise(h.grasp_preset(idx))
        else:
            t = self._targets(args)
            self._ok_or_raise(h.grasp_forces(t[0], t[1], t[2]))
        tg = h.targets
        return {"targets": list(tg), "preset": h.preset_name(h.preset_idx),
                "balanced": tg[0] + tg[1] == tg[2]}

    def cmd_target(self, args):
        h = self.ctl.hand
        t = self._targets(args)
        self._ok_or_raise(h.set_targets(t[0], t[1], t[2]))
        return {"targets": t, "balanced": t[0] + t[1] == t[2]}

    def cmd_release(self, args):
        self.ctl.hand.release()
        return {"state": "RELEASE"}

    def cmd_clear(self, args):
        h = self.ctl.hand
        was = P.FAULT_NAMES[h.fault_code]
        h.clear()
        return {"cleared": was}

    def cmd_tele(self, args):
        hz = P.parse_int(args[0], 0, _TELE_MAX_HZ, "hz")
        self.ctl.set_tele(hz)
        return {"hz": hz}

    def _key(self, k):
        for e in KEYS:
            if e[0] == k:
                return e
        raise P.ProtocolError(P.ERR_RANGE, "unknown key %s (see params)" % k)

    def cmd_set(self, args):
        e = self._key(args[0])
        v = P.parse_int(args[1], e[2], e[3], args[0])
        p = self.ctl.params
        setattr(p, e[1], v)
        for f in self.ctl.hand.fingers:  # gains, controller and ceiling take effect at once, even while holding
            f.ctl_params()
        return {args[0]: v}

    def cmd_get(self, args):
        e = self._key(args[0])
        return {args[0]: getattr(self.ctl.params, e[1])}

    def cmd_vent(self, args):
        self.ctl.vent_all()
        return {"vented": True}

    def cmd_calib(self, args):
        # The upload sub-commands live in calupload.py, loaded for an upload and dropped after it (RAM).
        from . import calupload
        sub = args[0]
        try:
            return calupload.run(self, sub, args[1:])
        finally:
            if sub != "begin" and sub != "data":
                self.ctl.forget("softhand_fw.calupload")
                self.ctl.forget("softhand_fw.calstore_nvm")
                self.ctl.forget("softhand_fw.calstore")
