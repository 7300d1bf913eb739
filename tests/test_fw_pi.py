# SPDX-License-Identifier: MIT
"""The force controller (pi.PI: ctl 0 = thesis parameterisation, ctl 1 = two-degree-of-freedom PI) on the real MicroPython VM and on CPython.

One script runs on both and prints its figures as JSON; the two outputs must be identical (integer code:
bit for bit). It drives the controllers directly against a small integer plant (duty -> force: the valve's
dead zone, a first-order lag and two steps of dead time, about the gain of the simulated hand on a rigid
can: 0.35 mN per duty_u16) and then the whole firmware through tests/fwplant.py with the `ctl` param:

- ctl 0 reproduces the thesis PI as implemented before (eq. 3.15, Q18 integral step) bit for bit;
- step response: PI2 settles a 0 -> 3 N step within +-100 mN, the thesis PI (Ki per second) does not in
  the same time;
- anti-windup: an unreachable target saturates the output; once the target is reachable again the
  output leaves saturation at once (the integrator did not wind up);
- bumpless: reset_bumpless() starts at the duty reached, a gain change (`set`) while holding and the
  quiet-hold switch move the output by no more than one integral step;
- quiet hold: with 150 mN of measurement noise the duty moves less in the quiet phase (hold_pct 10) than
  with full gains (hold_pct 100);
- firmware: `set ctl` is range-checked and listed by `params`; a grasp of a rigid object settles with ctl 1;
  switching ctl while holding does not jump the duty.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vmrun import run_vm

pytestmark = [pytest.mark.vm]

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import json
from softhand_fw import pi, config
R = {}

class Plant:
    # duty_u16 -> force mN: dead zone below 26000 (valve threshold + the finger's travel to contact),
    # 0.35 mN per duty_u16 above, first-order lag of 8 steps (40 ms), 2 steps of dead time; noise: an LCG
    def __init__(self, noise_mN=0):
        self.y = 0
        self.d = [0, 0]
        self.noise = noise_mN
        self.s = 12345
    def step(self, u):
        self.d.append(u)
        u = self.d.pop(0)
        t = (u - 26000) * 35 // 100 if u > 26000 else 0
        self.y += (t - self.y) // 8
    def meas(self):
        if not self.noise:
            return self.y
        self.s = (self.s * 1103515245 + 12345) & 0x7fffffff
        return self.y + (self.s >> 8) %% (2 * self.noise + 1) - self.noise

def run(c, plant, target, n, trace=None):
    for k in range(n):
        u = c.update(target, plant.meas())
        plant.step(u)
        if trace is not None:
            trace.append((u, plant.y))
    return c.u

def pi2(hold=config.HOLD2_PCT):
    c = pi.PI()
    c.set_2dof(config.KP2_U16_PER_N, config.TI2_MS, config.SP2_PCT, hold)
    return c

class Thesis:
    # oracle: thesis eq. 3.15 as the firmware implemented it before ctl existed (Q18 integral step,
    # I in [0, u_max], conditional integration); ctl 0 must reproduce it bit for bit
    def __init__(self, kp, ki, u_max):
        self.kp = kp; self.u_max = u_max; self.i = 0
        self.ks = ki * 5000 * 4096 // 15625000
    def reset(self, u0):
        self.i = u0 << 10
    def update(self, r, y):
        e = max(-50000, min(50000, r - y))
        p = (self.kp * e) // 1000
        u = p + (self.i >> 10)
        if not ((u >= self.u_max and e > 0) or (u <= 0 and e < 0)):
            self.i = max(0, min(self.u_max << 10, self.i + ((e * self.ks) >> 8)))
            u = p + (self.i >> 10)
        return max(0, min(self.u_max, u))

def settle_steps(tr, target, band):
    last = -1
    for k in range(len(tr)):
        if abs(tr[k][1] - target) > band:
            last = k
    return last + 1

# ---- step response from the duty reached at contact (30000), 0 -> 3000 mN, 3 s ----
for name, c in (("pi0", pi.PI()), ("pi2", pi2())):
    p = Plant()
    run(c, p, 0, 0)
    c.reset_bumpless(30000, 3000, 0) if name == "pi2" else c.reset(30000)
    tr = []
    run(c, p, 3000, 600, tr)
    R[name + "_settle_steps"] = settle_steps(tr, 3000, 100)
    R[name + "_max_mN"] = max(t[1] for t in tr)
    R[name + "_final_mN"] = p.y
    # then 3000 -> 2000 mN
    tr = []
    run(c, p, 2000, 600, tr)
    R[name + "_down_settle_steps"] = settle_steps(tr, 2000, 100)
    R[name + "_down_min_mN"] = min(t[1] for t in tr)

# ---- anti-windup: unreachable target for 2 s, then a reachable one ----
c = pi2()
p = Plant()
c.reset_bumpless(30000, 19000, 0)
run(c, p, 19000, 400)
R["aw_u"] = c.u
R["aw_i"] = c.i_q10 >> 10
R["aw_p"] = (c.kp_now * c._ep(p.y)) // 1000
R["aw_step"] = (abs(19000 - p.y) * c.ki_now) >> 12
tr = []
run(c, p, 2000, 400, tr)
R["aw_leave_sat_steps"] = next(k for k in range(len(tr)) if tr[k][0] < c.u_max)
R["aw_settle_steps"] = settle_steps(tr, 2000, 100)

# ---- bumpless: start, gain change while holding, quiet switch ----
c = pi2()
p = Plant()
run(c, p, 0, 0)
c.reset_bumpless(31000, 3000, 800)
R["bl_first_u"] = c.update(3000, 800)
R["bl_first_step"] = (2200 * c.ki_step) >> 12
run(c, p, 3000, 400)
u0 = c.update(3000, p.y)
c.set_2dof(13107, 120, 30, 50)
u1 = c.update(3000, p.y)
R["bl_gain_change_du"] = u1 - u0
R["bl_ki_step"] = (abs(3000 - p.y) * c.ki_now) >> 12
c = pi2()
p = Plant(150)
c.reset_bumpless(30000, 3000, 0)
jumps = []
prev = c.u
q = 0
q600 = 1
du_quiet = 0
du_full = 0
for k in range(1200):
    u = c.update(3000, p.meas())
    p.step(u)
    if c.quiet != q:
        jumps.append(u - prev)
        q = c.quiet
    if k > 600:
        du_quiet += abs(u - prev)
        q600 = q600 and c.quiet
    prev = u
R["quiet_switches"] = len(jumps)
R["quiet_switch_jumps"] = jumps
R["quiet_final"] = c.quiet
R["quiet_du"] = du_quiet
R["quiet_after_600"] = q600
c = pi2(100)
p = Plant(150)
c.reset_bumpless(30000, 3000, 0)
prev = c.u
for k in range(1200):
    u = c.update(3000, p.meas())
    p.step(u)
    if k > 600:
        du_full += abs(u - prev)
    prev = u
R["full_du"] = du_full

# ---- ctl 0 is the thesis PI of before, bit for bit (noisy plant, random targets, two gain sets) ----
mism = 0
n = 0
for kp, ki in ((6554, 983), (20000, 10000), (13107, 1966)):
    c = pi.PI()
    c.set_thesis(kp, ki)
    o = Thesis(kp, ki, c.u_max)
    p = Plant(150)
    c.reset(30000)
    o.reset(30000)
    s = 99
    for k in range(3000):
        if k %% 300 == 0:
            s = (s * 1103515245 + 12345) & 0x7fffffff
            r = s %% 20000
        y = p.meas()
        u = c.update(r, y)
        if u != o.update(r, y):
            mism += 1
        p.step(u)
        n += 1
R["thesis_mismatch"] = mism
R["thesis_steps"] = n

# ---- the firmware: the ctl param and a grasp of a rigid object (tests/fwplant.py) ----
import fwplant
rig = fwplant.Rig(%(cal)r)
R["set_ctl_3"] = rig.cmd("set ctl 3").strip()
R["set_ti_19"] = rig.cmd("set ti_ms 19").strip()
R["params"] = rig.cmd("params").strip()
for f in rig.plant.fingers:
    f.obj_cdeg = 3000
assert rig.cmd("set ctl 1").startswith("OK")
assert rig.cmd("grasp 3000 3000 3000").startswith("OK")
T = [0]
first = [-1, -1, -1]
last_out = [0, 0, 0]
dmax = [0]
prev = [0, 0, 0]
def watch(r):
    T[0] += 5
    for i in range(3):
        ff = r.ctl.hand.fingers[i]
        if ff.state == 2:
            if first[i] < 0:
                first[i] = T[0]
            if abs(r.plant.fingers[i].fc_mN - 3000) > 150:
                last_out[i] = T[0]
rig.watch = watch
rig.run_ms(8000)
R["fw_settle_ms"] = [last_out[i] - first[i] for i in range(3)]
R["fw_force_mN"] = [f.fc_mN for f in rig.plant.fingers]
def watch2(r):
    for i in range(3):
        u = r.ctl.hand.fingers[i].req_u16
        if abs(u - prev[i]) > dmax[0]:
            dmax[0] = abs(u - prev[i])
        prev[i] = u
def switch_to_ctl0():
    # the largest duty step per finger and step over 200 ms of steady hold, then over the switch to ctl 0
    rig.watch = None
    rig.run_ms(5)
    prev[:] = [f.req_u16 for f in rig.ctl.hand.fingers]
    dmax[0] = 0
    rig.watch = watch2
    rig.run_ms(200)
    steady = dmax[0]
    dmax[0] = 0
    assert rig.cmd("set ctl 0").startswith("OK")
    rig.run_ms(10)
    return dmax[0], steady
R["fw_switch_du"], R["fw_steady_du"] = switch_to_ctl0()
R["fw_ctl_after"] = rig.ctl.params.ctl
# ---- ctl 2 (feedforward + PI trim): the same grasp, then a switch to ctl 0 while holding ----
rig.watch = None
assert rig.cmd("release").startswith("OK")
rig.run_ms(1500)
assert rig.cmd("set ctl 2").startswith("OK")
assert rig.cmd("grasp 3000 3000 3000").startswith("OK")
T[0] = 0
first[:] = [-1, -1, -1]
last_out[:] = [0, 0, 0]
rig.watch = watch
rig.run_ms(8000)
R["ff_settle_ms"] = [last_out[i] - first[i] for i in range(3)]
R["ff_h"] = [f.pi.ff[4] for f in rig.ctl.hand.fingers]      # pi._FF_H: the identified slope
R["ff_h_nom"] = [f.pi.ff[5] for f in rig.ctl.hand.fingers]  # pi._FF_HNOM
R["ff_switch_du"], R["ff_steady_du"] = switch_to_ctl0()
print(json.dumps(R))
"""


