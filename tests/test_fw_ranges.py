# SPDX-License-Identifier: MIT
"""Every intermediate of the control step stays within +-2**30 (a 32-bit port's small ints).

The VM here has 63-bit small ints, so an overflow would pass unnoticed there. Instead the step's modules
are recompiled on CPython with EVERY arithmetic result (binary and unary operators, augmented
assignments) wrapped in a range check (AST instrumentation), and then driven with:

- every ADC count 0..65535 through the sensing math, for the corner and nominal values of every
  calibration parameter calib.validate() accepts (divider, r0/r90 span, FSR gain, offset);
- the estimation with calibrations at validate()'s limits (largest coefficients poly_range_ok allows,
  domain extremes) over every angle the sensing can produce;
- whole-hand closed-loop grasps and a random-count fuzz of the complete step (sensing, estimation,
  contact, the three force controllers (ctl 0, 1 and 2) with the largest settable gains, valve, limits, finger/hand state machines, button, LED,
  telemetry fill), any count on any channel at any time.

A value outside [-2**30, 2**30) anywhere fails the test with its module and line.
"""

import ast
import random
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 1 << 30

# Modules whose code runs inside Controller.step(), in import order.
STEP_MODULES = [
    ("softhand_shared.fixedpoint", ROOT / "shared/softhand_shared/fixedpoint.py"),
    ("softhand_shared.sensors", ROOT / "shared/softhand_shared/sensors.py"),
    ("softhand_shared.fsrmodel", ROOT / "shared/softhand_shared/fsrmodel.py"),
    ("softhand_fw.config", ROOT / "board/softhand_fw/config.py"),
    ("softhand_fw.estimation", ROOT / "board/softhand_fw/estimation.py"),
    ("softhand_fw.estx", ROOT / "board/softhand_fw/estx.py"),
    ("softhand_fw.estx_load", ROOT / "board/softhand_fw/estx_load.py"),
    ("softhand_fw.sensing", ROOT / "board/softhand_fw/sensing.py"),
    ("softhand_fw.contact", ROOT / "board/softhand_fw/contact.py"),
    ("softhand_fw.diagnostics", ROOT / "board/softhand_fw/diagnostics.py"),
    ("softhand_fw.pi", ROOT / "board/softhand_fw/pi.py"),
    ("softhand_fw.pi_ff", ROOT / "board/softhand_fw/pi_ff.py"),  # loaded by `set ctl 2` (issue 15)
    ("softhand_fw.valve", ROOT / "board/softhand_fw/valve.py"),
    ("softhand_fw.limits", ROOT / "board/softhand_fw/limits.py"),
    ("softhand_fw.finger", ROOT / "board/softhand_fw/finger.py"),
    ("softhand_fw.hand", ROOT / "board/softhand_fw/hand.py"),
    ("softhand_fw.button", ROOT / "board/softhand_fw/button.py"),
    ("softhand_fw.led", ROOT / "board/softhand_fw/led.py"),
    ("softhand_fw.telemetry", ROOT / "board/softhand_fw/telemetry.py"),
    ("softhand_fw.mux", ROOT / "board/softhand_fw/mux.py"),
    ("softhand_fw.app", ROOT / "board/softhand_fw/app.py"),
]


class Violations:
    def __init__(self):
        self.items = []
        self.checks = 0
        self.max_abs = 0
        self.paused = 0
        self.max_where = ""

    def check(self, v, where):
        if self.paused:
            return v
        self.checks += 1
        if type(v) is int:
            a = -v if v < 0 else v
            if a > self.max_abs:
                self.max_abs = a
                self.max_where = where
            if v >= LIMIT or v < -LIMIT:
                if len(self.items) < 20:
                    self.items.append((where, v))
        return v


