# SPDX-License-Identifier: MIT
"""A minimal, integer-only hand plant and fake hardware objects for the firmware's closed-loop tests.

Runs on the MicroPython VM and on CPython. It is NOT the project's simulator (host/softhand_sim): just
enough physics to close the loop, with every step allocation-free (ints only), so the firmware's
heap_lock() test can include it.

- Valve: 60 Hz PWM with the VQ110U's 3.5 ms opening / 2 ms closing delay: flow fraction
  (on_us - 1.5 ms) / period when on_us >= 3.5 ms, else 0. Supply SUPPLY_PA.
- Pneumatics: first-order chamber pressure (time constant TAU_P_US).
- Bending: unobstructed angle follows p / 5 cdeg per Pa (60 kPa -> 120 deg) with TAU_B_US; an object at
  angle obj_cdeg with stiffness obj_k (mN per deg; finger stiffness KF 150 mN/deg) stops it: the finger
  settles where the two springs balance and F_c = the object's spring force.
- Sensors: flex R = r0 + (r90 - r0) theta / 90 deg; FSR conductance from F_c + F_i(theta) + noise, where
  F_i is the calibration's own polynomial (fixedpoint.eval_poly_mN) so the model is exact up to noise;
  47 kOhm dividers; ASDX pressure sensor. Overrides inject faults (a count per channel, -1 = none).
- FakeMachine(plant, profile): Pin, ADC, PWM, WDT, Timer (callbacks fired by FakeClock.sleep_us).
- FakeClock: virtual ticks_us/ticks_ms (wrap 2**30), sleep_us advances the plant.
"""

from softhand_shared import fixedpoint

SUPPLY_PA = 80000
TAU_P_US = 150000
TAU_B_US = 80000
KF = 150  # finger bending stiffness, mN per deg of blocked bending
PWM_PERIOD_US = 16667
RIGID_K = 5000  # mN per deg: a spray can
SOFT_K = 20  # mN per deg: a woolly hat
SUB_US = 1000  # plant integration step


class FingerPlant:
    def __init__(self, fc, divider_ohm):
        self.r0 = fc["bend"]["r0_ohm"]
        self.r90 = fc["bend"]["r90_ohm"]
        self.gain_q8 = fc["fsr"]["mN_per_uS_q8"]
        self.offset_uS = fc["fsr"]["offset_uS"]
        p = fc["internal"]
        self.deg = p["degree"]
        self.center = p["center_cdeg"]
        self.half = p["half_cdeg"]
        self.coefs = list(p["coef_q6"])
        self.div = divider_ohm
        self.duty = 0
        self.p_Pa = 0
        self.free_cdeg = 0  # unobstructed angle
        self.angle_cdeg = 0
        self.fc_mN = 0
        self.fi_mN = 0
        self.obj_cdeg = -1  # -1: free space
        self.obj_k = RIGID_K
        self.max_fc_mN = 0
        self.bend_override = -1
        self.force_override = -1
        self.press_override = -1
        self.noise_mN = 40

    def advance(self, dt_us):
        on = self.duty * PWM_PERIOD_US // 65536
        eff = on - 1500 if on >= 3500 else 0
        p_tgt = SUPPLY_PA * eff // PWM_PERIOD_US
        self.p_Pa += (p_tgt - self.p_Pa) * dt_us // TAU_P_US
        tgt = self.p_Pa // 5
        self.free_cdeg += (tgt - self.free_cdeg) * dt_us // TAU_B_US
        a = self.free_cdeg
        fc = 0
        if self.obj_cdeg >= 0 and a > self.obj_cdeg:
            d = a - self.obj_cdeg
            k = self.obj_k
            a = self.obj_cdeg + d * KF // (KF + k)
            fc = d * KF * k // ((KF + k) * 100)
        self.angle_cdeg = a
        self.fc_mN = fc
        if fc > self.max_fc_mN:
            self.max_fc_mN = fc

    def bend_counts(self):
        if self.bend_override >= 0:
            return self.bend_override
        r = self.r0 + (self.r90 - self.r0) * self.angle_cdeg // 9000
        return 65535 * self.div // (r + self.div)

    def force_counts(self, noise):
        if self.force_override >= 0:
            return self.force_override
        fi = fixedpoint.eval_poly_mN(self.coefs, self.deg, self.angle_cdeg, self.center, self.half)
        self.fi_mN = fi
        fm = self.fc_mN + fi + noise
        # invert F_m = (G_uS - offset) * gain / 256 -> G in nS
        g_nS = fm * 256000 // self.gain_q8 + self.offset_uS * 1000
        if g_nS <= 0:
            return 0
        # counts = 65535 R_E / (R + R_E), R = 1e9 / G
        return 65535 * self.div * g_nS // (1000000000 + self.div * g_nS)

    def press_counts(self):
        if self.press_override >= 0:
            return self.press_override
        return 6554 + 52428 * self.p_Pa // 689476


