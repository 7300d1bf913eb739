"""The simulated world's cold code: set-up, snapshots, events, results (see simvm_world).

Imported only while one of these runs and dropped from sys.modules afterwards, so its bytecode does not
sit in the VM heap next to the firmware's (128 KB budget). Everything here may allocate.
"""
import array
import json
import os
import sys

import simvm_params as P
import simvm_plant
from simvm_rng import mix_seed, Rng
from simvm_world import CAUSES, EXIT_DONE, EXIT_POWER_CUT, HOST_MARK, NEVER, PWRON_RESET, _rt

_FALLBACK_PROFILE = {      # used only when neither the flash nor the repo has softhand_fw/profiles.py
    "name": "pico", "adc_mux": {"sig": 26, "sel": (2, 3, 4, 5), "settle_us": 20},
    "bend": (("mux", 0), ("mux", 1), ("mux", 2)), "force": (("mux", 3), ("mux", 4), ("mux", 5)),
    "pressure": (("mux", 6), ("mux", 7), ("mux", 8)), "valves": (10, 11, 12), "button": 15, "led": 25,
    "divider_ohm": 47000,
}


def _exists(path):
    try:
        os.stat(path)
        return True
    except OSError:
        return False


def load_profile(name, flash_dir=None, repo_board=None):
    """The profile dict ``name`` from softhand_fw/profiles.py (flash /lib first, then the repo's board/)."""
    dirs = []
    if flash_dir:
        dirs.append(flash_dir + "/lib")
    if repo_board:
        dirs.append(repo_board)
    for d in dirs:
        if not _exists(d + "/softhand_fw/profiles.py"):
            continue
        saved = list(sys.path)
        had = [m for m in ("softhand_fw", "softhand_fw.profiles") if m in sys.modules]
        sys.path.insert(0, d)
        try:
            import softhand_fw.profiles as pm
            prof = pm.PROFILES.get(name)
        finally:
            sys.path[:] = saved
            # forget the modules: the firmware imports its own copy from /lib after the flash is mounted
            for m in ("softhand_fw.profiles", "softhand_fw"):
                if m in sys.modules and m not in had:
                    del sys.modules[m]
        if prof is not None:
            return prof
    if name == "pico":
        return _FALLBACK_PROFILE
    raise ValueError("unknown board profile %r" % (name,))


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


