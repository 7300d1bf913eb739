# SPDX-License-Identifier: MIT
"""The simulated hand's physics (host/softhand_sim/vm/simvm_plant.py), open loop, on CPython and on the VM.

Each test drives the plant the way the valves would (duty_u16 per finger) and checks the behaviour the
thesis reports, from the plant's own readings (ADC codes turned back into volts/ohms/newtons) and its truth.
Budget: ~10 s.
"""

import importlib
import json
import sys

import numpy as np

from vmrun import SIMVM, run_vm

VCC = 3.3
RE = 47000.0


def _mods():
    """simvm_params / simvm_plant imported from the vm folder without leaving it on sys.path."""
    sys.path.insert(0, str(SIMVM))
    try:
        params = importlib.import_module("simvm_params")
        plant = importlib.import_module("simvm_plant")
    finally:
        sys.path.remove(str(SIMVM))
    return params, plant


P, SP = _mods()


def fsr_force_n(code):
    """The FSR reading as the thesis's host would compute it: divider -> conductance -> F = G / 80 uS."""
    v = max(code, 1) / 4095.0 * VCC
    r = RE * (VCC / v - 1.0)
    return (1e6 / r) / 80.0 if r > 0 else 0.0


def bend_ohm(code):
    v = max(code, 1) / 4095.0 * VCC
    return RE * (VCC / v - 1.0)


def hold(pl, duty, seconds, every_us=5000, sample=None):
    """Run the plant at a duty for a while, sampling codes every ``every_us``; returns [(t, codes, truth)]."""
    codes = pl.__dict__.setdefault("_codes", [0] * 10)  # persistent, as the world's array (stuck ADC)
    out = []
    end = pl.t_us + int(seconds * 1e6)
    pl.duty[:] = duty if isinstance(duty, list) else [duty] * 3
    while pl.t_us < end:
        pl.step_to(pl.t_us + every_us)
        pl.sense(codes)
        out.append((pl.t_us, list(codes), [f.s[SP.FC] for f in pl.fingers], [f.s[SP.TH] for f in pl.fingers]))
    return out


def ramp(pl, start_u16=0, step_u16=1311, period_s=0.2, top_u16=58982, every_us=5000):
    """The thesis calibration ramp (4.3): +2 % duty every 200 ms up to the top."""
    out = []
    d = start_u16
    while d <= top_u16:
        out += hold(pl, d, period_s, every_us)
        d += step_u16
    return out


# ------------------------------------------------------------------------------------------ determinism
DET_SCRIPT = r"""
import simvm_plant
for ps, s in ((1, 1), (1, 2), (2, 1)):
    p = simvm_plant.Plant(ps, s, {"object": {"kind": "soft"}})
    codes = [0] * 10
    rows = []
    for k in range(60):
        p.duty[0] = 20000 + 500 * k
        p.duty[1] = 30000
        p.duty[2] = 40000 - 300 * k
        p.step_to(p.t_us + 7000)
        p.sense(codes)
        rows.append(sum(codes[:9]) * 100 + codes[3])
    print("DET", ps, s, rows[-1], sum(rows), codes[:9])
"""


def test_same_seed_same_hand_on_cpython_and_vm():
    vm = [l for l in run_vm(DET_SCRIPT, path=[SIMVM], heapsize="256k", timeout=60).splitlines() if l.startswith("DET")]
    import io
    import contextlib

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(DET_SCRIPT, "det", "exec"), {"simvm_plant": SP, "__name__": "det"})
    cp = [l for l in buf.getvalue().splitlines() if l.startswith("DET")]
    assert len(vm) == 3 and vm == cp, (vm, cp)
    # a different plant seed is a different hand, a different noise seed different readings
    assert vm[0].split()[3:] != vm[2].split()[3:]
    assert vm[0].split()[3:] != vm[1].split()[3:]


def test_plant_seed_draws_a_different_hand():
    a, b = P.hand(1), P.hand(2)
    assert a != b
    assert P.hand(1) == a  # pure function of the seed
    for f in a + b:
        assert 26000 < f["r0_ohm"] < 34000  # thesis fig. 3.2: ~30 kOhm flat
        r90 = f["r0_ohm"] * (1 + 90 * f["flex_s_per_deg"])
        assert 55000 < r90 < 85000  # ~70 kOhm at 90 deg
        assert 0.8 < f["fsr_gain"] < 1.2


# ------------------------------------------------------------------------------------------ valves, LPF
def test_pressure_follows_duty_with_valve_dead_time():
    pl = SP.Plant(3, 3, {"lpf_ml": 30})
    hold(pl, 13000, 2.0)  # 19.8 % duty: 3.3 ms pulse < 3.5 ms opening delay
    assert pl.fingers[0].s[SP.PC] < 0.01
    res = {}
    for pct in (40, 60, 80):
        hold(pl, int(pct * 655.35), 3.0)
        res[pct] = pl.fingers[0].s[SP.PC]
    assert res[40] < res[60] < res[80] <= 65.0
    assert 40.0 < res[80] < 62.0  # thesis 5.1.2: 0..80 % duty gives 0..~60 kPa
    hold(pl, 65535, 3.0)
    assert pl.fingers[0].s[SP.TH] > 120.0  # free bending beyond 120 deg at high duty (thesis 5.3)