class _Instrument(ast.NodeTransformer):
    def __init__(self, modname):
        self.mod = modname

    def _wrap(self, node, expr):
        call = ast.Call(
            func=ast.Name(id="__chk__", ctx=ast.Load()),
            args=[expr, ast.Constant("%s:%d" % (self.mod, node.lineno))],
            keywords=[],
        )
        return ast.copy_location(call, node)

    def visit_BinOp(self, node):
        self.generic_visit(node)
        return self._wrap(node, node)

    def visit_UnaryOp(self, node):
        self.generic_visit(node)
        if isinstance(node.op, (ast.USub, ast.Invert)):
            return self._wrap(node, node)
        return node

    def visit_AugAssign(self, node):
        self.generic_visit(node)
        load = ast.parse(ast.unparse(node.target), mode="eval").body
        value = ast.BinOp(left=load, op=node.op, right=node.value)
        ast.copy_location(value, node)
        ast.fix_missing_locations(value)
        new = ast.Assign(targets=[node.target], value=self._wrap(node, value))
        return ast.fix_missing_locations(ast.copy_location(new, node))


@pytest.fixture
def instrumented():
    """Install instrumented copies of the step modules in sys.modules; restore everything afterwards."""
    v = Violations()
    saved = {k: m for k, m in sys.modules.items() if k.startswith(("softhand_fw", "softhand_shared"))}
    import softhand_fw
    import softhand_shared

    pkg_attrs = {p: dict(vars(p)) for p in (softhand_fw, softhand_shared)}
    try:
        for name, path in STEP_MODULES:
            tree = _Instrument(name.split(".")[-1]).visit(ast.parse(path.read_text(), str(path)))
            ast.fix_missing_locations(tree)
            mod = types.ModuleType(name)
            mod.__file__ = str(path)
            mod.__package__ = name.rsplit(".", 1)[0]
            mod.__dict__["__chk__"] = v.check
            sys.modules[name] = mod
            setattr(sys.modules[mod.__package__], name.rsplit(".", 1)[1], mod)
            exec(compile(tree, str(path), "exec"), mod.__dict__)
        # Module-level constants (evaluated once at import, e.g. a 1 << 30 limit used only in comparisons)
        # are not step intermediates: count from here on.
        v.import_items = v.items
        v.items = []
        v.max_abs = 0
        yield v
    finally:
        for k in [k for k in sys.modules if k.startswith(("softhand_fw", "softhand_shared"))]:
            del sys.modules[k]
        sys.modules.update(saved)
        for p, attrs in pkg_attrs.items():
            for k in [k for k in vars(p) if k not in attrs]:
                delattr(p, k)
            for k, val in attrs.items():
                setattr(p, k, val)


def _assert_clean(v):
    assert v.checks > 0
    assert not v.items, "values outside +-2**30: %s" % v.items
    print(
        "checked %d intermediates, largest |value| %d (%.3f of 2**30) at %s"
        % (v.checks, v.max_abs, v.max_abs / LIMIT, v.max_where)
    )


def test_instrumentation_catches_an_overflow(instrumented):
    """The checker itself: a product that leaves the range is reported (so a clean run means something)."""
    s = sys.modules["softhand_shared.sensors"]
    s.mul_div(1 << 20, 1 << 15, 1)  # q * k = 2**35 is refused by mul_div's own guard -> no violation
    assert not instrumented.items
    instrumented.check((1 << 30) * 2, "probe")
    assert instrumented.items


