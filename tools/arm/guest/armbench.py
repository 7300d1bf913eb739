# SPDX-License-Identifier: MIT
"""Measurements that run ON the QEMU Cortex-M0 MicroPython (frozen by tools/arm/build.py; driven by
tools/bench_arm.py and tests/test_arm_fw.py).

- ``instr_per_tick()``: ARMv6-M instructions per time.ticks_us() unit, measured with an asm_thumb loop of
  exactly 2 instructions per iteration (QEMU's -icount advances the guest clock per instruction; the
  port's SysTick arithmetic and QEMU's nRF51 clock decide how many make one "microsecond").
- ``emitter_loops(n)``: the same integer loop as bytecode and as viper (frozen with -march=armv6m).
- ``Rig(calib_path, profile, pressure)``: fwplant's plant + fake machine + virtual clock around the real
  ``app.build()``; ``m0`` = gc.mem_alloc() before the firmware is imported (the plant is the test's, not
  the firmware's), ``boot`` = bytes above m0 after build(), ``peak`` = the highest bytes above m0 seen
  (live steps: after gc.collect(); commands: collected before, not after, so their garbage counts).
- ``Rig.freeze()``: every ADC returns the code it read last (no plant in the measured loop: only firmware
  work is timed), ``Rig.stages(n)``: ticks per n iterations of each stage (``empty`` loop subtracted by
  the host).
All measured loops allocate nothing; the host turns ticks into instructions.
"""
import gc
import sys
import time

import micropython

import fwplant

MASK = 0x3FFFFFFF


@micropython.asm_thumb
def _spin(r0):
    label(loop)   # noqa: F821
    sub(r0, 1)    # noqa: F821
    bne(loop)     # noqa: F821


def instr_per_tick(n=2000000):
    t = time.ticks_us()
    _spin(n)
    d = time.ticks_diff(time.ticks_us(), t)
    return 2 * n / d


@micropython.viper
def _loop_viper(n: int) -> int:
    x = 0
    i = 0
    while i < n:
        x = (x + i * 3) & 0xFFFF
        i += 1
    return x


def _loop_bytecode(n):
    x = 0
    for i in range(n):
        x = (x + i * 3) & 0xFFFF
    return x


def emitter_loops(n=20000):
    """ticks for n iterations of x = (x + i * 3) & 0xFFFF as bytecode and as (frozen) viper, and n = 0."""
    out = {}
    for name, fn in (("bytecode", _loop_bytecode), ("viper", _loop_viper)):
        for k in (0, n):
            t = time.ticks_us()
            fn(k)
            out["%s_%d" % (name, k)] = time.ticks_diff(time.ticks_us(), t)
    out["n"] = n
    return out


def profile(name="esp32s3", pressure=False):
    """A copy of the firmware's board profile (pressure channels dropped unless ``pressure``)."""
    from softhand_fw import profiles
    p = dict(profiles.PROFILES[name])
    if not pressure:
        p["pressure"] = None
    sys.modules.pop("softhand_fw.profiles", None)
    return p


class FrozenADC:
    def __init__(self, v):
        self.v = v

    def read_u16(self):
        return self.v


class FrozenOut:
    """A valve's PWM (``duty_u16``) or the button's pin (``value``) after ``Rig.freeze()``: keeps the value
    written or read last, drives and reads no plant (a board's methods are C; this Python one costs more,
    as FrozenADC's read_u16 does)."""
    def __init__(self, v):
        self.v = v

    def _get_set(self, v=None):
        if v is None:
            return self.v
        self.v = v

    duty_u16 = value = _get_set