def _cal(tmp_path):
    import fwplant
    from softhand_shared import calib

    p = tmp_path / "calib.json"
    p.write_text(calib.dumps(fwplant.test_calibration()))
    return str(p)


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    d = tmp_path_factory.mktemp("pi")
    code = SCRIPT % {"cal": _cal(d)}
    vm = run_vm(code, path=[ROOT / "tests"], heapsize="1m", timeout=300)
    env = {"PYTHONPATH": ":".join(str(ROOT / x) for x in ("tests", "board", "shared"))}
    cp = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env, cwd=str(ROOT)
    )
    assert cp.returncode == 0, cp.stderr
    r_vm = json.loads(vm.strip().splitlines()[-1])
    r_cp = json.loads(cp.stdout.strip().splitlines()[-1])
    print("VM figures:", r_vm)
    return r_vm, r_cp


def test_vm_and_cpython_identical(figures):
    r_vm, r_cp = dict(figures[0]), dict(figures[1])
    # the params reply is a dict: its key order may differ between the two
    assert json.loads(r_vm.pop("params").split(" ", 2)[2]) == json.loads(r_cp.pop("params").split(" ", 2)[2])
    assert r_vm == r_cp


def test_ctl0_is_the_thesis_pi_bit_for_bit(figures):
    r = figures[0]
    assert r["thesis_steps"] == 9000 and r["thesis_mismatch"] == 0, r