def test_sensing_every_count_every_calibration_corner(instrumented):
    from softhand_shared import calib

    s = sys.modules["softhand_shared.sensors"]
    dividers = (calib.DIVIDER_OHM_MIN, 47000, calib.DIVIDER_OHM_MAX)
    rmin, rmax, span = calib.R_OHM_MIN, calib.R_OHM_MAX, calib.BEND_SPAN_OHM_MIN
    bends = ((rmin, rmin + span), (rmin, rmax), (rmax - span, rmax), (30000, 70000))
    gains = (calib.FSR_GAIN_Q8_MIN, 3200, calib.FSR_GAIN_Q8_MAX)
    offsets = (calib.FSR_OFFSET_US_MIN, 0, calib.FSR_OFFSET_US_MAX)
    for div in dividers:
        rs = set()
        gs = set()
        for c in range(65536):
            r = s.resistance_ohm(c, div)
            assert 0 <= r <= s.R_MAX_OHM
            rs.add(r)
            gs.add(s.conductance_nS(c, div))
            s.pressure_Pa(c, 689476)
        for r0, r90 in bends:
            for r in rs:
                a = s.angle_cdeg(r, r0, r90)
                assert s.ANGLE_MIN_CDEG <= a <= s.ANGLE_MAX_CDEG
        for g in gains:
            for off in offsets:
                for gn in gs:
                    f = s.force_from_nS(gn, g, off)
                    assert 0 <= f <= s.FORCE_MAX_MN
    _assert_clean(instrumented)


def _extreme_calibrations():
    """Calibrations validate() accepts, at its limits: largest coefficients, both signs, both domain ends."""
    from softhand_shared import calib, fixedpoint

    out = []
    for degree in (1, 4, 10):
        # largest equal |c| that still passes poly_range_ok
        c = fixedpoint.COEF_LIMIT
        while not fixedpoint.poly_range_ok([c] * (degree + 1), degree):
            c = c * 15 // 16
        for signs in (1, -1, "alt"):
            coefs = [c if (signs == 1 or (signs == "alt" and k % 2 == 0)) else -c for k in range(degree + 1)]
            for center, half in (
                (calib.CENTER_CDEG_MIN, calib.HALF_CDEG_MIN),
                (calib.CENTER_CDEG_MAX, calib.HALF_CDEG_MAX),
                (6000, 7000),
            ):
                out.append((coefs, degree, center, half))
    return out


def test_estimation_every_angle_extreme_models(instrumented):
    from softhand_shared import calib

    est = sys.modules["softhand_fw.estimation"]
    s = sys.modules["softhand_shared.sensors"]
    instrumented.paused = 1  # validate()'s own bound computation is host-side code (it may use big ints)
    cals = _extreme_calibrations()
    assert all(calib.validate(_calib_with(cf, d, c, h)) is None for cf, d, c, h in cals)
    instrumented.paused = 0
    angles = list(range(s.ANGLE_MIN_CDEG, s.ANGLE_MAX_CDEG + 1, 11)) + [s.ANGLE_MIN_CDEG, s.ANGLE_MAX_CDEG]
    for coefs, degree, center, half in cals:
        m = est.FingerModel()
        instrumented.paused = 1
        fc = _calib_with(coefs, degree, center, half)["fingers"][0]
        instrumented.paused = 0
        m.apply(fc, 47000)
        e = est.Estimator(m)
        for a in angles:
            for fm in (0, s.FORCE_MAX_MN):
                e.update(a, fm)  # jumps between extremes exercise the filters' full range
                assert -200000 <= e.fc_mN <= 200000
    _assert_clean(instrumented)


