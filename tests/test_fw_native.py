# SPDX-License-Identifier: MIT
"""The firmware's machine-code kernels (softhand_shared/_native.py) against their pure-Python references, on
the real MicroPython VM (x64 native emitter): identical outputs on every input tried.

- sensing: every count 0..65535 on the bend and the FSR channel for the nominal divider with every bend
  span (test_fw_ranges.py's corners plus a falling bend sensor), every 7th count for the corner dividers,
  and 20,000 random parameter/count sets (some with a pressure sensor);
- estimation: 200 random valid models (degrees 1..10, coefficients up to poly_range_ok's edge, any domain)
  fed 60 random samples each (in and beyond the domain, resets between), every output and filter state.

The firmware deletes the references where the kernels run (their bytecode would only take heap); these tests
set softhand_fw._native.KEEP_REFERENCES first. The references are what CPython and CircuitPython run, and what tests/test_fw_ranges.py instruments
(every intermediate within +-2**30); the kernels do the same operations on the same values, so with
identical results their intermediates stay in that range too, and 32-bit and 64-bit words agree.
"""

import json
import random

import pytest

from softhand_shared import calib, fixedpoint as fp
from vmrun import VM_RNG, run_vm, vm_available

pytestmark = [
    pytest.mark.vm,
    pytest.mark.timeout(300),
    pytest.mark.skipif(not vm_available(), reason="MicroPython VM not installed"),
]