def test_pi2_step_settles_and_thesis_pi_does_not(figures):
    r = figures[0]
    # 0 -> 3 N within +-100 mN in <= 0.75 s (150 steps), overshoot <= 100 mN; the thesis PI is not there in 3 s
    assert r["pi2_settle_steps"] <= 150, r
    assert r["pi2_max_mN"] <= 3100, r
    assert abs(r["pi2_final_mN"] - 3000) <= 30, r
    assert r["pi2_down_settle_steps"] <= 150 and r["pi2_down_min_mN"] >= 1900, r
    assert r["pi0_settle_steps"] > 400, r
    assert r["pi2_settle_steps"] * 4 < r["pi0_settle_steps"], r


def test_pi2_anti_windup(figures):
    r = figures[0]
    assert r["aw_u"] == 58982  # saturated at max closure
    # the integrator stopped where P + I reached the ceiling (within one step): it did not run away behind it
    assert r["aw_i"] + r["aw_p"] <= 58982 + r["aw_step"] + 1, r
    assert r["aw_leave_sat_steps"] <= 4  # leaves saturation as soon as the force passes the target
    assert r["aw_settle_steps"] <= 150, r


def test_pi2_bumpless(figures):
    r = figures[0]
    assert r["bl_first_u"] - 31000 == r["bl_first_step"]  # no P kick: the duty reached + one integral step
    assert abs(r["bl_gain_change_du"]) <= r["bl_ki_step"] + 60, r
    assert r["quiet_switches"] >= 1 and r["quiet_final"] == 1
    # a quiet switch moves the output by about one noisy P-term difference, never by a full P kick
    assert all(abs(j) <= 1500 for j in r["quiet_switch_jumps"]), r