def _ripple(lpf_ml):
    pl = SP.Plant(4, 4, {"lpf_ml": lpf_ml})
    hold(pl, 32768, 3.0)  # thesis 5.2: 50 % duty, held
    rows = hold(pl, 32768, 1.0, every_us=1000)  # 1 kHz look at the FSR
    f = np.array([fsr_force_n(c[3]) for _, c, _, _ in rows])
    return f, pl


def test_without_lpf_the_fsr_ripples_at_60_hz():
    raw, _ = _ripple(0)
    filt, _ = _ripple(30)
    assert raw.std() > 2.0 * filt.std(), (raw.std(), filt.std())
    spec = np.abs(np.fft.rfft(raw - raw.mean()))
    freqs = np.fft.rfftfreq(len(raw), 1e-3)
    peak = freqs[1 + np.argmax(spec[1:])]
    assert abs(peak - 60.0) < 2.0, peak  # the PWM frequency shakes the sensor (thesis Fig. 5.6)


def test_bigger_syringe_is_slower():
    times = {}
    for ml in (20, 30, 40):
        pl = SP.Plant(5, 5, {"lpf_ml": ml})
        rows = hold(pl, 32768, 2.0, every_us=2000)
        final = pl.fingers[0].s[SP.TH]
        t63 = next(t for t, _, _, th in rows if th[0] >= 0.63 * final)
        times[ml] = t63
    assert times[20] < times[30] < times[40]  # thesis 5.2: 40 ml rises slowly


# ------------------------------------------------------------------------------------------ sensors
def test_internal_force_curve_differs_per_finger_and_is_not_linear():
    pl = SP.Plant(6, 6, {"lpf_ml": 30})
    rows = ramp(pl, top_u16=52428)  # free space, thesis 5.1.3 ramp to 80 %
    fits = []
    for i in range(3):
        th = np.array([r[3][i] for r in rows])
        fm = np.array([fsr_force_n(r[1][3 + i]) for r in rows])
        m = th > 5.0
        th, fm = th[m], fm[m]
        assert fm.max() > 1.0  # the FSR reads force with no contact at all (thesis 3.3)
        # medians in 5-degree bins average the 0.15 N noise out, leaving the curve's shape
        bins = np.arange(5.0, th.max(), 5.0)
        idx = np.digitize(th, bins)
        bx = np.array([np.median(th[idx == k]) for k in np.unique(idx) if (idx == k).sum() >= 3])
        by = np.array([np.median(fm[idx == k]) for k in np.unique(idx) if (idx == k).sum() >= 3])
        lin = np.polyfit(bx, by, 1)
        quad = np.polyfit(bx, by, 4)
        r_lin = np.sqrt(np.mean((np.polyval(lin, bx) - by) ** 2))
        r_4 = np.sqrt(np.mean((np.polyval(quad, bx) - by) ** 2))
        assert r_lin > 0.08 and r_4 < 0.6 * r_lin, (i, r_lin, r_4)  # clearly non-linear in the angle
        fits.append(np.polyval(quad, [40.0, 80.0, 110.0]))
    fits = np.array(fits)
    spread = fits.max(axis=0) - fits.min(axis=0)
    assert spread.max() > 0.3, fits  # the three fingers differ (thesis Fig. 5.9)


def test_fsr_noise_and_flex_map_match_the_thesis():
    pl = SP.Plant(7, 7, {"lpf_ml": 30})
    pl.fingers[0].load_n = 0.1082 * 9.81  # thesis 5.1.3: the 108.2 g battery, finger flat
    rows = hold(pl, 0, 3.0)
    f = np.array([fsr_force_n(c[3]) for _, c, _, _ in rows[100:]])
    g = pl.hand[0]["fsr_gain"]
    assert abs(f.mean() - 1.0614 * g) < 0.25
    assert 0.07 < f.std() < 0.3, f.std()  # thesis: 15.97 g std = 0.157 N
    r0 = bend_ohm(rows[-1][1][0])
    assert abs(r0 - pl.hand[0]["r0_ohm"]) / pl.hand[0]["r0_ohm"] < 0.02


# ------------------------------------------------------------------------------------------ objects
def _contact_run(kind):
    pl = SP.Plant(8, 8, {"lpf_ml": 30, "object": {"kind": kind, "contact_deg": 45.0}})
    rows = ramp(pl, top_u16=45875)  # to 70 %
    i = 1
    th = np.array([r[3][i] for r in rows])
    fc = np.array([r[2][i] for r in rows])
    k0 = int(np.argmax(fc > 0.05))
    return th, fc, k0


def test_rigid_object_stops_the_bending_while_the_force_rises():
    th, fc, k0 = _contact_run("rigid")
    assert k0 > 0
    assert fc[-1] - fc[k0] > 2.0  # force keeps rising (thesis 5.6, spray can)
    assert th[-1] - th[k0] < 3.0  # angle stays almost constant


