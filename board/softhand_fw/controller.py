# SPDX-License-Identifier: MIT
"""The Controller: one object holding the whole hand, its I/O and the main loop (built by app.build()).

See app.py for the public API. ``Controller(board, calib_path, fs, loaded)``: ``board`` a hal.Board; ``loaded`` is
(calibration object or None, reason, source) from calstore.load(), done by app.build() before this module
is imported so that the calibration schema code and the controller never have to share the heap.
"""
import json

from softhand_shared import const, protocol

from . import config, telemetry
from softhand_shared.version import FW_VERSION
from .button import ButtonInput, EV_LONG, EV_SHORT
from .hand import Hand, EV_STATE, EV_FAULT, EV_SWEEP, EV_STIFF, EV_BUTTON, EV_PRESET, EV_OBJECT, ACT_NAMES
from .led import LedDriver
from .limits import CH_NAMES
from .params import Params
from .finger import STIFF_NAMES

# Constants of this stage only (named, with units; config.py holds the shared ones).
_MAX_DT_US = const(20000)  # a step after a stall counts at most this much time (timers stay sane)
_LED_SLOT_MS = const(100)  # = led.py's slot: the LED output can change only this often (or with an event)

P = protocol

try:
    from ._native_ctl import ctl_step as _step
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    _step = None  # no native emitter (CircuitPython, CPython): Controller.step_py