def test_pi2_quiet_hold_moves_the_valve_less(figures):
    r = figures[0]
    assert r["quiet_after_600"] == 1 and r["quiet_du"] * 3 < r["full_du"], r


def test_firmware_ctl_param(figures):
    r = figures[0]
    assert r["set_ctl_3"].startswith("ERR") and r["set_ti_19"].startswith("ERR")
    assert r["params"].startswith("OK params {"), r["params"]
    params = json.loads(r["params"].split(" ", 2)[2])
    for k in ("ctl", "kp2", "ti_ms", "sp_pct", "hold_pct", "ff_h", "ff_tau", "ff_kick"):
        assert k in params, params
    assert params["ctl"][1:] == [0, 2]
    # a rigid object on the test plant: every finger within +-150 mN of 3 N within 1 s of contact
    assert all(0 <= s <= 1000 for s in r["fw_settle_ms"]), r
    # switching to ctl 0 while holding: the duty moves no more than in a steady step
    assert r["fw_switch_du"] <= r["fw_steady_du"] + 200, r
    assert r["fw_ctl_after"] == 0


def test_ctl2_feedforward_grasp_settles_and_switches_bumpless(figures):
    r = figures[0]
    # ctl 2 on the test plant: every finger within +-150 mN of 3 N within 1 s of contact, its plant slope
    # re-identified from the nominal one, and a switch to ctl 0 while holding moves the duty no more than a
    # steady step does
    assert all(0 <= s <= 1000 for s in r["ff_settle_ms"]), r
    assert all(h != n for h, n in zip(r["ff_h"], r["ff_h_nom"])), r
    assert r["ff_switch_du"] <= r["ff_steady_du"] + 200, r
