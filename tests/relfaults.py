# SPDX-License-Identifier: MIT
"""Fault-injection harness on tests/fwplant (runs on the MicroPython VM and on CPython): test_rel_faults.py.

``run_case(case)`` -> dict: builds a Rig with a calibrated hand, brings it to the case's phase (idle,
grasp: the fault is injected while idle and a plastic-cup grasp starts at once, hold: holding at target), injects the fault, steps the real
controller at 200 Hz until a fault latches (or ``limit_ms``), then 500 ms more, and reports the detection
time (ms from injection), the fault code/finger/channel, the EV fault event, the PWM duties actually
written at the end, the plant's peak chamber pressure and contact force after injection.
Fault kinds: open/short/stuck (bend, force, press channel of one finger), noise (a 0.5 s burst of
+-NOISE_LSB16 counts on a channel), leak, stuck_open, stuck_closed (one finger's valve).
"""

import fwplant

NOISE_LSB16 = 20000  # 16-bit counts: the sim's 300-LSB 12-bit burst is ~4800 counts rms


class FaultPlant:
    """Wraps a FingerPlant's valve/pneumatics for leak and stuck valves (the rest stays fwplant's)."""

    def __init__(self, fp, kind):
        self.fp = fp
        self.kind = kind
        self.orig = fp.advance
        fp.advance = self.advance

    def advance(self, dt_us):
        fp = self.fp
        d = fp.duty
        if self.kind == "stuck_open":
            fp.duty = 65535
        elif self.kind == "stuck_closed":
            fp.duty = 0
        self.orig(dt_us)
        fp.duty = d
        if self.kind == "leak":  # chamber vents through a hole: time constant 50 ms (as the sim's leak)
            fp.p_Pa -= fp.p_Pa * dt_us // 50000


def run_case(case, cal_path):
    kind = case["kind"]
    fi = case.get("finger", 1) - 1
    ch = case.get("channel", "bend")
    phase = case.get("phase", "idle")
    r = fwplant.Rig(cal_path)
    for f in r.plant.fingers:
        f.obj_cdeg = case.get("obj_cdeg", 3000)
        f.obj_k = case.get("obj_k", 300)
    if phase == "hold":
        assert r.cmd("grasp plastic_cup").startswith("OK")
        r.run_ms(12000)
        if phase == "hold":
            assert [f.status for f in r.ctl.hand.fingers] == [3, 3, 3], [f.status for f in r.ctl.hand.fingers]
    else:
        r.run_ms(500)
    r.events()
    pf = r.plant.fingers[fi]
    m = r.m
    noise = [0]
    if kind in ("open", "short", "stuck"):
        if kind == "stuck":
            v = {"bend": pf.bend_counts, "force": lambda: pf.force_counts(0), "press": pf.press_counts}[ch]()
        else:
            v = 0 if kind == "open" else 65535
        setattr(pf, ch + "_override", v)
    elif kind == "noise":
        orig = m.read_channel
        want = {"bend": "bend", "force": "force", "press": "pressure"}[ch]

        def noisy(pin_id, orig=orig):
            c = orig(pin_id)
            if noise[0] and m.last_kind == (want, fi):
                c += r.plant.noise(NOISE_LSB16)
                c = 0 if c < 0 else (65535 if c > 65535 else c)
            return c

        m.read_channel = noisy
        _track_kind(m)
        noise[0] = 1
    elif kind != "none":
        FaultPlant(pf, kind)
    if phase == "grasp":  # the fault is there when a grasp starts (t counts from the grasp command)
        assert r.cmd("grasp plastic_cup").startswith("OK")
    t = 0
    det = -1
    h = r.ctl.hand
    peak_p = 0
    peak_fc = 0
    limit = case.get("limit_ms", 8000)
    while t < limit + 500:
        r.step()
        t += 5
        if kind == "noise" and t >= case.get("burst_ms", 500):
            noise[0] = 0
        for f in r.plant.fingers:
            if f.p_Pa > peak_p:
                peak_p = f.p_Pa
            if f.fc_mN > peak_fc:
                peak_fc = f.fc_mN
        if det < 0 and h.fault_code:
            det = t
            limit = t  # 500 ms more after the trip
    evs = [e for e in r.events() if e.get("ev") == "fault"]
    from softhand_shared import protocol as P
    from softhand_fw.limits import CH_NAMES

    return {
        "case": case,
        "detect_ms": det,
        "code": P.FAULT_NAMES[h.fault_code],
        "finger": h.fault_finger,
        "channel": CH_NAMES[h.fault_channel],
        "events": evs,
        "duties": r.duties(),
        "states": [f.state for f in h.fingers],
        "peak_kPa": peak_p // 1000,
        "peak_fc_mN": peak_fc,
        "status": r.cmd("status")[:9],
    }


def _track_kind(m):
    """Remember which (kind, finger) the last ADC read was for (the noise wrapper needs it)."""
    orig = m.read_channel
    m.last_kind = None

    def rd(pin_id):
        if m.mux is not None and pin_id == m.mux["sig"]:
            sel = m.mux["sel"]
            n = 0
            for b in range(4):
                p = m.pins.get(sel[b])
                if p is not None and p.v:
                    n |= 1 << b
            m.last_kind = m.mux_chan[n]
        else:
            m.last_kind = m.chan.get(pin_id)
        return orig(pin_id)

    m.read_channel = rd