def init(self, cfg):
    self.cfg = cfg
    self.exiting = 0
    self.in_script = False
    self.interactive = bool(cfg.get("interactive", False))
    self.realtime = bool(cfg.get("realtime", False))
    self.speed_k = int(float(cfg.get("speed", 1.0)) * 1000) or 1000
    self.epoch_s = int(cfg.get("epoch_s", 1767225600))       # 2026-01-01 UTC, deterministic
    self.boots = 1
    self.reset_cause = CAUSES.get(cfg.get("reset_cause", "power"), PWRON_RESET)
    prof_name = cfg.get("profile") or "pico"
    self.profile = load_profile(prof_name, cfg.get("flash_dir"), cfg.get("repo_board"))
    prof = self.profile
    opts = dict(cfg.get("plant", {}))
    opts.setdefault("adc", "esp32s3" if prof.get("name") == "esp32s3" else "rp2040")
    opts.setdefault("divider_ohm", prof.get("divider_ohm", P.DIVIDER_OHM))
    if not prof.get("pressure"):
        opts["pressure_sensor"] = False
    obj = cfg.get("object", "none")
    opts["object"] = {"kind": obj} if isinstance(obj, str) else obj
    self.plant_seed = int(cfg.get("plant_seed", 1))
    self.seed = int(cfg.get("seed", 1))
    self.plant = simvm_plant.Plant(self.plant_seed, self.seed, opts)
    self.sub_us = self.plant.sub_us
    self.duty = self.plant.duty              # PWM.duty_u16 writes land here (list of 3 ints)
    self.now = 0
    # --- ADC: base codes per channel (refreshed when time advances), per-read noise, DNL map ---
    self.codes = array.array("h", bytes(2 * simvm_plant.N_CH))
    r = Rng(0xADC, self.seed)
    noise_lsb = float(opts.get("adc_noise_lsb", P.ADC_NOISE_LSB))
    self.noise = array.array("b", bytes(1024))
    for i in range(1024):
        v = r.gauss(0.0, noise_lsb)
        self.noise[i] = int(v + 0.5) if v >= 0 else -int(-v + 0.5)
    self.ns = mix_seed(0x5EED, self.seed)
    # RP2040-E11 DNL: codes 512 + 1024 k swallow +-ADC_DNL_HALF_WIDTH neighbours (computed on read)
    self.dnl = 1 if opts.get("adc_dnl", opts["adc"] == "rp2040") else 0
    self.dnl_w = P.ADC_DNL_HALF_WIDTH
    # --- pins ---
    self.pins = bytearray(64)
    self.led_pin = prof.get("led", -1)
    if self.led_pin is None:
        self.led_pin = -1
    self.btn_pin = prof.get("button", -1)
    if self.btn_pin is None:
        self.btn_pin = -1
    self.valve_pins = tuple(prof["valves"])
    self.adc_pin_ch = {}
    self.mux_sig = -1
    self.mux_sel = (-1, -1, -1, -1)
    self.mux_map = bytearray(b"\x09" * 16)
    mux = prof.get("adc_mux")
    if mux:
        self.mux_sig = mux["sig"]
        self.mux_sel = tuple(mux["sel"])
    for base, key in ((0, "bend"), (3, "force"), (6, "pressure")):
        chans = prof.get(key) or ()
        for i in range(len(chans)):
            c = chans[i]
            if isinstance(c, (tuple, list)) and c[0] == "mux":
                self.mux_map[c[1]] = base + i
            else:
                self.adc_pin_ch[c] = base + i
    self.mux_sw_us = 0
    self.mux_last = 9
    self.mux_prev = 9
    # button: toggle times (us) of the raw contact, pulled up (released = 1)
    self.btn_edges = array.array("q", bytes(8 * 128))
    self.btn_n = 0
    self.btn_i = 0
    if self.btn_pin >= 0:
        self.pins[self.btn_pin] = 1
    # LED history ring: (t_ms, level) pairs
    self.led_ring = array.array("q", bytes(8 * 256))
    self.led_n = 0
    # --- timers, watchdog, stall ---
    self.timers = []
    self.wdt_timeout = 0
    self.wdt_last = 0
    self.stall_us = 0
    # --- scenario events ---
    evs = []
    for ev in cfg.get("events", []):
        e = dict(ev)
        e["t_us"] = int(float(e.get("t", 0.0)) * 1000000)
        evs.append(e)
    for i in range(1, len(evs)):
        if evs[i]["t_us"] < evs[i - 1]["t_us"]:
            evs.sort(key=lambda e: e["t_us"])    # (MicroPython's sort is not stable: runners pre-sort)
            break
    self.events = evs
    self.ev_i = 0
    self.host_i = 0
    dur = cfg.get("duration_s")
    self.end_us = int(float(dur) * 1000000) if dur is not None else NEVER
    self.truth_period = int(cfg.get("truth_period_ms", 10)) * 1000
    self.next_truth = NEVER
    self.next_poll = NEVER
    self.next_snap = NEVER
    self.next_due = 0
    self._in_run = False
    self._wall0 = 0
    self._virt0 = 0
    self.stats = {"host_events": 0}
    open_files(self)
    restore(self)
    self.plant.sense(self.codes)
    if self.truth_f is not None:
        self.next_truth = self.now
    if self.fifo is not None:
        self.next_poll = self.now
    if self.realtime:
        self.next_snap = self.now + 2000000
        self._wall0 = _rt.time_ns() // 1000
        self._virt0 = self.now
    self._due()


def open_files(self):
    c = self.cfg
    self.truth_f = open(c["truth"], "a") if c.get("truth") else None
    self.fifo = None
    self.poll = None
    if c.get("control"):
        import select
        self.fifo = open(c["control"], "r+b")     # r+ on a FIFO never blocks on open (Linux)
        self.poll = select.poll()
        self.poll.register(self.fifo, select.POLLIN)
    self.ack_f = open(c["ack_fifo"], "r+b") if c.get("ack_fifo") else None
    self.result_path = c.get("result")
    self.result_f = open(self.result_path, "w") if self.result_path else None
    self.state_path = c.get("state")
    self.state_f = None
    self._restored = None
    if self.state_path:
        try:
            with open(self.state_path) as f:
                txt = f.read()
            if txt.strip():
                self._restored = json.loads(txt)
        except (OSError, ValueError):
            self._restored = None
        self.state_f = open(self.state_path, "w")
        self._state_len = 0