class Rig:
    def __init__(self, calib_path="/calib.json", prof="esp32s3", pressure=False, plant_calib=None):
        import json
        prof = profile(prof, pressure) if isinstance(prof, str) else prof
        if plant_calib is None:
            with open(calib_path) as f:
                plant_calib = json.load(f)
        self.plant = fwplant.Plant(plant_calib)
        del plant_calib
        self.m = fwplant.FakeMachine(self.plant, prof)
        self.clk = fwplant.FakeClock(self.plant, self.m)
        self.prof = prof
        gc.collect()
        self.m0 = gc.mem_alloc()
        from softhand_fw import app
        self.ctl = app.build(prof, self.clk, calib_path, self.m)
        gc.collect()
        self.boot = gc.mem_alloc() - self.m0
        self.peak = self.boot
        self.peak_what = "boot"
        self.fingers = self.ctl.hand.fingers

    def _sample(self, what):
        a = gc.mem_alloc() - self.m0
        if a > self.peak:
            self.peak = a
            self.peak_what = what

    def cmd(self, line):
        if isinstance(line, str):
            line = line.encode()
        gc.collect()
        r = self.ctl.handle_line(line)
        self._sample(line[:12].decode())
        return r

    def live(self, n, collect_every=50, tele=True):
        """n steps of 5 ms against the plant (telemetry line encoded each step if ``tele``)."""
        ctl, clk, enc = self.ctl, self.clk, self.ctl.enc
        for k in range(n):
            clk.sleep_us(5000)
            ctl.step(clk.ticks_us())
            if tele:
                enc.encode(ctl.tele)
            if collect_every and k % collect_every == 0:
                gc.collect()
                self._sample("steps")
                ctl.drain_events()
                self._sample("events")

    def states(self):
        return [f.state for f in self.fingers]

    def freeze(self):
        """Every ADC input keeps returning the code it read last, every valve's machine.PWM only keeps its duty, the button's pin its level (no
        plant behind either: fwplant's cost per read / write is the test's, not the firmware's), and the
        controller's clock is the firmware's own hal_machine.Clock on ``time`` (C functions, as on a board;
        its ticks_diff has the fake clock's 2**30 period on this 32-bit port); returns the ADC codes."""
        from softhand_fw import hal_machine
        for f in self.fingers:
            hw = f.valve.hw                     # hal_machine.Valve: the firmware's; its .pwm: machine.PWM
            hw.pwm = FrozenOut(hw.pwm.duty_u16())
        b = self.ctl.button                     # the button's machine.Pin: fwplant's reads the plant
        if b is not None and hasattr(b.hw, "pin"):
            b.hw.pin = FrozenOut(b.hw.pin.value())
        self.ctl.clock = hal_machine.Clock(time)
        codes = []
        for f in self.fingers:
            s = f.sense
            for name in ("bend_in", "force_in", "press_in"):
                a = getattr(s, name, None)
                if a is None or not hasattr(a, "adc"):
                    continue
                v = a.adc.read_u16()
                a.adc = FrozenADC(v)
                if "read_u16" in a.__dict__:        # hal_machine.AnalogIn binds the ADC's method on itself
                    a.read_u16 = a.adc.read_u16
                codes.append(v)
        return codes

    def stages(self, n, which=None):
        """ticks_us for n iterations of each stage; the controller keeps its state between stages."""
        from softhand_fw import telemetry
        ctl = self.ctl
        step, tele, hand = ctl.step, ctl.tele, ctl.hand
        encode = ctl.enc.encode
        de = getattr(telemetry, "direct_encoder", None)   # what Controller.run calls per line (None: no
        de = de(ctl.enc) if de is not None else None      # viper, or an older firmware tree: enc.encode)
        if de is not None:
            k_enc, k_buf, k_nf, k_d2, k_tab = de
        f0, f1, f2 = self.fingers
        s0, s1, s2 = f0.sense, f1.sense, f2.sense
        e0, e1, e2 = f0.est, f1.est, f2.est
        ticks = time.ticks_us
        diff = time.ticks_diff
        out = {}
        now = self.clk.ticks_us()
        r = range(n)
        order = which or ("empty", "adc", "sensing", "estimation", "fill", "encode", "step", "total",
                          "stubs", "control")
        for st in order:
            gc.collect()
            if st == "empty":
                t = ticks()
                for _ in r:
                    pass
            elif st == "adc":
                ins = [a for s in (s0, s1, s2) for a in (s.bend_in, s.force_in, getattr(s, "press_in", None))
                       if a is not None]
                if len(ins) == 6:
                    a0, a1, a2, a3, a4, a5 = (a.read_u16 for a in ins)
                    t = ticks()
                    for _ in r:
                        a0(); a1(); a2(); a3(); a4(); a5()  # noqa: E702
                else:
                    rd = [a.read_u16 for a in ins]
                    t = ticks()
                    for _ in r:
                        for g in rd:
                            g()
            elif st == "sensing":
                r0, r1, r2 = s0.read, s1.read, s2.read
                t = ticks()
                for _ in r:
                    r0(); r1(); r2()  # noqa: E702
            elif st == "estimation":
                u0, u1, u2 = e0.update, e1.update, e2.update
                t = ticks()
                for _ in r:
                    u0(s0.angle_cdeg, s0.fm_mN); u1(s1.angle_cdeg, s1.fm_mN); u2(s2.angle_cdeg, s2.fm_mN)  # noqa: E702,E501
            elif st == "fill":
                fill = telemetry.fill
                t = ticks()
                for _ in r:
                    fill(tele, hand, 0, now)
            elif st == "encode":
                t = ticks()
                if de is None:
                    for _ in r:
                        encode(tele)
                else:
                    for _ in r:
                        k_enc(k_buf, tele, k_nf, k_d2, k_tab)
            elif st in ("step", "total"):
                t = ticks()
                if st == "step":
                    for _ in r:
                        now = (now + 5000) & MASK
                        step(now)
                elif de is None:
                    for _ in r:
                        now = (now + 5000) & MASK
                        step(now)
                        encode(tele)
                else:
                    for _ in r:
                        now = (now + 5000) & MASK
                        step(now)
                        k_enc(k_buf, tele, k_nf, k_d2, k_tab)
            elif st in ("stubs", "control"):
                # control = the step with sensing and estimation replaced by no-op stubs (outputs stay at
                # their last real values) minus "stubs", the cost of those 6 calls
                def _read():
                    pass

                def _update(a, b):
                    pass
                for s in (s0, s1, s2):
                    s.read = _read
                for e in (e0, e1, e2):
                    e.update = _update
                try:
                    if st == "control":
                        t = ticks()
                        for _ in r:
                            now = (now + 5000) & MASK
                            step(now)
                    else:
                        q0, q1, q2 = s0.read, s1.read, s2.read
                        v0, v1, v2 = e0.update, e1.update, e2.update
                        t = ticks()
                        for _ in r:
                            q0(); v0(1, 2); q1(); v1(1, 2); q2(); v2(1, 2)  # noqa: E702
                finally:   # back to the class's methods
                    for s in (s0, s1, s2):
                        del s.read
                    for e in (e0, e1, e2):
                        del e.update
            else:
                raise ValueError("unknown stage " + st)
            out[st] = diff(ticks(), t)
        return out