def test_fsr_correction_and_band_detector_at_the_v2_limits(instrumented):
    """Issue 14: the "est" block at calib.validate()'s corners (creep, hysteresis, tau, bands, CUSUM), F_m
    jumping between 0 and 100 N, step lengths 1..50 ms, a load time near the clock's cap: within range."""
    from softhand_shared import calib

    est = sys.modules["softhand_fw.estimation"]
    con = sys.modules["softhand_fw.contact"]
    s = sys.modules["softhand_shared.sensors"]
    corners = []
    for creep in (0, calib.CREEP_Q16_MAX):
        for hyst in (0, calib.HYST_Q12_MAX):
            for tau in (calib.HYST_TAU_MS_MIN, calib.HYST_TAU_MS_MAX):
                corners.append(
                    {
                        "creep_q16": creep,
                        "hyst_q12": hyst,
                        "hyst_tau_ms": tau,
                        "band_cdeg": [s.ANGLE_MIN_CDEG + 1, 0, s.ANGLE_MAX_CDEG - 1],
                        "band_mN": [calib.THRESHOLD_MN_MIN, calib.THRESHOLD_MN_MAX, 300, 50],
                        "cusum_k_mN": calib.CUSUM_K_MN_MAX if tau > 1000 else 0,
                        "cusum_h_mNs": calib.CUSUM_H_MNS_MAX if hyst else 1,
                        # est 2's free-angle table at its corners: the widest step, the largest jumps
                        "free_step_Pa": calib.FREE_STEP_PA_MAX if hyst else calib.FREE_STEP_PA_MIN,
                        "free_cdeg": [calib.FREE_CDEG_MIN + k * calib.FREE_DIFF_CDEG_MAX for k in range(5)]
                        + [calib.FREE_CDEG_MIN + (3 + k % 2) * calib.FREE_DIFF_CDEG_MAX for k in range(3)],
                    }
                )
    for ec in corners:
        instrumented.paused = 1
        cal = _calib_with(*_extreme_calibrations()[0])
        body = {k: v for k, v in cal.items() if k != "checksum"}
        for f in body["fingers"]:
            f["est"] = dict(ec)
        body["version"] = 2
        cal = calib.seal(body)
        assert calib.validate(cal) is None, calib.validate(cal)
        fc = cal["fingers"][0]
        instrumented.paused = 0
        m = est.FingerModel()
        m.apply(fc, 47000)
        assert m.x is not None
        m.x.select(m, 2)
        e = est.Estimator(m)
        d = con.ContactDetector()
        fsm = sys.modules["softhand_shared.fsrmodel"]
        xa = 61  # estx._X_A (estx_load.X_A)
        pmax = 689476
        for i in range(400):
            fm = (0, s.FORCE_MAX_MN, 150, 250)[i % 4] if i < 200 else s.FORCE_MAX_MN
            a = (s.ANGLE_MIN_CDEG, s.ANGLE_MAX_CDEG, 0)[i % 3]
            if i == 300:
                m.ext[fsm.TLOAD] = (1 << 29) - 60
            e.update(a, fm)
            status = (1, 2, 3, 3)[(i // 7) % 4]  # approach, touch, hold: est 2's learning and fusion
            press = (-pmax, 0, 3000, 2 * pmax)[(i // 3) % 4]  # sensors.pressure_Pa's clamp at both ends
            m.x.correct(e, (1, 5, 50)[i % 3], status, press)
            if status == 3 and m.ext[xa] <= 0:
                m.ext[xa] = 2560  # estx._FUSE_A_MAX: the largest stiffness it accepts
            assert -200000 <= e.fc_mN <= 200000
            m.x.bands(d, e.fc_mN, e.angle_cdeg, m, 1000, (1, 5, 50)[i % 3])
            if d.contact:
                d.reset()
    _assert_clean(instrumented)


def _calib_with(coefs, degree, center, half):
    from softhand_shared import calib

    c = calib.example_calibration()
    body = {k: v for k, v in c.items() if k != "checksum"}
    for f in body["fingers"]:
        f["internal"] = {"degree": degree, "center_cdeg": center, "half_cdeg": half, "coef_q6": list(coefs)}
    return calib.seal(body)


def _rig(v, tmp_path, calib_obj, profile="pico"):
    # Building the controller loads and validates the calibration: boot-time host-side checks, not the step.
    sys.path.insert(0, str(ROOT / "tests"))
    import fwplant
    from softhand_shared import calib

    v.paused = 1
    p = tmp_path / "calib.json"
    p.write_text(calib.dumps(calib_obj))
    r = fwplant.Rig(str(p), profile)
    assert r.ctl.hand.calib_ok, r.ctl.hand.calib_reason
    v.paused = 0
    return r


# (ctl, settings): the thesis PI and PI2 at the largest settable gains and the shortest integral time,
# with the setpoint weight and the hold gains at both ends of their ranges
# and ctl 2 (issue 15: feedforward) at the largest plant slope, pulse and gains, the shortest time constants;
# the last item is the controller switched to while holding
CTL_EXTREMES = [
    (0, ("kp 20000", "ki 10000"), 1),
    (1, ("kp2 20000", "ti_ms 20", "sp_pct 0", "hold_pct 1"), 0),
    (1, ("kp2 20000", "ti_ms 20", "sp_pct 100", "hold_pct 100"), 2),
    (2, ("kp2 20000", "ti_ms 20", "hold_pct 1", "ff_h 20000", "ff_tau 5", "ff_kick 400"), 0),
    (2, ("kp2 20000", "ti_ms 20", "hold_pct 100", "ff_h 1", "ff_tau 2000", "ff_kick 0"), 1),
]


@pytest.mark.parametrize("ctl,settings,switch", CTL_EXTREMES)
def test_closed_loop_grasps_stay_in_range(instrumented, tmp_path, ctl, settings, switch):
    import fwplant

    r = _rig(instrumented, tmp_path, fwplant.test_calibration())
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    assert r.cmd("set ceiling 20000").startswith("OK")
    assert r.cmd("set ctl %d" % ctl).startswith("OK")
    for kv in settings:
        assert r.cmd("set " + kv).startswith("OK"), kv
    assert r.cmd("grasp 4000 4000 4900").startswith("OK")
    r.run_ms(8000)
    assert r.cmd("target 100 100 200").startswith("OK")
    r.run_ms(3000)
    assert r.cmd("set ctl %d" % switch).startswith("OK")  # controller switch while holding
    r.run_ms(500)
    assert r.cmd("target 19999 19999 19999").startswith("OK")  # error far beyond the output's reach
    r.run_ms(1500)
    r.cmd("release")
    r.run_ms(1500)
    for f in r.plant.fingers:
        f.obj_cdeg = -1
    r.cmd("grasp plastic_cup")
    r.run_ms(11000)
    r.cmd("sweep all 1")
    r.run_ms(12000)
    _assert_clean(instrumented)


def test_random_counts_fuzz_whole_step(instrumented, tmp_path):
    """Any count on any channel, any time, with extreme calibrations and gains: still within range."""
    rng = random.Random(20190601)
    instrumented.paused = 1
    cals = _extreme_calibrations()[::3]
    for coefs, degree, center, half in cals:
        instrumented.paused = 1
        cal = _calib_with(coefs, degree, center, half)
        r = _rig(instrumented, tmp_path, cal, rng.choice(["pico", "esp32s3"]))
        r.cmd("set kp %d" % rng.choice([0, 6554, 20000]))
        r.cmd("set ki %d" % rng.choice([0, 983, 10000]))
        r.cmd("set ctl %d" % rng.choice([0, 1, 2]))
        r.cmd("set kp2 %d" % rng.choice([0, 6554, 20000]))
        r.cmd("set ti_ms %d" % rng.choice([20, 67, 10000]))
        r.cmd("set sp_pct %d" % rng.choice([0, 50, 100]))
        r.cmd("set hold_pct %d" % rng.choice([1, 10, 100]))
        r.cmd("set ceiling 50000")
        r.cmd("set max_duty 65535")
        r.cmd("set max_closure 65535")
        r.cmd("set max_inflate_ms 600000")
        r.cmd("set max_pressure 500000")
        r.cmd("grasp 1000 20000 30000")
        for k in range(1500):
            for f in r.plant.fingers:
                f.bend_override = rng.choice([-1, rng.randrange(65536), 0, 65535, 1, 65534])
                f.force_override = rng.choice([-1, rng.randrange(65536), 0, 65535, 65534])
                f.press_override = rng.choice([-1, rng.randrange(65536), 0, 65535])
            r.plant.button_level = rng.choice([0, 1, 1, 1])
            r.step()
            if k % 300 == 0:
                r.cmd("clear")
                r.cmd(rng.choice(["grasp 1000 20000 30000", "sweep all 2", "duty 2 65535", "release"]))
    _assert_clean(instrumented)