def restore(self):
    s = self._restored
    self._restored = None
    if s is None or not s.get("resume"):
        self.save_state(False)
        return
    if s.get("plant_seed") != self.plant_seed:
        self.save_state(False)
        return
    self.now = int(s["now"])
    self.plant.restore(s["plant"])
    self.duty = self.plant.duty
    self.ev_i = int(s.get("ev_i", 0))
    self.host_i = int(s.get("host_i", 0))
    self.boots = int(s.get("boots", 1)) + 1
    self.stats = s.get("stats", self.stats)
    if "cause" in s and "reset_cause" not in self.cfg:
        self.reset_cause = CAUSES.get(s["cause"], PWRON_RESET)
    edges = s.get("btn_edges", [])
    for i in range(len(edges)):
        self.btn_edges[i] = edges[i]
    self.btn_n = len(edges)
    off = int(s.get("off_us", 0))
    if off > 0:                       # power was off: the plant goes on with vented valves
        self.plant.step_to(self.now + off)
        self.now += off
    self.plant.t_us = self.now if self.plant.t_us < self.now else self.plant.t_us
    self.save_state(False)


def save_state(self, resume=True, cause=None, off_us=0):
    """Snapshot the world into the state file (rewritten in place, padded: no truncate on the VM)."""
    if self.state_f is None:
        return
    edges = [self.btn_edges[i] for i in range(self.btn_i, self.btn_n)]
    st = {"resume": bool(resume), "now": self.now, "plant_seed": self.plant_seed,
          "plant": self.plant.state(), "ev_i": self.ev_i, "host_i": self.host_i, "boots": self.boots,
          "stats": self.stats, "btn_edges": edges, "off_us": off_us}
    if cause:
        st["cause"] = cause
    txt = json.dumps(st)
    f = self.state_f
    f.seek(0)
    f.write(txt)
    if len(txt) < self._state_len:
        f.write(" " * (self._state_len - len(txt)))
    else:
        self._state_len = len(txt)
    f.flush()


def handle_event(self, ev):
    """Apply one event dict {"do": ..., ...} now (scenario list, control FIFO, or tests)."""
    do = ev.get("do")
    pl = self.plant
    if do == "press_button":
        press_button(self, float(ev.get("hold_s", 0.15)), ev.get("bounce", False))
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
        pl.place(ev.get("object", {"kind": ev.get("kind", "rigid")}))
    elif do == "remove":
        pl.remove()
    elif do == "jig":
        f = pl.fingers[int(ev.get("finger", 1)) - 1]
        a = ev.get("angle_deg", ev.get("deg"))
        if ev.get("release"):
            a = None
        f.jig = None if a is None else float(a)
        if a is None:
            f.fc = 0.0
    elif do == "load":
        f = pl.fingers[int(ev.get("finger", 1)) - 1]
        if "mass_g" in ev:
            f.load_n = float(ev["mass_g"]) * 1e-3 * P.G
        else:
            f.load_n = float(ev.get("force_n", 0.0) or 0.0)
    elif do == "host":
        host_event(self, ev)
    elif do == "power_cut":
        self.duty[0] = self.duty[1] = self.duty[2] = 0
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
    t0 = self.now + 1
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
    keep = [self.btn_edges[i] for i in range(self.btn_i, self.btn_n)]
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


def led_history(self):
    """[(t_ms, level), ...] of the LED pin's last 128 changes, oldest first."""
    n = self.led_n
    out = []
    for k in range(max(0, n - 128), n):
        j = (k % 128) * 2
        out.append((self.led_ring[j], self.led_ring[j + 1]))
    return out


def result(self):
    pl = self.plant
    o = pl.obj
    res = {
        "virtual_s": self.now * 1e-6,
        "object_state": pl.object_state(),
        "max_true_force_n": [f.max_fc for f in pl.fingers],
        "final_true_force_n": [f.fc for f in pl.fingers],
        "final_angle_deg": [f.theta for f in pl.fingers],
        "final_pressure_kpa": [f.pc for f in pl.fingers],
        "final_duty_u16": list(self.duty),
        "lift_m": pl.z.value(pl.t_us * 1e-6), "rotation_deg": pl.rot.value(pl.t_us * 1e-6),
        "dropped": bool(o and o["dropped"] and not o["released"]),
        "deformed": bool(o and o["deformed"]),
        "released": bool(o and o["released"]),
        "was_gripped": bool(o and o["was_gripped"]),
        "object": o["prm"] if o else None,
        "plant_events": [list(e) for e in pl.events],
        "boots": self.boots,
        "led": led_history(self)[-64:],
        "hand": pl.hand,
    }
    return res


def finish(self):
    """Scenario time is up: write the result and end the VM (EXIT_DONE)."""
    if self.truth_f is not None:
        self.write_truth()
    if self.result_f is not None:
        self.result_f.write(json.dumps(result(self)))
        self.result_f.flush()
    self.exit_vm(EXIT_DONE, None)
