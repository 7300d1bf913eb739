# SPDX-License-Identifier: MIT
"""The simulated world around the firmware: virtual clock, pins of the board profile, events, resets.

One ``World`` per VM process (``setup(cfg)`` once, ``world()`` everywhere else); the fake ``machine`` and
``time`` modules are thin shells over it. Virtual time (integer us) advances only inside ``sleep_*``
(``advance``) and by 1 us per ``ticks_*`` call, so a busy-wait cannot hang and a control loop that sleeps
runs many times faster than real time. In real-time mode (interactive ``softhand sim``) sleeps really
sleep (divided by ``speed``) and virtual time follows the wall clock.

Allocation rules (the firmware's control step may run under ``micropython.heap_lock()``):

* ADC reads are an array lookup plus integer xorshift noise: codes are computed into ``self.codes`` when
  time advances, never on read.
* PWM.duty_u16 / Pin.value / WDT.feed / ticks_* store or compare small ints only.
* A sleep shorter than the plant's sub-step with nothing due (e.g. the mux's 20 us settle) only moves the
  clock. The plant is integrated (floats, allocating) only in longer sleeps, and never while the heap is
  locked (checked with heap_lock()/heap_unlock()'s depth, which itself allocates nothing).

Exits (the VM process ends; the supervisor / scenario runner restarts it, see softhand_sim.vmproc):
EXIT_HARD_RESET 90 (machine.reset), EXIT_SOFT_RESET 91 (machine.soft_reset), EXIT_WATCHDOG 92 (WDT expiry),
EXIT_DONE 93 (scenario duration reached), EXIT_POWER_CUT 94 (scenario "power_cut" event), EXIT_ERROR 95
(bad configuration). Before exiting the world vents the valves and snapshots itself to the state file
with "resume": true, so the next process continues the same plant at the same virtual time. From a
script under ``micropython -i`` a SystemExit would fall into the REPL, so there the process kills itself
with a signal instead (SIGUSR1 hard, SIGUSR2 soft, SIGALRM watchdog; negative exit statuses).
"""
import gc
import json
import os
import sys

try:
    import micropython
    import utime as _rt
    _MP = True
except ImportError:      # CPython (unit tests of the pure parts)
    import time as _rt
    micropython = None
    _MP = False

from simvm_plant import P        # the physics constants (the full table, simvm_params, is cold)
from simvm_rng import Rng

EXIT_HARD_RESET = 90
EXIT_SOFT_RESET = 91
EXIT_WATCHDOG = 92
EXIT_DONE = 93
EXIT_POWER_CUT = 94
EXIT_ERROR = 95
EXIT_SIGNALS = {EXIT_HARD_RESET: "USR1", EXIT_SOFT_RESET: "USR2", EXIT_WATCHDOG: "ALRM"}

# machine.reset_cause() values (rp2 numbering)
PWRON_RESET = 1
HARD_RESET = 2
WDT_RESET = 3
SOFT_RESET = 5
CAUSES = {"power": PWRON_RESET, "hard": HARD_RESET, "wdt": WDT_RESET, "soft": SOFT_RESET}

TICKS_PERIOD = 1 << 30
TICKS_MASK = TICKS_PERIOD - 1
NEVER = 1 << 60
HOST_MARK = "#SIMHOST"

_WORLD = None

# The reset/exit/snapshot path (World.at_exit, exit_vm, save_state, _room) must work whatever user code did
# to the VM (issue 19): it takes everything it needs as default arguments bound when this module is
# imported at boot, before any user code runs, so replaced builtins (builtins.__import__, print, len...),
# deleted sys.modules entries and rebound globals of this module cannot reach it; it imports nothing
# (an import statement always goes through builtins.__import__), unlocks a heap the user left locked and
# never raises out of the atexit hook (MicroPython aborts with "FATAL: uncaught NLR" then). A snapshot that
# still fails leaves the state file without "resume": the supervisor then starts a fresh world and says so.
_KILL_CMD = {}
for _c in EXIT_SIGNALS:
    _KILL_CMD[_c] = "kill -s %s $PPID" % EXIT_SIGNALS[_c]
del _c


def _unlock_heap(_mp=micropython):
    """Undo every micropython.heap_lock() still in force (heap_unlock returns the remaining depth)."""
    if _mp is None:
        return
    _mp.heap_lock()
    n = _mp.heap_unlock()       # the depth the caller left
    while n > 0:
        n = _mp.heap_unlock()


