# SPDX-License-Identifier: MIT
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
from simvm_world import CAUSES, NEVER, PWRON_RESET, _rt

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


def init(self, cfg):
    import gc
    gc.collect()
    # the long-lived buffers first, before the set-up's garbage: allocated low and together, they do not
    # split the heap the firmware allocates from afterwards
    self.codes = array.array("h", bytes(2 * simvm_plant.N_CH))
    self.noise = array.array("b", bytes(256))
    self.btn_edges = array.array("q", bytes(8 * 128))
    self.led_ring = array.array("i", bytes(4 * 256))
    self.pins = bytearray(64)
    self.mux_map = bytearray(b"\x09" * 16)
    self.reserve = bytearray(2048)   # freed only to write the last snapshot/result (World._room)
    self.cfg = cfg
    self.sim_us = 0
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
    r = Rng(0xADC, self.seed)
    noise_lsb = float(opts.get("adc_noise_lsb", P.ADC_NOISE_LSB))
    for i in range(256):
        v = r.gauss(0.0, noise_lsb)
        self.noise[i] = int(v + 0.5) if v >= 0 else -int(-v + 0.5)
    self.ns = mix_seed(0x5EED, self.seed)
    # RP2040-E11 DNL: codes 512 + 1024 k swallow +-ADC_DNL_HALF_WIDTH neighbours (computed on read)
    self.dnl = 1 if opts.get("adc_dnl", opts["adc"] == "rp2040") else 0
    self.dnl_w = P.ADC_DNL_HALF_WIDTH
    # --- pins ---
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
    self.btn_n = 0
    self.btn_i = 0
    if self.btn_pin >= 0:
        self.pins[self.btn_pin] = 1
    # LED history ring: (t_ms, level) pairs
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
        if e.get("do") == "place":
            spec = e.get("object", {"kind": e.get("kind", "rigid")})
            if isinstance(spec, str):
                spec = {"kind": spec}
            e["prm"] = P.object_params(spec.get("kind", "none"), self.seed, spec)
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
    # events due now (t = 0: e.g. a button held while the board powers up, the safe-boot case) are in
    # place before boot.py reads a single pin
    evs = self.events
    while self.ev_i < len(evs) and evs[self.ev_i]["t_us"] <= self.now and evs[self.ev_i].get("do") != "host":
        ev = evs[self.ev_i]
        self.ev_i += 1
        self.handle_event(ev)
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
        self._state_len = 0     # the file is rewritten only at the end of restore()


def restore(self):
    """Resume the world from the state file's snapshot if it asks for it; then the file is rewritten
    (resume cleared) - the last step of the set-up, so a set-up that fails earlier loses nothing."""
    s = self._restored
    self._restored = None
    if s is not None and s.get("resume") and s.get("plant_seed") == self.plant_seed:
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
    if self.state_path:
        self.state_f = open(self.state_path, "w")
    self.save_state(False)