def _sense_params():
    rmin, rmax, span = calib.R_OHM_MIN, calib.R_OHM_MAX, calib.BEND_SPAN_OHM_MIN
    bends = ((rmin, rmin + span), (rmin, rmax), (rmax - span, rmax), (30000, 70000), (70000, 30000))
    gains = (calib.FSR_GAIN_Q8_MIN, 3200, calib.FSR_GAIN_Q8_MAX)
    offsets = (calib.FSR_OFFSET_US_MIN, 0, calib.FSR_OFFSET_US_MAX)
    out = []
    k = 0
    for div in (calib.DIVIDER_OHM_MIN, 47000, calib.DIVIDER_OHM_MAX):
        for r0, r90 in bends:
            out.append([div, r0, r90, gains[k % 3], offsets[(k // 3) % 3]])
            k += 1
    return out


_SENSE_CODE = """
from softhand_fw import _native as _fwn
_fwn.KEEP_REFERENCES = True        # keep the Python references to compare (the firmware drops them)
import json
from array import array
from softhand_fw import sensing
from softhand_shared import _native
print(sensing.IMPL)
class In:
    v = 0
    def read_u16(self):
        return self.v
class M:
    pass
m = M()
def pair(press):
    return (sensing.FingerSensing(In(), In(), In() if press else None, m),
            sensing.FingerSensing(In(), In(), In() if press else None, m))
def feed(a, b, c, f, p):
    for s in (a, b):
        s.bend_in.v = c
        s.force_in.v = f
        if s.press_in is not None:
            s.press_in.v = p
    _native.sense(a)
    sensing.FingerSensing.read_py(b)
    return (a.angle_cdeg, a.fm_mN, a.bend_raw, a.force_raw, a.press_raw, a.press_Pa) == \\
        (b.angle_cdeg, b.fm_mN, b.bend_raw, b.force_raw, b.press_raw, b.press_Pa)
d = json.loads(open(%r).read())
bad = 0
n = 0
tot = 0
a, b = pair(0)
for par in d['full']:
    m.par = array('i', par + [0, 0, 0, 0])
    for c in range(0, 65536, 1 if par[0] == 47000 else 7):
        n += 1
        if not feed(a, b, c, 65535 - c, 0):
            bad += 1
        elif c %% 97 == 0:
            tot += a.angle_cdeg * 7 + a.fm_mN
ap, bp = pair(1)
for par, c, f, p in d['rand']:
    m.par = array('i', par + [0, 0, 0, 0])
    x, y = (ap, bp) if p >= 0 else (a, b)
    n += 1
    if not feed(x, y, c, f, p):
        bad += 1
    tot += x.angle_cdeg * 7 + x.fm_mN + (x.press_Pa if p >= 0 else 0)
print(n, bad, tot)
"""


def test_vm_sensing_kernel_identical(tmp_path):
    from softhand_fw import sensing

    rnd = random.Random(23)
    rand = []
    for _ in range(20000):
        r0 = rnd.randint(calib.R_OHM_MIN, calib.R_OHM_MAX)
        r90 = rnd.randint(calib.R_OHM_MIN, calib.R_OHM_MAX)
        if r90 == r0:
            r90 += 1
        par = [
            rnd.randint(calib.DIVIDER_OHM_MIN, calib.DIVIDER_OHM_MAX),
            r0,
            r90,
            rnd.randint(calib.FSR_GAIN_Q8_MIN, calib.FSR_GAIN_Q8_MAX),
            rnd.randint(calib.FSR_OFFSET_US_MIN, calib.FSR_OFFSET_US_MAX),
        ]
        rand.append(
            [
                par,
                rnd.choice([0, 1, 65534, 65535, rnd.randint(0, 65535)]),
                rnd.randint(0, 65535),
                rnd.choice([-1, rnd.randint(0, 65535)]),
            ]
        )
    full = _sense_params()
    src = tmp_path / "sense.json"
    src.write_text(json.dumps({"full": full, "rand": rand}))
    out = run_vm(_SENSE_CODE % str(src), heapsize="8m", timeout=280).split()
    assert out[0] == "viper"
    n, bad, tot = int(out[1]), int(out[2]), int(out[3])
    assert n == sum(65536 if p[0] == 47000 else 9363 for p in full) + len(rand)
    assert bad == 0, "%d of %d inputs differ" % (bad, n)

    class In:
        v = 0

        def read_u16(self):
            return self.v

    class M:
        pass

    m = M()
    s = sensing.FingerSensing(In(), In(), In(), m)
    want = 0

    def ref(par, c, f, p):
        m.par = par
        s.bend_in.v, s.force_in.v, s.press_in.v = c, f, max(p, 0)
        s.read_py()
        return s.angle_cdeg * 7 + s.fm_mN + (s.press_Pa if p >= 0 else 0)

    for par in full:
        for c in range(0, 65536, 1 if par[0] == 47000 else 7):
            if c % 97 == 0:
                want += ref(par, c, 65535 - c, -1)
    for par, c, f, p in rand:
        want += ref(par, c, f, p)
    assert tot == want  # and the VM's results are CPython's
    from softhand_shared import sensors

    assert sensors.R_MAX_OHM == 1 << 28  # the constants the kernel inlines
    assert sensing._PRESSURE_PMAX_PA == 689476


_EST_CODE = """
from softhand_fw import _native as _fwn
_fwn.KEEP_REFERENCES = True        # keep the Python references to compare (the firmware drops them)
import json
from array import array
from softhand_fw import estimation
from softhand_shared import _native
print(estimation.IMPL)
class M:
    pass
m = M()
a = estimation.Estimator(m)
b = estimation.Estimator(m)
d = json.loads(open(%r).read())
bad = 0
n = 0
for par, coefs, seq in d:
    m.par = array('i', par)
    m.coefs_q6 = array('i', coefs + [0] * (11 - len(coefs)))
    a.st = array('i', [0] * 7)
    b.st = array('i', [0] * 7)
    for ang, fm in seq:
        if ang is None:
            a.reset()
            b.reset()
            continue
        _native.estimate(a, ang, fm)
        estimation.Estimator.update_py(b, ang, fm)
        n += 1
        if (a.angle_cdeg, a.fm_mN, a.fi_mN, a.fc_mN) != (b.angle_cdeg, b.fm_mN, b.fi_mN, b.fc_mN) or a.st != b.st:
            bad += 1
        print(a.angle_cdeg, a.fm_mN, a.fi_mN, a.fc_mN)
print(n, bad)
"""


def test_vm_estimation_kernel_identical(tmp_path):
    from softhand_fw import estimation

    rnd = random.Random(29)
    cases = []
    while len(cases) < 200:
        deg = rnd.randint(1, fp.MAX_DEGREE)
        mag = rnd.choice([1 << 10, 1 << 18, 1 << 24, fp.SMALL_INT_LIMIT // 12])
        q = [rnd.randint(-mag, mag) for _ in range(deg + 1)]
        if not fp.poly_range_ok(q, deg):
            continue
        half = rnd.randint(calib.HALF_CDEG_MIN, calib.HALF_CDEG_MAX)
        center = rnd.randint(calib.CENTER_CDEG_MIN, calib.CENTER_CDEG_MAX)
        valid = 0 if len(cases) % 10 == 0 else 1
        par = [47000, 30000, 70000, 3200, 0, valid, deg, center, half]
        seq = []
        for k in range(60):
            if k in (20, 40):
                seq.append([None, None])
            seq.append(
                [
                    rnd.randint(-18000, 36000)
                    if rnd.random() < 0.3
                    else rnd.randint(center - 2 * half, center + 2 * half) // 1,
                    rnd.choice([0, 100000, rnd.randint(0, 100000), rnd.randint(0, 3000)]),
                ]
            )
        for s in seq:
            if s[0] is not None:
                s[0] = max(-18000, min(36000, s[0]))
        cases.append([par, q, seq])
    src = tmp_path / "est.json"
    src.write_text(json.dumps(cases))
    out = run_vm(_EST_CODE % str(src), heapsize="8m", timeout=280).rstrip("\n").split("\n")
    assert out[0] == "viper"
    n, bad = (int(x) for x in out[-1].split())
    assert n == 200 * 60 and bad == 0, "%d of %d steps differ" % (bad, n)

    class M:
        pass

    m = M()
    e = estimation.Estimator(m)
    want = []
    for par, coefs, seq in cases:
        m.par = par
        m.coefs_q6 = coefs + [0] * (11 - len(coefs))
        e.st = [0] * 7
        for ang, fm in seq:
            if ang is None:
                e.reset()
                continue
            e.update_py(ang, fm)
            want.append("%d %d %d %d" % (e.angle_cdeg, e.fm_mN, e.fi_mN, e.fc_mN))
    assert out[1:-1] == want  # the VM's values are CPython's


_STEP_CODE = r"""
from softhand_fw import _native as _fwn
_fwn.KEEP_REFERENCES = True        # keep the Python references to compare (the firmware drops them)
import fwplant
from softhand_fw import sensing, estimation, diagnostics, limits, telemetry, valve, contact, _native
from softhand_shared import _native as shn
from softhand_fw import pi, finger, hand, controller, led, _native_ctl as nc
NAT = (shn.sense, shn.estimate, _native.diag_check, _native.limits_inputs, _native.tele_fill, _native.screen,
       _native.valve_set, _native.contact_update, nc.pi_update, nc.finger_update, nc.hand_step,
       nc.ctl_step)
REF = (sensing.FingerSensing.read_py, estimation.Estimator.update_py, diagnostics.check_py,
       limits.Limits.check_inputs_py, telemetry.fill_py, diagnostics.screen_py, valve.ValveDriver.set_py,
       contact.ContactDetector.update_py, pi.PI.update_py, finger.Finger.update_py, hand.Hand.step_py,
       controller.Controller.step_py)
CUR = (sensing.FingerSensing.read, estimation.Estimator.update, diagnostics.check, limits.Limits.check_inputs,
       telemetry.fill, diagnostics.screen, valve.ValveDriver.set, contact.ContactDetector.update, pi.PI.update,
       finger.Finger.update, hand.Hand.step, controller.Controller.step)
print(sensing.IMPL, estimation.IMPL, all([a is b for a, b in zip(CUR, NAT)]))

def use(k):
    sensing.FingerSensing.read, estimation.Estimator.update, diagnostics.check, limits.Limits.check_inputs, \
        telemetry.fill, diagnostics.screen, valve.ValveDriver.set, contact.ContactDetector.update, \
        pi.PI.update, finger.Finger.update, hand.Hand.step, controller.Controller.step = k

%(rng)s
def state(r):
    c = r.ctl
    h = c.hand
    out = [list(c.tele), r.duties(), h.state, h.fault_code, h.fault_channel, h.fault_finger, list(h.ev), h.ev_head,
           h.ev_tail, c.t_ms, c.t_rem_us, c.last_us, c.tele_acc, c.tele_due, c.steps,
           c.led.mask if c.led else None]
    for f in h.fingers:
        p = f.pi
        out += [list(f.diag), list(f.est.st), f.limits.rail_ms, f.limits.rail_ch, f.limits.press_n,
                f.limits.ceil_n, f.limits.inflate_ms, f.limits.channel, f.req_u16, f.sense.press_Pa,
                f.sense.angle_cdeg, f.sense.fm_mN, f.state, f.status, f.t_ms, f.ramp_ms, f.at_max_ms, f.hold_ms,
                f.stiffness, f.stiff_slope, f.c_angle, f.c_fc, f.fault_code, f.fault_channel,
                f.sweep_phase, f.cycles, p.i_q10, p.u, p.e, p.ef, p.qn, p.quiet, p.r, p.kp_now, p.ki_now]
        x = getattr(f.est.model, "ext", None)      # v2 calibration: estx's state (creep, hysteresis, bands)
        out.append(list(x) if x is not None else None)
    return out

steps = 0
diff = 0
ledbad = 0
first = None
seen = {}
records = 0
for cal, prof, fuzz, seed, ctl, bl in %(runs)r:
    use(NAT)
    a = fwplant.Rig(cal, prof)
    use(REF)
    b = fwplant.Rig(cal, prof)
    for r in (a, b):          # the PI's parameterisation (0 thesis, 1 two-degree-of-freedom) and start
        assert r.cmd("set ctl %%d" %% ctl).startswith("OK")
        assert r.cmd("set pi_bumpless %%d" %% bl).startswith("OK")
        assert r.cmd("tele 70").startswith("OK")     # the record decimation runs too
    rng = Rng(seed)
    for r in (a, b):
        for f in r.plant.fingers:
            f.obj_cdeg = 3000 + 500 * (seed %% 3)
    plan = ["grasp plastic_cup", "sweep all 1", "grasp 1500 1500 3000", "duty 2 30000", "release"]
    for k in range(%(nsteps)d):
        if k %% 1200 == 0:
            line = plan[(k // 1200 + seed) %% len(plan)]
            for r in (a, b):
                r.cmd("clear")
                r.cmd("release")
            ra = a.cmd(line)
            rb = b.cmd(line)
            if ra != rb:
                diff += 1
        if k %% 1200 == 900:
            ra = a.cmd("target 1000 1000 2000")
            rb = b.cmd("target 1000 1000 2000")
        if fuzz and k %% 7 == 0:
            # glitches: rails, jumps, stuck readings, on any channel, identical in both rigs
            for i in range(3):
                ov = (-1, -1, -1, 0, 65535, 1, 65534, rng.next(65536))
                bo = rng.choice(ov)
                fo = rng.choice(ov)
                po = rng.choice(ov)
                for r in (a, b):
                    pf = r.plant.fingers[i]
                    pf.bend_override = bo
                    pf.force_override = fo
                    pf.press_override = po
        use(NAT)
        a.step()
        na = a.ctl.enc.encode(a.ctl.tele)
        la = bytes(a.ctl.enc.buf[:na])
        use(REF)
        b.step()
        nb = b.ctl.enc.encode_py(b.ctl.tele)
        lb = bytes(b.ctl.enc.buf[:nb])
        records += 1
        steps += 1
        sa = state(a)
        if la != lb or sa != state(b):
            diff += 1
            if first is None:
                first = (cal, prof, seed, k, la, lb)
        if a.ctl.led and a.ctl.led.mask != led.pattern_for(a.ctl.hand):
            ledbad += 1       # the step updates the LED only at a new slot or event: it must still be current
        for f in a.ctl.hand.fingers:
            seen[f.state] = 1
        seen[100 + a.ctl.hand.fault_code] = 1
        f0 = a.ctl.hand.fingers[0]
        if f0.est.model.x is not None:     # a v2 calibration's estx in use, with est 1 (300 + est, det)
            seen[300 + f0.params.est] = 1
            seen[310 + f0.params.det] = 1
print(steps, diff, records, sorted(seen))
print(first)
print("ledbad", ledbad)
"""


def test_vm_whole_step_native_identical_to_reference(tmp_path):
    """Two controllers on fake plants side by side on the VM, one with every kernel (sensing, estimation,
    diagnostics, limits, their screen, contact, valve, telemetry fill and encoder), one with every
    pure-Python reference: after each step
    the telemetry record (and its encoded line), the duties, the diagnostic and filter state and the limit
    counters are identical. Grasps, target changes, sweeps, manual duty and release on both board profiles
    (pico with pressure sensors), with a v1 and a v2 calibration (estx: est 1, its FSR correction and angle
    bands) and without one, with and without glitch fuzzing (rails,
    jumps, stuck inputs: the faults fire). After every step the LED shows pattern_for(hand) (the step updates it only
    at a new 100 ms slot or a new event)."""
    import fwplant
    from softhand_shared import calib

    from test_fw_heap import v2_calibration

    lib = fwplant.compile_mpy(tmp_path / "lib")
    cal = tmp_path / "calib.json"
    cal.write_text(calib.dumps(fwplant.test_calibration()))
    cal2 = tmp_path / "calib2.json"  # version 2 (issue 14): estx, est 1 (the default) and its angle bands
    cal2.write_text(calib.dumps(v2_calibration(fwplant.test_calibration())))
    runs = [
        [str(cal), "esp32s3", 0, 1, 1, 0],
        [str(cal), "pico", 0, 2, 0, 0],
        [str(cal), "pico", 1, 3, 1, 1],
        [str(cal), "esp32s3", 1, 4, 0, 1],
        [str(tmp_path / "missing.json"), "pico", 1, 5, 1, 0],
        [str(cal), "esp32s3", 0, 6, 0, 0],
        [str(cal2), "esp32s3", 0, 7, 1, 1],
        [str(cal2), "pico", 1, 8, 0, 0],
    ]
    out = (
        run_vm(_STEP_CODE % {"runs": runs, "nsteps": 3600, "rng": VM_RNG}, path=[lib], heapsize="2m", timeout=280)
        .rstrip("\n")
        .split("\n")
    )
    assert out[0] == "viper viper True"
    steps, diff, records, seen = out[1].split(" ", 3)
    print(out[1:])
    assert int(steps) == len(runs) * 3600 and int(records) == int(steps)
    assert int(diff) == 0, out[2]
    seen = eval(seen)
    assert {1, 2, 4, 5, 6} <= set(seen)  # approach, force, fault, sweep and manual were run
    assert len([s for s in seen if 100 < s < 200]) >= 2  # and at least two different faults latched
    assert {301, 311} <= set(seen)  # the v2 runs had estx with est 1 and det 1 (the defaults) active
    assert out[3] == "ledbad 0"  # the LED, updated only when it can change, is current


def test_kernel_constants_match_the_stages():
    """The kernels inline the stage constants (viper needs compile-time ints): the same values."""
    import ast
    from pathlib import Path
    from softhand_shared import protocol as pr

    root = Path(__file__).resolve().parents[1] / "board" / "softhand_fw"

    def consts(name):
        out = {}
        for node in ast.parse((root / name).read_text()).body:
            if (
                isinstance(node, ast.Assign)
                and isinstance(node.value, ast.Call)
                and getattr(node.value.func, "id", "") == "const"
                and isinstance(node.targets[0], ast.Name)
            ):
                out[node.targets[0].id] = eval(compile(ast.Expression(node.value.args[0]), "c", "eval"), {})
        return out

    k = consts("_native.py")
    for mod in ("diagnostics.py", "limits.py", "valve.py", "contact.py"):
        for name, v in consts(mod).items():
            if name in k:
                assert k[name] == v, (mod, name)
    assert k["_HI"] == 65535 - k["_RAIL_MARGIN"]
    from softhand_fw import config

    assert k["_VALVE_MIN_DUTY_U16"] == config.VALVE_MIN_DUTY_U16
    for name in ("APPROACH", "FORCE", "SWEEP", "MANUAL"):
        assert k["_" + name] == getattr(pr, "STATE_" + name)
    for name in (
        "INFLATION_TIME",
        "FORCE_CEILING",
        "PRESSURE",
        "ADC_RAIL",
        "LEAK",
        "STUCK_VALVE",
        "SENSOR_STUCK",
        "NOISE",
        "CALIB",
    ):
        assert k["_FAULT_" + name] == getattr(pr, "FAULT_" + name)
    assert len([n for n in k if n in consts("diagnostics.py")]) > 30
    kc = consts("_native_ctl.py")
    for mod in ("pi.py", "finger.py", "controller.py", "_native.py", "led.py"):
        for name, v in consts(mod).items():
            if name in kc:
                assert kc[name] == v, (mod, name)
    assert len([n for n in kc if n in consts("pi.py") or n in consts("finger.py")]) >= 12
    for name in ("IDLE", "APPROACH", "FORCE", "RELEASE", "FAULT", "SWEEP", "MANUAL"):
        assert kc["_" + name] == getattr(pr, "STATE_" + name)
    for name in ("CONTACT", "HOLDING", "NO_OBJECT", "LOST"):
        assert kc["_STATUS_" + name] == getattr(pr, "STATUS_" + name)
    assert kc["_FAULT_MAX_DUTY"] == pr.FAULT_MAX_DUTY
    assert kc["_HOLD_TOL_MN"] == config.HOLD_TOL_MN and kc["_CONTROL_PERIOD_US"] == config.CONTROL_PERIOD_US
    assert kc["_LED_SLOT_MS"] == consts("led.py")["_LED_SLOT_MS"] == consts("controller.py")["_LED_SLOT_MS"]
    from softhand_fw import hand, button

    assert (kc["_EV_STATE"], kc["_EV_SWEEP"], kc["_EV_STIFF"]) == (hand.EV_STATE, hand.EV_SWEEP, hand.EV_STIFF)
    assert (kc["_EV_SHORT"], kc["_EV_LONG"]) == (button.EV_SHORT, button.EV_LONG)


def _armv6m_immediate_ok(v):
    """True when MicroPython's Thumb emitter loads ``v`` without a literal word on ARMv6-M (py/asmthumb.c
    asm_thumb_mov_reg_i32_optimised): 0..255, an 8-bit value shifted, or 16 bits, each possibly negated.
    The literal-word path reads the wrong word from frozen code that is only 2-byte aligned."""
    v &= 0xFFFFFFFF
    if v < 256:
        return True
    if v & 0x80000000 and (v + v) & 0xFFFFFFFF:
        v = (-v) & 0xFFFFFFFF
    clz = 32 - v.bit_length()
    ctz = (v & -v).bit_length() - 1 if v else 0
    return clz + ctz >= 24 or v <= 0xFFFF


def test_viper_literals_load_on_armv6m():
    """Every integer literal (and constant-folded literal expression) in a viper function of either _native
    module is one the ARMv6-M emitter loads without a literal pool; found on the qemu Cortex-M0 build, where
    a frozen tele_encode read 0x3FFFFFFF as -8191."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    bad = []
    n = 0
    for path in (
        root / "shared/softhand_shared/_native.py",
        root / "board/softhand_fw/_native.py",
        root / "board/softhand_fw/_native_ctl.py",
        root / "board/softhand_fw/_native_est.py",
    ):
        tree = ast.parse(path.read_text())
        consts = {}
        for node in tree.body:
            if (
                isinstance(node, ast.Assign)
                and isinstance(node.value, ast.Call)
                and getattr(node.value.func, "id", "") == "const"
            ):
                consts[node.targets[0].id] = ast.literal_eval(node.value.args[0])
        for fn in tree.body:
            if not (
                isinstance(fn, ast.FunctionDef)
                and any(isinstance(d, ast.Attribute) and d.attr == "viper" for d in fn.decorator_list)
            ):
                continue
            for node in ast.walk(fn):
                v = None
                if isinstance(node, ast.Constant) and type(node.value) is int:
                    v = node.value
                elif isinstance(node, ast.Name) and node.id in consts:
                    v = consts[node.id]
                elif isinstance(node, (ast.BinOp, ast.UnaryOp)):
                    try:  # a literal expression the compiler folds (names of const() values included)
                        v = eval(compile(ast.Expression(node), "x", "eval"), {}, dict(consts))
                    except Exception:
                        v = None
                if type(v) is int:
                    n += 1
                    if not _armv6m_immediate_ok(v):
                        bad.append("%s:%d %s = %d" % (path.name, node.lineno, ast.unparse(node), v))
    assert n > 100
    assert not bad, bad
    assert not _armv6m_immediate_ok(0x3FFFFFFF) and not _armv6m_immediate_ok(100000)  # the checker bites
    assert _armv6m_immediate_ok(1 << 28) and _armv6m_immediate_ok(65535) and _armv6m_immediate_ok(-1)


def test_viper_no_long_jumps_on_armv6m(tmp_path):
    """No viper function of the _native modules needs a jump beyond 2 KB on ARMv6-M: MicroPython's Thumb
    emitter (py/asmthumb.c asm_thumb_b_label) then loads the offset with ``ldr r1, [pc, #0]; add pc, r1``
    from a word it aligns as if the code were 4-byte aligned, and frozen code is 2-byte aligned: a jump to
    garbage (found as a HardFault of a frozen 4 KB finger_update on the qemu Cortex-M0 build). The kernels
    are split into functions small enough; this compiles them for armv6m and looks for that sequence."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cross = str(Path(sys.executable).with_name("mpy-cross"))
    seq = b"\x00\x49\x8f\x44"  # ldr r1, [pc, #0]; add pc, r1 (little-endian halfwords)
    found = {}
    for path in (
        root / "shared/softhand_shared/_native.py",
        root / "board/softhand_fw/_native.py",
        root / "board/softhand_fw/_native_ctl.py",
    ):
        out = tmp_path / (path.parent.name + ".mpy")
        subprocess.run([cross, "-march=armv6m", "-o", str(out), str(path)], check=True, timeout=60)
        found[path.name + ":" + path.parent.name] = out.read_bytes().count(seq)
    assert list(found.values()) == [0, 0, 0], found
    # the check bites: one long forward jump
    big = tmp_path / "big.py"
    big.write_text(
        "import micropython\n@micropython.viper\ndef f(x: int) -> int:\n    if x:\n"
        + "".join("        x = (x * %d) ^ (x >> 3)\n" % (k + 3) for k in range(300))
        + "    return x\n"
    )
    subprocess.run([cross, "-march=armv6m", "-o", str(tmp_path / "big.mpy"), str(big)], check=True, timeout=60)
    assert (tmp_path / "big.mpy").read_bytes().count(seq) >= 1