class Plant:
    def __init__(self, calib_obj):
        self.fingers = [FingerPlant(calib_obj["fingers"][i], calib_obj["divider_ohm"]) for i in range(3)]
        self.rng = 12345
        self.button_level = 1  # pin level: 1 released (pull-up), 0 pressed
        self.now_us = 0
        self.acc_us = 0
        self.schedule = []  # [(t_us, level), ...] button edges, sorted
        self.sched_i = 0

    def noise(self, amp):
        # xorshift32, kept to 32 bits; triangular noise in [-amp, amp]
        x = self.rng
        x ^= (x << 13) & 0xFFFFFFFF
        x ^= x >> 17
        x ^= (x << 5) & 0xFFFFFFFF
        self.rng = x
        if amp <= 0:
            return 0
        return ((x & 0xFFFF) * amp >> 16) - (((x >> 16) & 0xFFFF) * amp >> 16)

    def advance(self, dt_us):
        self.now_us += dt_us
        self.acc_us += dt_us
        while self.sched_i < len(self.schedule) and self.schedule[self.sched_i][0] <= self.now_us:
            self.button_level = self.schedule[self.sched_i][1]
            self.sched_i += 1
        while self.acc_us >= SUB_US:
            self.acc_us -= SUB_US
            for i in range(3):
                self.fingers[i].advance(SUB_US)