def _no_noise(amp):
    return 0


class Sampled:
    """fwplant's FakeMachine with every sensor value computed BEFORE the step (``refresh()``, after the
    plant advanced) and only looked up inside it: fwplant's sensor model multiplies past 2**30 (and its
    noise generator is 32-bit), which on this 32-bit VM allocates, so under heap_lock only the firmware's
    own work may run. The fingers' bend/force/pressure models are replaced by lookups of the refreshed
    values (noise included) and the plant's noise by 0; fwplant's read_channel (mux decoding, clamping)
    runs unchanged and allocates nothing."""

    def __init__(self, m):
        self.m = m
        self.codes = [[0, 0, 0] for _ in range(3)]
        for i in range(3):
            f = m.plant.fingers[i]
            c = self.codes[i]
            f.bend_counts = lambda c=c: c[0]
            f.force_counts = lambda noise, c=c: c[1]
            f.press_counts = lambda c=c: c[2]
        m.plant.noise = _no_noise
        self.refresh()

    def refresh(self):
        pl = self.m.plant
        noise = fwplant.Plant.noise
        FP = fwplant.FingerPlant
        for i in range(3):
            f = pl.fingers[i]
            c = self.codes[i]
            c[0] = FP.bend_counts(f) + noise(pl, 2)
            c[1] = FP.force_counts(f, noise(pl, f.noise_mN))
            c[2] = FP.press_counts(f)


def locked_steps(rig, smp, n, watch=None):
    """n steps of 5 ms: plant + ADC refresh unlocked, then step + telemetry encode under heap_lock (any
    allocation in the firmware raises MemoryError, a small int past +-2**30 included). -> steps done.
    A sleep inside the step (the pico mux's settle time) only advances the clock there; the plant catches
    up on it after the unlock (its physics is not 32-bit-safe)."""
    ctl, clk, enc = rig.ctl, rig.clk, rig.ctl.enc
    lock, unlock = micropython.heap_lock, micropython.heap_unlock
    real_sleep = fwplant.FakeClock.sleep_us
    pend = [0]

    def lite_sleep(us):
        if us > 0:
            clk.us += us
            pend[0] += us
    clk.sleep_us = lite_sleep
    try:
        for _ in range(n):
            real_sleep(clk, 5000)
            smp.refresh()
            now = clk.ticks_us()
            lock()
            try:
                ctl.step(now)
                enc.encode(ctl.tele)
            finally:
                unlock()
            if pend[0]:
                clk.plant.advance(pend[0])
                pend[0] = 0
            if watch is not None:
                watch()
    finally:
        del clk.sleep_us
    return n