# builtins the simulator's modules use, captured at boot (simvm_boot pin_builtins): cold modules imported
# later get the same originals, not what user code may have put into builtins by then
BUILTINS = {}


def pin_builtins(mod, names, _bi=BUILTINS):
    """Bind ``names`` (builtins) into module ``mod``'s globals, from the boot-time originals."""
    d = mod.__dict__
    for n in names:
        if n in _bi and n not in d:
            d[n] = _bi[n]


COLD_PATH = None        # the folder of simvm_cold / simvm_params on the host, set by simvm_boot


def cold_import(name):
    """Import a cold module from the host while the flash is mounted over "/": the host filesystem is
    swapped in for the import only (the firmware is not running: we are inside a world call)."""
    if COLD_PATH is None or name in sys.modules:
        return _cold_pinned(__import__(name))
    W = _WORLD
    cwd = os.getcwd()
    os.umount("/")
    os.mount(W.host_vfs, "/")
    sys.path.insert(0, COLD_PATH)
    try:
        return _cold_pinned(__import__(name))
    finally:
        sys.path.pop(0)
        os.umount("/")
        os.mount(W.flash_vfs, "/")
        os.chdir(cwd)


import simvm_plant as _simvm_plant   # noqa: E402
_simvm_plant.cold_import = cold_import      # its params import works with sys.modules entries deleted

COLD_PINS = {}          # module name -> builtins it uses (simvm_boot, from the host's pin_builtins)


def _cold_pinned(m):
    names = COLD_PINS.get(getattr(m, "__name__", ""))
    if names:
        pin_builtins(m, names)
    return m


def parse_channel(ev):
    """Channel index 0..8 from an event: "channel": "force2" | 4 | "force" with "finger": 2."""
    ch = ev.get("channel")
    if isinstance(ch, int):
        return ch
    if ch is None:
        raise ValueError("fault needs a channel")
    ch = str(ch)
    kinds = (("bend", 0), ("force", 3), ("fsr", 3), ("pressure", 6), ("press", 6))
    for name, base in kinds:
        if ch.startswith(name):
            rest = ch[len(name):]
            fi = int(rest) if rest else int(ev.get("finger", 1))
            return base + fi - 1
    raise ValueError("unknown channel %r" % (ch,))


def _cold():
    return cold_import("simvm_cold")


def _release():
    # drop the cold module (and a lazily imported params module) so the GC can reclaim their bytecode
    for m in ("simvm_cold", "simvm_params"):
        if m in sys.modules:
            del sys.modules[m]


def world():
    """The process's World (a default one if nobody called setup: plain VM scripts and tests)."""
    global _WORLD
    if _WORLD is None:
        _WORLD = World({})
    return _WORLD


def setup(cfg):
    global _WORLD
    _WORLD = World(cfg)
    # safe boot: the button is held down as the board powers up, for this long from the first time the
    # firmware reads the pin (pressed then, not at set-up: a real-time world's clock catches up first)
    _WORLD.boot_hold_s = float(cfg.get("button_held_s") or 0)
    return _WORLD