class FakeClock:
    """hal.Clock-compatible virtual clock; sleep_us advances the plant and fires fake timers."""

    def __init__(self, plant, machine=None):
        self.plant = plant
        self.us = 0
        self.machine = machine

    def ticks_us(self):
        return self.us & 0x3FFFFFFF

    def ticks_ms(self):
        return (self.us // 1000) & 0x3FFFFFFF

    def ticks_diff(self, a, b):
        return ((a - b + 0x20000000) & 0x3FFFFFFF) - 0x20000000

    def ticks_add(self, a, d):
        return (a + d) & 0x3FFFFFFF

    def sleep_us(self, n):
        if n > 0:
            self.us += n
            self.plant.advance(n)
            if self.machine is not None:
                self.machine.tick(self.us)

    def sleep_ms(self, n):
        self.sleep_us(n * 1000)


class _Pin:
    IN = 0
    OUT = 1
    PULL_UP = 1
    PULL_DOWN = 2

    def __init__(self, m, pid, mode=-1, pull=-1, value=None):
        self.m = m
        self.id = pid
        self.v = value if value is not None else 0
        m.pins[pid] = self

    def value(self, v=None):
        if v is None:
            if self.id == self.m.button_pin:
                return self.m.plant.button_level
            return self.v
        self.v = v
        return None


class _ADC:
    ATTN_11DB = 3

    def __init__(self, m, pin, atten=None):
        self.m = m
        self.id = pin.id

    def read_u16(self):
        return self.m.read_channel(self.id)


class _PWM:
    def __init__(self, m, pin, freq=60, duty_u16=0):
        self.m = m
        self.id = pin.id
        self.d = duty_u16
        self.f = freq
        m.pwms[pin.id] = self
        m.apply(pin.id, duty_u16)

    def duty_u16(self, v=None):
        if v is None:
            return self.d
        self.d = v
        self.m.apply(self.id, v)

    def freq(self, f=None):
        if f is None:
            return self.f
        self.f = f

    def deinit(self):
        self.duty_u16(0)


class _WDT:
    def __init__(self, m, timeout):
        self.m = m
        self.timeout_ms = timeout
        self.last_ms = m.now_ms
        m.wdt = self

    def feed(self):
        self.last_ms = self.m.now_ms


class _Timer:
    PERIODIC = 1
    ONE_SHOT = 0

    def __init__(self, m, tid, mode=1, period=1000, callback=None):
        self.m = m
        self.period = period
        self.cb = callback
        self.next_ms = m.now_ms + period
        m.timers.append(self)

    def deinit(self):
        self.cb = None


class FakeMachine:
    """Just the machine API subset the firmware uses, backed by Plant (test use only)."""

    def __init__(self, plant, profile, with_wdt=False):
        self.plant = plant
        self.profile = profile
        self.pins = {}
        self.pwms = {}
        self.timers = []
        self.wdt = None
        self.now_ms = 0
        self.wdt_expired = 0
        self.button_pin = profile["button"]
        self.valve_pins = list(profile["valves"])
        self.chan = {}  # native pin id -> (kind, finger)
        self.mux_chan = [None] * 16  # mux channel -> (kind, finger)
        for kind in ("bend", "force", "pressure"):
            chans = profile.get(kind)
            if chans:
                for i in range(3):
                    c = chans[i]
                    if isinstance(c, tuple):
                        self.mux_chan[c[1]] = (kind, i)
                    else:
                        self.chan[c] = (kind, i)
        self.mux = profile.get("adc_mux")
        m = self

        class Pin(_Pin):
            def __init__(self, pid, mode=-1, pull=-1, value=None):
                _Pin.__init__(self, m, pid, mode, pull, value)

        class ADC(_ADC):
            def __init__(self, pin, atten=None):
                _ADC.__init__(self, m, pin, atten)

        class PWM(_PWM):
            def __init__(self, pin, freq=60, duty_u16=0):
                _PWM.__init__(self, m, pin, freq, duty_u16)

        self.Pin = Pin
        self.ADC = ADC
        self.PWM = PWM
        if with_wdt:

            class WDT(_WDT):
                def __init__(self, id=0, timeout=5000):
                    _WDT.__init__(self, m, timeout)

            class Timer(_Timer):
                def __init__(self, tid=-1, mode=1, period=1000, callback=None):
                    _Timer.__init__(self, m, tid, mode, period, callback)

            self.WDT = WDT
            self.Timer = Timer

    def reset_cause(self):
        return 1

    def apply(self, pin_id, duty):
        for i in range(3):
            if self.valve_pins[i] == pin_id:
                self.plant.fingers[i].duty = duty

    def duties(self):
        return [self.plant.fingers[i].duty for i in range(3)]

    def read_channel(self, pin_id):
        if self.mux is not None and pin_id == self.mux["sig"]:
            sel = self.mux["sel"]
            n = 0
            for b in range(4):
                p = self.pins.get(sel[b])
                if p is not None and p.v:
                    n |= 1 << b
            kc = self.mux_chan[n]
        else:
            kc = self.chan.get(pin_id)
        if kc is None:
            return 0
        f = self.plant.fingers[kc[1]]
        if kc[0] == "bend":
            c = f.bend_counts() + self.plant.noise(2)
        elif kc[0] == "force":
            c = f.force_counts(self.plant.noise(f.noise_mN))
        else:
            c = f.press_counts()
        return 0 if c < 0 else (65535 if c > 65535 else c)

    def tick(self, now_us):
        self.now_ms = now_us // 1000
        for t in self.timers:
            while t.cb is not None and self.now_ms >= t.next_ms:
                t.next_ms += t.period
                t.cb(t)
        if self.wdt is not None and self.now_ms - self.wdt.last_ms > self.wdt.timeout_ms:
            self.wdt_expired = 1


def test_calibration(thresholds=(300, 300, 300), preset="plastic_cup"):
    """A valid sealed calibration for the plant: the example calibration with lower thresholds."""
    from softhand_shared import calib

    c = calib.example_calibration()
    body = {k: v for k, v in c.items() if k != "checksum"}
    for i in range(3):
        body["fingers"][i]["threshold_mN"] = thresholds[i]
    body["preset"] = preset
    return calib.seal(body)


def compile_mpy(dest):
    """CPython only: mpy-cross (for the x64 unix VM) the firmware, the shared package and this plant into ``dest`` (a folder laid
    out like a board's /lib) and return it. A board runs .mpy files: compiling the sources on the device
    needs more heap than the 128 KB the firmware must fit in (the compiler's transient peak)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    dest = Path(dest)
    jobs = [(root / "tests" / "fwplant.py", dest / "fwplant.mpy")]
    for pkg, base in (("softhand_fw", root / "board"), ("softhand_shared", root / "shared")):
        (dest / pkg).mkdir(parents=True, exist_ok=True)
        for src in sorted((base / pkg).glob("*.py")):
            jobs.append((src, dest / pkg / (src.stem + ".mpy")))
    for src, out in jobs:
        mpy_cross(src, out)
    return dest


def mpy_cross(src, out):
    """CPython only: compile one .py to .mpy for the x64 unix VM (source name kept short, as a deploy would)."""
    import subprocess
    import sys
    from pathlib import Path

    cross = str(Path(sys.executable).with_name("mpy-cross"))
    name = Path(src).parent.name + "/" + Path(src).name
    subprocess.run(
        [cross, "-march=x64", "-s", name, "-o", str(out), str(src)], check=True, timeout=60, capture_output=True
    )


class Rig:
    """Plant + fake machine + virtual clock + the real firmware controller, stepped at 200 Hz (VM or CPython).

    ``Rig(calib_path, profile="pico")``: the calibration file must exist already (or not, to test that).
    ``cmd(text)`` -> reply str; ``run_ms(ms)`` steps the controller; ``watch`` (optional callable) is called
    after every step with the rig; ``events()`` drains EV lines as dicts.
    """

    def __init__(self, calib_path, profile="pico", calib_obj=None, with_wdt=False):
        import json
        from softhand_fw import app, profiles

        if calib_obj is None:
            try:
                with open(calib_path) as f:
                    calib_obj = json.load(f)
            except (OSError, ValueError):
                calib_obj = None
        if calib_obj is None or "fingers" not in calib_obj:
            calib_obj = PLANT_DEFAULT
        self.prof = profiles.PROFILES[profile]
        self.plant = Plant(calib_obj)
        self.m = FakeMachine(self.plant, self.prof, with_wdt)
        self.clk = FakeClock(self.plant, self.m)
        self.ctl = app.build(self.prof, self.clk, calib_path, self.m)
        self.watch = None

    def cmd(self, text):
        return self.ctl.handle_line(text.encode()).decode()

    def step(self):
        self.clk.sleep_us(5000)
        self.ctl.step(self.clk.ticks_us())
        if self.watch is not None:
            self.watch(self)

    def run_ms(self, ms):
        n = ms // 5
        for _ in range(n):
            self.step()

    def events(self):
        import json

        return [json.loads(e[3:]) for e in self.ctl.drain_events()]

    def duties(self):
        return self.m.duties()

    def states(self):
        return [f.state for f in self.ctl.hand.fingers]

    def statuses(self):
        return [f.status for f in self.ctl.hand.fingers]

    def fc(self):
        return [f.est.fc_mN for f in self.ctl.hand.fingers]

    def true_fc(self):
        return [f.fc_mN for f in self.plant.fingers]


# Plant sensor parameters when the board has no (valid) calibration: the thesis-like example values.
PLANT_DEFAULT = {
    "divider_ohm": 47000,
    "fingers": [
        {
            "bend": {"r0_ohm": 30000, "r90_ohm": 70000},
            "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
            "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [64000, 64000]},
        }
    ]
    * 3,
}