class Controller:
    def __init__(self, board, calib_path, fs, loaded):
        self.params = Params()
        self.board = board
        self.clock = self.board.clock
        self.hand = Hand(self.board, self.params)
        self.board.vent_all()
        self.tele = config.int_array(P.TELE_NFIELDS)
        self.enc = P.TelemetryEncoder()
        self.button = ButtonInput(self.board.button) if self.board.button else None
        self.led = LedDriver(self.board.led) if self.board.led else None
        self.cmds = None          # commands.py is loaded at the first host line (a standalone hand never needs it)
        self.reader = P.LineReader()
        self.calib_path = calib_path
        self.fs = fs
        self.hand.apply_calibration(loaded[0], loaded[1], loaded[2])
        self.last_us = 0
        self.started = 0
        self.t_ms = 0
        self.t_rem_us = 0
        self.seq = 0
        self.tele_hz = 0
        self.tele_acc = 0
        self.tele_due = 0
        self.tele_dropped = 0
        self.io_errors = 0
        self.steps = 0
        self.overruns = 0
        self.max_step_us = 0
        self.serial = None
        self.wd = None
        self.inbuf = bytearray(64)

    # ---- the control step (allocation-free) ---------------------------------------------------------
    def step_py(self, now_us):
        """One control step of the whole hand at ``now_us`` (ticks_us). The reference; ``step`` is
        softhand_fw._native_ctl.ctl_step, its machine-code twin, where the port has viper (tests/test_fw_native.py)."""
        if self.started:
            dt = self.clock.ticks_diff(now_us, self.last_us)
            if dt < 0:
                dt = 0
            elif dt > _MAX_DT_US:
                dt = _MAX_DT_US
        else:
            dt = config.CONTROL_PERIOD_US
            self.started = 1
        self.last_us = now_us
        r = self.t_rem_us + dt
        self.t_ms = (self.t_ms + r // 1000) & 0x3FFFFFFF
        self.t_rem_us = r % 1000
        dt_ms = dt // 1000
        h = self.hand
        if self.button is not None:
            ev = self.button.update(dt_ms)
            if ev == EV_SHORT:
                h.button_short()
            elif ev == EV_LONG:
                h.button_long()
        h.step(dt)
        if self.led is not None:
            # the LED can only change at a new 100 ms slot or with the pattern; the pattern follows the
            # fingers' states and statuses and the faults, each of which queues an event in the step, so an
            # update on either shows every change at once (a preset or calibration changed by a command
            # shows within a slot) and costs nothing on the other 19 steps of a slot
            led = self.led
            slot = self.t_ms // _LED_SLOT_MS
            if slot != led.slot or h.ev_head != led.ev:
                led.slot = slot
                led.ev = h.ev_head
                led.update(h, self.t_ms)
        telemetry.fill(self.tele, h, self.seq, self.t_ms)
        if self.tele_hz:
            # decimate the 200 Hz step to tele_hz records per second (at most one per step)
            self.tele_acc += self.tele_hz * dt
            if self.tele_acc >= 1000000:
                self.tele_acc -= 1000000
                if self.tele_acc >= 1000000:
                    self.tele_acc = 0
                self.tele_due = 1
        self.steps += 1

    step = _step if _step is not None else step_py

    # ---- outside the step ---------------------------------------------------------------------------
    def set_tele(self, hz):
        self.tele_hz = hz
        self.tele_acc = 1000000 if hz else 0  # first record at the next step

    def fw_version(self):
        return FW_VERSION

    def forget(self, name):
        """Drop a module no longer needed (MicroPython; see softhand_fw.forget)."""
        from . import forget
        forget(name)

    def handle_line(self, line):
        if self.cmds is None:
            from .commands import Commands
            self.cmds = Commands(self)
        return self.cmds.handle(line)

    def vent_all(self):
        self.hand.vent_all()
        self.board.vent_all()

    def event_json(self, j):
        ev = self.hand.ev
        k = ev[j]
        a = ev[j + 1]
        b = ev[j + 2]
        c = ev[j + 3]
        if k == EV_STATE:
            return {"ev": "state", "finger": a, "state": P.STATE_NAMES[b], "status": P.STATUS_NAMES[c]}
        if k == EV_FAULT:
            return {"ev": "fault", "finger": a, "code": P.FAULT_NAMES[b], "channel": CH_NAMES[c]}
        if k == EV_SWEEP:
            return {"ev": "sweep_done", "finger": a}
        if k == EV_STIFF:
            return {"ev": "stiffness", "finger": a, "cue": STIFF_NAMES[b], "slope_cdeg_per_N": c}
        if k == EV_BUTTON:
            return {"ev": "button", "press": "short" if a == 1 else "long", "action": ACT_NAMES[b]}
        if k == EV_PRESET:
            return {"ev": "preset", "preset": self.hand.preset_name(a), "index": a}
        if k == EV_OBJECT:
            return {"ev": "object", "class": P.OBJECT_CLASS_NAMES[a], "targets": list(self.hand.targets),
                    "slope_cdeg_per_N": b, "contact_cdeg": c, "bend": "nominal" if self.hand.obj[4] else "captured"}
        return {"ev": "unknown", "kind": k}

    def drain_events(self, out=None):
        """Format queued events; write them to ``out`` (hal.Serial) or return them as a list of bytes."""
        h = self.hand
        got = [] if out is None else None
        if h.auto and h.clsmod is None:    # an auto grasp started (its APPROACH events brought us here)
            from . import classify
            h.clsmod = classify
        while True:
            j = h.pop_ev()
            if j < 0:
                if h.clsmod is not None and not h.auto:   # classified: drop classify.py (RAM)
                    h.clsmod = None
                    self.forget("softhand_fw.classify")
                return got
            line = P.format_event(json.dumps(self.event_json(j)))
            h.ev_done()
            if out is None:
                got.append(line)
            else:
                out.write(line, len(line))

    def boot_event(self):
        h = self.hand
        cause = -1
        try:
            cause = self.board.machine.reset_cause()
        except Exception:
            pass
        return P.format_event(json.dumps({
            "ev": "boot", "fw": FW_VERSION, "proto": P.PROTOCOL_VERSION,
            "board": self.board.profile.get("name", "?"), "calib": bool(h.calib_ok),
            "calib_reason": h.calib_reason, "calib_source": h.calib_source, "reset_cause": cause,
            "tele_hz": self.tele_hz}))

    def poll_serial(self, ser):
        n = ser.read_into(self.inbuf)
        for i in range(n):
            try:
                line = self.reader.push(self.inbuf[i])
            except P.ProtocolError as e:
                r = P.format_err("?", e.code, e.message)
                ser.write(r, len(r))
                continue
            if line is not None:
                if not line:
                    continue  # a bare newline: ignore (terminals send them)
                r = self.handle_line(line)
                ser.write(r, len(r))
        return n

    def run(self, serial=None, watchdog=True):
        """The main loop (see module docstring). Returns only by an exception."""
        from .watchdog import Watchdog
        ser = serial if serial is not None else self.board.hal.Serial()
        self.serial = ser
        clk = self.clock
        try:
            if watchdog:
                self.wd = Watchdog.start(self.board.machine, clk, self.board.profile.get("timer_id", -1))
            try:
                b = self.boot_event()
                ser.write(b, len(b))
            except MemoryError:
                self.io_errors += 1
            period = config.CONTROL_PERIOD_US
            nxt = clk.ticks_us()
            enc = self.enc
            tele = self.tele
            t_enc, t_buf, t_nf, t_d2, t_tab = telemetry.direct_encoder(enc) or (None, None, 0, None, None)
            while True:
                now = clk.ticks_us()
                late = clk.ticks_diff(now, nxt)
                if late < 0:
                    clk.sleep_us(-late)
                    continue
                self.step(now)
                took = clk.ticks_diff(clk.ticks_us(), now)
                if took > self.max_step_us:
                    self.max_step_us = took
                if late >= period:
                    self.overruns += 1
                    nxt = clk.ticks_add(now, period)
                else:
                    nxt = clk.ticks_add(nxt, period)
                if self.tele_due:
                    self.tele_due = 0
                    tele[P.TH_SEQ] = self.seq
                    n = t_enc(t_buf, tele, t_nf, t_d2, t_tab) if t_enc is not None else enc.encode(tele)
                    if ser.write(enc.buf, n):
                        self.seq = (self.seq + 1) & 0xFFFFFF
                    else:
                        self.tele_dropped += 1
                try:
                    if self.hand.ev_head != self.hand.ev_tail:
                        self.drain_events(ser)
                    self.poll_serial(ser)
                except MemoryError:
                    # host I/O is best effort: a full heap must not stop the control loop (the finally
                    # would vent and drop what the hand holds); the pending events are dropped instead
                    self.io_errors += 1
                    self.hand.ev_tail = self.hand.ev_head
                if self.wd is not None:
                    self.wd.beat()
        finally:
            self.vent_all()
            if self.wd is not None:
                self.wd.exited()


if _step is not None:
    from ._native import KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del Controller.step_py               # the kernel runs instead: free the reference's bytecode