class World:
    EXIT_SOFT_RESET = EXIT_SOFT_RESET
    NEVER = NEVER
    boot_hold_s = 0.0      # safe-boot button hold (setup: cfg "button_held_s")
    main_globals = None    # the REPL's globals and the sys.modules keys at boot (simvm_boot; _free_user)
    boot_modules = None

    def __init__(self, cfg):
        c = _cold()
        c.init(self, cfg)
        _release()

    # ----- files (opened before the flash is mounted over "/") ---------------------------------------
    def save_state(self, resume=True, cause=None, off_us=0, _dumps=json.dumps, _bool=bool, _int=int, _range=range,
                   _len=len):
        """Snapshot the world into the state file (rewritten in place, padded: no truncate on the VM).
        Part of the exit path: its dependencies are bound at import (see _KILL_CMD's comment)."""
        if self.state_f is None:
            return
        self.stats["sim_us"] = self.stats.get("sim_us", 0) + self.sim_us
        self.sim_us = 0
        edges = [self.btn_edges[i] for i in _range(self.btn_i - (self.btn_i & 1), self.btn_n)]  # parity kept
        st = {"resume": _bool(resume), "now": self.now, "plant_seed": self.plant_seed,
              "plant": self.plant.state(), "ev_i": self.ev_i, "host_i": self.host_i, "boots": self.boots,
              "stats": self.stats, "btn_edges": edges, "off_us": _int(off_us)}
        if cause:
            st["cause"] = cause
        txt = _dumps(st)
        f = self.state_f
        f.seek(0)
        f.write(txt)
        n = _len(txt)
        if n < self._state_len:
            f.write(" " * (self._state_len - n))
        else:
            self._state_len = n
        f.flush()

    # ----- clock ------------------------------------------------------------------------------------
    def _due(self):
        nd = self.end_us
        if self.ev_i < len(self.events):
            t = self.events[self.ev_i]["t_us"]
            if t < nd:
                nd = t
        for tm in self.timers:
            if tm.next_us < nd:
                nd = tm.next_us
        if self.wdt_timeout:
            t = self.wdt_last + self.wdt_timeout
            if t < nd:
                nd = t
        if self.next_truth < nd:
            nd = self.next_truth
        if self.next_poll < nd:
            nd = self.next_poll
        if self.next_snap < nd:
            nd = self.next_snap
        self.next_due = nd

    def _wall_virtual(self):
        return self._virt0 + (_rt.time_ns() // 1000 - self._wall0) * self.speed_k // 1000

    def ticks_us(self):
        self.advance(1)
        return self.now & TICKS_MASK

    def ticks_ms(self):
        self.advance(1)
        return (self.now // 1000) & TICKS_MASK

    def sleep_us(self, n):
        if n < 0:
            n = 0
        if self.stall_us:
            n += self.stall_us       # the "stall" event: the firmware hangs inside this sleep
            self.stall_us = 0
        if self.realtime and n > 0:
            w = n * 1000 // self.speed_k
            if w > 0:
                _rt.sleep_us(w)
        self.advance(n)

    def advance(self, dt):
        """Move virtual time by dt us (allocation-free unless something is due or the plant lags)."""
        if self.exiting:
            raise SystemExit(self.exiting)
        t = self.now + dt
        if self.realtime:
            w = self._wall_virtual()
            if w > t:
                t = w
        if t < self.next_due and t - self.plant.t_us < self.sub_us:
            self.now = t
            return
        if self._in_run:
            self.now = t             # a timer callback that sleeps: just time
            return
        if _MP:
            micropython.heap_lock()
            if micropython.heap_unlock():
                self.now = t         # heap locked by the caller: integrate later
                return
        self._run_to(t)

    def _run_to(self, t):
        self._in_run = True
        w0 = _rt.ticks_us()
        try:
            while True:
                nd = self.next_due
                stop = t if t < nd else nd
                if self.realtime and stop - self.plant.t_us > 2000000:
                    # catching up after a long idle (REPL): only the last 2 s are integrated
                    self.plant.t_us = stop - 2000000
                    for tm in self.timers:
                        if tm.next_us < self.plant.t_us:
                            tm.next_us = self.plant.t_us
                    self._due()
                    nd = self.next_due
                    stop = t if t < nd else nd
                self.plant.step_to(stop)
                if stop > self.now:
                    self.now = stop
                if stop >= nd:
                    self._handle_due(stop)
                    self._due()
                if stop >= t:
                    break
            self.plant.sense(self.codes)
        finally:
            self._in_run = False
            # the simulator's own cost (plant, events, files): "sim_cpu_us" in the result
            self.sim_us += _rt.ticks_diff(_rt.ticks_us(), w0)

    def _handle_due(self, now):
        if now >= self.end_us:
            self.finish()
        if self.wdt_timeout and now - self.wdt_last >= self.wdt_timeout:
            self.plant.sense(self.codes)
            self.exit_vm(EXIT_WATCHDOG, "wdt")
        for tm in self.timers:
            if tm.next_us <= now:
                if tm.periodic:
                    tm.next_us += tm.period_us
                    if tm.next_us <= now:
                        tm.next_us = now + tm.period_us
                else:
                    tm.next_us = NEVER
                self.plant.sense(self.codes)
                cb = tm.callback
                if cb is not None:
                    try:
                        cb(tm)
                    except Exception as e:      # as a board's soft IRQ: report, keep running
                        print("Uncaught exception in Timer callback")
                        sys.print_exception(e)
        while self.ev_i < len(self.events) and self.events[self.ev_i]["t_us"] <= now:
            ev = self.events[self.ev_i]
            self.ev_i += 1
            self.plant.sense(self.codes)
            try:
                self.handle_event(ev)
            except (ValueError, KeyError, TypeError, IndexError) as e:
                print("#SIMERR event %r: %r" % (ev.get("do"), e))
        if self.next_truth <= now:
            self.write_truth()
            self.next_truth = now + self.truth_period
        if self.next_poll <= now:
            self.poll_control()
            self.next_poll = now + 20000
        if self.next_snap <= now:
            self.save_state(False)
            self.next_snap = now + 2000000

    # ----- events -----------------------------------------------------------------------------------
    def handle_event(self, ev):
        """Apply one event dict {"do": ..., ...} now (scenario list, control FIFO, or tests)."""
        do = ev.get("do")
        pl = self.plant
        if do == "press_button":
            self.press_button(float(ev.get("hold_s", 0.15)), ev.get("bounce", False))
        elif do == "lift":
            pl.lift(float(ev.get("height_m", 0.3)), float(ev.get("duration_s", P.LIFT_DEFAULT_S)))
        elif do == "rotate":
            pl.rotate(float(ev.get("deg", 90.0)), float(ev.get("duration_s", P.ROTATE_DEFAULT_S)))
        elif do == "fault":
            kind = ev.get("kind")
            if kind in ("leak", "stuck_open", "stuck_closed"):
                pl.fault(kind, finger=int(ev.get("finger", 1)))
            elif kind == "clear":
                pl.fault("clear")
            else:
                until = self.now + int(float(ev.get("duration_s", 0.5)) * 1000000)
                pl.fault(kind, channel=parse_channel(ev), until_us=until, lsb=float(ev.get("lsb", 300)))
        elif do == "stall":
            self.stall_us = int(float(ev.get("s", 1.0)) * 1000000)
        elif do == "place":
            if "prm" in ev:                 # resolved at set-up (scenario): no cold import needed now
                pl.place_prm(ev["prm"])
            else:
                try:
                    pl.place(ev.get("object", {"kind": ev.get("kind", "rigid")}))
                finally:
                    _release()
        elif do == "remove":
            pl.remove()
        elif do == "jig":
            f = pl.fingers[int(ev.get("finger", 1)) - 1]
            a = ev.get("angle_deg", ev.get("deg"))
            if ev.get("release"):
                a = None
            f.jig = None if a is None else float(a)
            if a is None:
                f.s[4] = 0.0
        elif do == "load":
            f = pl.fingers[int(ev.get("finger", 1)) - 1]
            if "mass_g" in ev:
                f.load_n = float(ev["mass_g"]) * 1e-3 * P.G
            else:
                f.load_n = float(ev.get("force_n", 0.0) or 0.0)
        elif do == "host":
            self.host_event(ev)
        elif do == "power_cut":
            self.duty[0] = self.duty[1] = self.duty[2] = 0
            self._room()
            self.save_state(True, "power", int(float(ev.get("off_s", 0.5)) * 1000000))
            self._flush()
            self.exiting = EXIT_POWER_CUT
            raise SystemExit(EXIT_POWER_CUT)
        elif do == "log":
            print("#SIMLOG " + str(ev.get("text", "")))
        else:
            raise ValueError("unknown event %r" % (do,))

    def press_button(self, hold_s, bounce=False):
        """Press the button now for hold_s; bounce (True or ms) adds contact chatter at both edges."""
        t0 = self.now
        t1 = t0 + int(hold_s * 1000000)
        edges = []
        b_ms = (3 if bounce is True else float(bounce)) if bounce else 0
        r = Rng(0xB0B, self.seed, t0)
        for t in (t0, t1):
            edges.append(t)
            if b_ms:
                n = 2 * (2 + (r.next_u32() % 3))         # an even number of extra toggles
                tt = t
                for _ in range(n):
                    tt += 50 + r.next_u32() % int(b_ms * 1000 / n * 2)
                    edges.append(tt)
        # drop consumed edges, then append (allocation here is fine: events are not in the control step)
        keep = [self.btn_edges[i] for i in range(self.btn_i - (self.btn_i & 1), self.btn_n)]  # parity kept
        allv = keep + edges
        if len(allv) > len(self.btn_edges):
            allv = allv[-len(self.btn_edges):]
        for i in range(len(allv)):
            self.btn_edges[i] = allv[i]
        self.btn_n = len(allv)
        self.btn_i = 0

    def host_event(self, ev):
        """Hand one protocol line to the host side at exactly this virtual time (headless runner)."""
        idx = ev.get("id", self.host_i)
        self.host_i += 1
        self.stats["host_events"] = self.host_i
        if self.ack_f is None:
            return                  # interactive: the host is a real program on the pty
        self._flush()
        print("%s %d" % (HOST_MARK, idx))
        self._flush()
        self.ack_f.readline()       # the runner wrote the line to our stdin and acked

    def poll_control(self):
        if self.poll is None:
            return
        while self.poll.poll(0):
            line = self.fifo.readline()
            if not line:
                break
            try:
                ev = json.loads(line)
                if ev.get("do") != "host":      # host lines come from the real host on the pty
                    self.handle_event(ev)
            except (ValueError, KeyError, TypeError, IndexError, AttributeError) as e:
                print("#SIMERR control %r" % (e,))

    # ----- pins -------------------------------------------------------------------------------------
    def pin_read(self, pid):
        if pid == self.btn_pin:
            if self.boot_hold_s:
                self.press_button(self.boot_hold_s)
                self.boot_hold_s = 0.0
            a = self.btn_edges
            i = self.btn_i
            n = self.btn_n
            now = self.now
            while i < n and a[i] <= now:
                i += 1
            self.btn_i = i
            return 1 - (i & 1)      # every edge toggles; released (pull-up) = 1
        return self.pins[pid]

    def pin_write(self, pid, v):
        v = 1 if v else 0
        if self.pins[pid] == v:
            return
        self.pins[pid] = v
        if pid == self.led_pin:
            j = (self.led_n % 128) * 2
            self.led_ring[j] = self.now // 1000
            self.led_ring[j + 1] = v
            self.led_n += 1
        elif pid in self.mux_sel:
            self.mux_sw_us = self.now

    def led_history(self):
        """[(t_ms, level), ...] of the LED pin's last 128 changes, oldest first."""
        n = self.led_n
        out = []
        for k in range(max(0, n - 128), n):
            j = (k % 128) * 2
            out.append((self.led_ring[j], self.led_ring[j + 1]))
        return out

    def adc_read(self, ch):
        s = self.ns
        s ^= (s << 13) & 0xFFFFFFFF
        s ^= s >> 17
        s ^= (s << 5) & 0xFFFFFFFF
        self.ns = s
        c = self.codes[ch] + self.noise[s & 255]
        if c < 0:
            c = 0
        elif c > 4095:
            c = 4095
        if self.dnl:
            w = self.dnl_w
            d = (c - 512 + w) & 1023
            if d <= w + w:
                c = c - d + w
        return (c * 65535 + 2047) // 4095     # 12-bit code scaled to read_u16's 0..65535

    def mux_read(self):
        p = self.pins
        sel = self.mux_sel
        m = p[sel[0]] | (p[sel[1]] << 1) | (p[sel[2]] << 2) | (p[sel[3]] << 3)
        ch = self.mux_map[m]
        if ch != self.mux_last:
            self.mux_prev = self.mux_last
            self.mux_last = ch
        if self.now - self.mux_sw_us < 5:
            ch = self.mux_prev      # read before the mux output settled: still the old channel
        return self.adc_read(ch)

    # ----- watchdog / timers ------------------------------------------------------------------------
    def wdt_start(self, timeout_ms):
        self.wdt_timeout = int(timeout_ms) * 1000
        self.wdt_last = self.now
        self._due()

    def add_timer(self, tm):
        if tm not in self.timers:
            self.timers.append(tm)
        self._due()

    def remove_timer(self, tm):
        if tm in self.timers:
            self.timers.remove(tm)
        self._due()

    # ----- truth, results, exit ---------------------------------------------------------------------
    def truth(self):
        d = self.plant.truth()
        d["t"] = self.now * 1e-6
        d["led"] = self.pins[self.led_pin] if self.led_pin >= 0 else 0
        return d

    def write_truth(self):
        if self.truth_f is not None:
            self.truth_f.write(json.dumps(self.truth()))
            self.truth_f.write("\n")
            self.truth_f.flush()

    def result(self):
        """The world's view at the end: true forces, the object's fate, the plant's notable events."""
        pl = self.plant
        o = pl.obj
        return {
            "virtual_s": self.now * 1e-6,
            "object_state": pl.object_state(),
            "max_true_force_n": [f.s[8] for f in pl.fingers],     # Finger.s: MAXFC, FC, TH, PC
            "final_true_force_n": [f.s[4] for f in pl.fingers],
            "final_angle_deg": [f.s[3] for f in pl.fingers],
            "final_pressure_kpa": [f.s[1] for f in pl.fingers],
            "final_duty_u16": list(self.duty),
            "lift_m": pl.z.value(pl.t_us * 1e-6), "rotation_deg": pl.rot.value(pl.t_us * 1e-6),
            "dropped": bool(o and o["dropped"] and not o["released"]),
            "deformed": bool(o and o["deformed"]),
            "released": bool(o and o["released"]),
            "was_gripped": bool(o and o["was_gripped"]),
            "boots": self.boots,
            "sim_heap_bytes": getattr(self, "sim_heap_bytes", 0),
            # wall time the simulator itself took inside the VM processes (plant, events, files)
            "sim_s": (self.stats.get("sim_us", 0) + self.sim_us) * 1e-6,
        }

    def _room(self, _unlock=_unlock_heap, _collect=gc.collect):
        """Free the emergency reserve and collect: the firmware may have left the heap full, in pieces or
        locked, and a result or a snapshot must still be written (the process ends right after)."""
        _unlock()
        self.reserve = None
        _collect()

    def _free_user(self, _mods=sys.modules, _collect=gc.collect, _list=list):
        """Last resort before a snapshot retry: drop what user code holds (the REPL's globals, modules
        imported after boot), as the soft reset about to happen would. The process ends right after."""
        g = self.main_globals
        if g is not None:
            for k in _list(g):
                if k != "__name__":
                    del g[k]
        keep = self.boot_modules
        if keep is not None:
            for k in _list(_mods):
                if k not in keep:
                    del _mods[k]
        _collect()

    def _snapshot(self, cause, _exc=BaseException):
        """The exit snapshot ("resume": true); True if written. Never raises: user code may have broken
        anything, and the supervisor starts a fresh world (and says so) when the file does not resume."""
        try:
            self._room()
        except _exc:
            pass
        for attempt in (0, 1):
            try:
                if attempt:
                    self._free_user()
                self.save_state(True, cause)
                return True
            except _exc:
                pass
        return False

    def finish(self):
        """Scenario time is up: write the result and end the VM (EXIT_DONE). Written piece by piece,
        so no big string is needed in a heap the firmware has filled."""
        self._room()
        if self.truth_f is not None:
            self.write_truth()
        f = self.result_f
        if f is not None:
            pl = self.plant
            o = pl.obj
            f.write("{")
            for k, v in self.result().items():
                f.write(json.dumps(k))
                f.write(": ")
                f.write(json.dumps(v))
                f.write(", ")
            f.write('"object": ')
            f.write(json.dumps(o["prm"] if o else None))
            f.write(', "plant_events": [')
            for i in range(len(pl.events)):
                if i:
                    f.write(", ")
                f.write(json.dumps(list(pl.events[i])))
            f.write('], "led": [')
            n = self.led_n
            first = True
            for k in range(max(0, n - 64), n):
                j = (k % 128) * 2
                if not first:
                    f.write(", ")
                first = False
                f.write("[%d, %d]" % (self.led_ring[j], self.led_ring[j + 1]))
            f.write('], "hand": ')
            f.write(json.dumps(pl.hand))
            f.write("}")
            f.flush()
        self.exit_vm(EXIT_DONE, None)

    def _flush(self, _out=sys.stdout, _exc=Exception):
        try:
            _out.flush()
        except _exc:
            pass

    def exit_vm(self, code, cause, _system=os.system, _sleep=_rt.sleep, _kill=_KILL_CMD, _exit=SystemExit,
                _done=EXIT_DONE, _unlock=_unlock_heap):
        """End this VM process with ``code`` after venting and snapshotting (see module doc)."""
        if self.exiting:
            raise _exit(self.exiting)
        self.duty[0] = self.duty[1] = self.duty[2] = 0
        if code != _done:
            self._snapshot(cause)
        self.exiting = code
        self._flush()
        if self.interactive and self.in_script and code in _kill:
            # a SystemExit here would land in the -i REPL: end the process from outside instead
            _unlock()
            _system(_kill[code])
            _sleep(5)
        raise _exit(code)

    def at_exit(self, _exc=BaseException):
        """sys.atexit hook: any other normal exit (Ctrl-D soft reset at the REPL, sys.exit) resumes too.
        Never raises (an exception escaping an atexit hook aborts the VM: "FATAL: uncaught NLR")."""
        try:
            if self.exiting:
                return
            self.duty[0] = self.duty[1] = self.duty[2] = 0
        except _exc:
            pass
        self._snapshot("soft")