def test_soft_object_lets_angle_and_force_rise_together():
    th, fc, k0 = _contact_run("soft")
    assert k0 > 0
    assert th[-1] - th[k0] > 15.0  # the woolly hat lets the finger bend on
    assert fc[-1] - fc[k0] > 0.5


class TrueForceHold:
    """A test-side PI on the plant's TRUE contact force (not the firmware): isolates the object model."""

    def __init__(self, pl, targets):
        self.pl, self.t, self.i = pl, targets, [0.0, 0.0, 0.0]

    def run(self, seconds, dt=0.005):
        pl = self.pl
        for _ in range(int(seconds / dt)):
            for k in range(3):
                e = self.t[k] - pl.fingers[k].s[SP.FC]
                self.i[k] += e * dt
                u = 0.28 + 0.05 * e + 0.08 * self.i[k]
                pl.duty[k] = int(min(max(u, 0.0), 0.9) * 65535)
            pl.step_to(pl.t_us + int(dt * 1e6))


def _grasp_trial(kind, targets, seed, lift=True):
    pl = SP.Plant(9, seed, {"lpf_ml": 30, "object": {"kind": kind}})
    c = TrueForceHold(pl, targets)
    c.run(4.0)
    if lift:
        pl.lift(0.3, 1.0)  # thesis 5.8: lift 30 cm ...
        c.run(1.5)
        pl.rotate(90.0, 1.0)  # ... and rotate +-90 deg about x
        c.run(1.5)
        pl.rotate(-90.0, 2.0)
        c.run(2.5)
        pl.rotate(0.0, 1.0)
        c.run(1.5)
    return pl.object_state(), max(f.s[SP.MAXFC] for f in pl.fingers)


def test_cup_squeezed_too_hard_ends_deformed():
    for kind in ("plastic_cup", "paper_cup"):
        st, fmax = _grasp_trial(kind, (2.0, 2.0, 4.0), seed=11, lift=False)
        assert st == "deformed", (kind, st, fmax)  # thesis tables 5.1/5.2: 2/2/4 N crushes both


def test_cup_held_too_gently_drops_during_lift_and_rotation():
    st, _ = _grasp_trial("paper_cup", (0.25, 0.25, 0.5), seed=12)
    assert st == "dropped", st  # thesis table 5.2: 10/10 dropped at 0.25/0.25/0.5 N


def test_thesis_best_forces_hold_the_cups():
    for kind, t in (("plastic_cup", (0.5, 0.5, 1.0)), ("paper_cup", (1.0, 1.0, 2.0))):
        st, fmax = _grasp_trial(kind, t, seed=13)
        assert st == "held", (kind, st, fmax)


def test_egg_never_breaks():
    st, fmax = _grasp_trial("egg", (3.0, 3.0, 6.0), seed=14, lift=False)
    assert fmax > 4.0 and st == "held"


# ------------------------------------------------------------------------------------------ faults
def test_faults_change_the_readings():
    pl = SP.Plant(10, 10, {"lpf_ml": 30})
    base = hold(pl, 30000, 2.0)[-1][1]
    pl.fault("open", channel=0)
    pl.fault("short", channel=4)
    r = hold(pl, 30000, 0.1)[-1][1]
    assert r[0] == 0 and r[4] == 4095 and base[0] > 500 and base[4] < 4095
    pl.fault("stuck_adc", channel=5)
    frozen = r[5]
    hold(pl, 60000, 1.0)
    assert hold(pl, 60000, 0.1)[-1][1][5] == frozen
    pl.fault("clear")
    pl.fault("noise", channel=1, until_us=pl.t_us + 500000, lsb=300)
    noisy = np.array([c[1] for _, c, _, _ in hold(pl, 30000, 0.4)])
    hold(pl, 30000, 0.2)  # the burst is over
    quiet = np.array([c[1] for _, c, _, _ in hold(pl, 30000, 0.4)])
    assert noisy.std() > 5 * max(quiet.std(), 1.0)
    # leak: pressure falls although the valve keeps feeding; stuck-closed: nothing arrives
    p_ok = pl.fingers[2].s[SP.PC]
    pl.fault("leak", finger=3)
    hold(pl, 30000, 2.0)
    assert pl.fingers[2].s[SP.PC] < 0.8 * p_ok
    pl.fault("stuck_closed", finger=1)
    hold(pl, 60000, 2.0)
    assert pl.fingers[0].s[SP.PC] < 1.0
    pl.fault("clear")
    pl.fault("stuck_open", finger=2)
    hold(pl, 0, 3.0)
    assert pl.fingers[1].s[SP.PC] > 60.0  # stuck open: full supply with duty 0


def test_state_snapshot_round_trip():
    pl = SP.Plant(11, 11, {"object": {"kind": "plastic_cup"}})
    hold(pl, 30000, 1.0)
    st = json.loads(json.dumps(pl.state()))
    q = SP.Plant(11, 11, {"object": {"kind": "plastic_cup"}})
    q.restore(st)
    q.duty[:] = pl.duty
    a = hold(pl, 30000, 0.5)[-1]
    b = hold(q, 30000, 0.5)[-1]
    assert a[1] == b[1] and a[2] == b[2]
