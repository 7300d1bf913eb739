# SPDX-License-Identifier: MIT
"""Issue 16: the object classifier (board/softhand_fw/classify.py) on CPython and the MicroPython VM.

The same script runs on both: the decision rule over a grid of cues, the per-class targets over force
ceilings, and classify.update fed by stand-in fingers through a contact; the outputs must be identical
line for line, and on the VM update() and targets() run under micropython.heap_lock().
The simulated-hand scenarios (one per object kind) are in tests/system/test_auto_grasp.py.
"""

import subprocess
import sys
from pathlib import Path

import pytest

from vmrun import BOARD, SHARED, run_vm, vm_available

SCRIPT_PATH = Path(__file__).resolve().parent / "vm" / "cases_classify.py"  # the VM script, a real file
SCRIPT = SCRIPT_PATH.read_text()


def _cpython():
    env = {"PYTHONPATH": "%s:%s" % (BOARD, SHARED)}
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.fixture(scope="module")
def cp_out():
    return _cpython().splitlines()


def _lines(out, word):
    return [l.split()[1:] for l in out if l.startswith(word + " ")]


def test_decision_rule_on_the_documented_thresholds(cp_out):
    from softhand_fw import classify as C

    for ang, slope, cls in ([int(x) for x in l] for l in _lines(cp_out, "decide")):
        if ang > C._BIG_CONTACT_CDEG:
            want = C._CLS_RIGID if slope < C._STIFF_BIG_CDEG_PER_N else C._CLS_SOFT
        elif ang < C._EGG_MIN_CDEG:
            want = C._CLS_CRUSHABLE  # cups (the thin paper one first): whatever the slope
        else:
            want = C._CLS_RIGID if slope < C._STIFF_SMALL_CDEG_PER_N else C._CLS_CRUSHABLE
        assert cls == want, (ang, slope, cls)


def test_targets_balanced_within_the_class_guard_and_the_ceiling(cp_out):
    from softhand_fw import classify as C

    rows = [[int(x) for x in l] for l in _lines(cp_out, "targets")]
    assert len(rows) == 75 and len(_lines(cp_out, "targetsn")) == 75
    for cls, ceil, ang, t1, t2, t3 in rows:
        assert t1 + t2 == t3 and t1 == t2, (cls, ceil, ang, t1, t2, t3)
        assert t3 <= C.class_f3(cls, ang) <= max(C.CLASS_F3_MN) and t3 <= ceil * 9 // 10
    by = {(r[0], r[1], r[2]): r[3:] for r in rows}
    assert by[(C._CLS_RIGID, 5000, 5500)] == [2000, 2000, 4000]  # a can
    assert by[(C._CLS_RIGID, 5000, 2600)] == [600, 600, 1200]  # an egg-sized rigid object
    assert by[(C._CLS_SOFT, 5000, 5500)] == [1000, 1000, 2000]
    assert by[(C._CLS_CRUSHABLE, 5000, 2600)] == [400, 400, 800]  # plastic-cup-like
    assert by[(C._CLS_CRUSHABLE, 5000, 2200)] == [900, 900, 1800]  # the thin paper-cup-like wall
    assert by[(C._CLS_UNKNOWN, 5000, 2600)] == [400, 400, 800]  # unknown keeps the probe's (lowest) level
    assert by[(C.CLS_NONE, 5000, 2600)] == [0, 0, 0]
    assert by[(C._CLS_RIGID, 2222, 5500)] == [999, 999, 1998]  # a lower ceiling scales rigid down
    from softhand_shared import protocol

    assert tuple(protocol.PRESETS["auto"]) == C.PROBE_MN  # the approach runs at the probe level


def test_classifier_from_stand_in_fingers(cp_out):
    from softhand_fw import classify as C

    res = {tuple(l[:5]): l for l in _lines(cp_out, "feed")}
    got = {k: int(v[6]) for k, v in res.items()}
    assert got[("5200", "20", "400", "3", "99999")] == C._CLS_RIGID  # can
    assert got[("5200", "1500", "300", "3", "99999")] == C._CLS_SOFT  # hat
    assert got[("2600", "700", "400", "3", "99999")] == C._CLS_CRUSHABLE  # plastic cup
    assert got[("2200", "250", "500", "3", "99999")] == C._CLS_CRUSHABLE  # paper cup, slope like an egg's
    assert got[("2800", "40", "500", "3", "99999")] == C._CLS_RIGID  # egg
    assert got[("2500", "40", "500", "3", "99999")] == C._CLS_CRUSHABLE  # a cup read stiff: not an egg
    assert got[("2300", "700", "100", "3", "99999")] == C._CLS_UNKNOWN  # force never rose: unknown
    assert got[("0", "0", "0", "0", "1500")] == C.CLS_NONE  # empty hand
    assert got[("3000", "50", "400", "0", "99999")] == C.CLS_PENDING  # nothing touched yet
    # decided 400 ms after finger 3's contact; the unknown case waits for _WAIT_MAX_MS
    assert int(res[("5200", "20", "400", "3", "99999")][8]) == 400
    assert int(res[("2300", "700", "100", "3", "99999")][8]) == 1500
    for v in res.values():
        assert int(v[-1]) == C.CLS_PENDING  # reported once
    # one finger touched: the contact angle is that finger's
    assert int(res[("2300", "700", "400", "1", "99999")][13]) == 2300


def test_nominal_bend_rule_never_uses_the_cup_angle_splits(cp_out):
    """A hand with the nominal flex constants: the rule keeps the narrow/wide split and the slope; below
    40 deg the class comes from the slope alone and the target is the probe's (lowest) F3 whatever the class."""
    from softhand_fw import classify as C

    rows = [[int(x) for x in l] for l in _lines(cp_out, "deciden")]
    assert len(rows) == 14 * 11
    for ang, slope, cls in rows:
        if ang > C._BIG_CONTACT_CDEG:
            want = C._CLS_RIGID if slope < C._STIFF_BIG_CDEG_PER_N else C._CLS_SOFT
        else:
            want = C._CLS_RIGID if slope < C._STIFF_SMALL_CDEG_PER_N else C._CLS_CRUSHABLE
        assert cls == want, (ang, slope, cls)
    by = {(r[0], r[1], r[2]): r[3:] for r in ([int(x) for x in l] for l in _lines(cp_out, "targetsn"))}
    for cls in (C._CLS_UNKNOWN, C._CLS_RIGID, C._CLS_SOFT, C._CLS_CRUSHABLE):
        for ang in (2200, 2600):  # wide: the gentlest level, never the paper cup's 1.8 N or the egg's 1.2 N
            assert by[(cls, 5000, ang)] == list(C.PROBE_MN), (cls, ang, by[(cls, 5000, ang)])
    assert by[(C._CLS_RIGID, 5000, 5500)] == [2000, 2000, 4000]  # a can keeps its level
    assert by[(C._CLS_SOFT, 5000, 5500)] == [1000, 1000, 2000]
    assert by[(C.CLS_NONE, 5000, 2600)] == [0, 0, 0]
    assert by[(C._CLS_CRUSHABLE, 100, 2200)] == [45, 45, 90]  # the ceiling still caps it
    res = {tuple(l[:6]): l for l in (l2 for l2 in (x.split() for x in cp_out) if l2[0].startswith("feedn"))}
    got = {k: (int(v[7]), int(v[18])) for k, v in res.items()}
    assert got[("feedn3", "5200", "20", "400", "3", "99999")] == (C._CLS_RIGID, 1)
    assert got[("feedn1", "5200", "1500", "300", "3", "99999")] == (C._CLS_SOFT, 1)
    assert got[("feedn2", "2200", "700", "500", "3", "99999")] == (C._CLS_CRUSHABLE, 1)
    assert got[("feedn2", "2300", "40", "500", "3", "99999")] == (C._CLS_RIGID, 1)
    assert got[("feedn1", "0", "0", "0", "0", "1500")] == (C.CLS_NONE, 1)
    for v in _lines(cp_out, "feed"):  # the captured hands are never flagged
        assert v[16] == "bend" and v[17] == "0", v


def test_bend_nominal_reads_the_real_finger_model():
    """classify's copy of the FingerModel.par indices matches estimation's; set_nominal / apply flip it."""
    from softhand_fw import classify as C, estimation as E
    from softhand_shared import calib

    assert (C._PAR_R0, C._PAR_R90) == (E._P_R0, E._P_R90)

    class Fing:
        def __init__(self, m):
            self.est = type("Est", (), {"model": m})()

    ms = [E.FingerModel() for _ in range(3)]
    fs = [Fing(m) for m in ms]
    assert C.bend_nominal(fs) == 1  # no calibration: nominal
    obj = calib.example_calibration()  # its finger 1 has the nominal 30000 / 70000 map
    for m, fc in zip(ms, obj["fingers"]):
        m.apply(fc, obj["divider_ohm"])
    assert obj["fingers"][0]["bend"] == {"r0_ohm": 30000, "r90_ohm": 70000}
    assert C.bend_nominal(fs) == 1
    ms[0].apply(obj["fingers"][1], obj["divider_ohm"])  # finger 2's captured-looking map
    assert C.bend_nominal(fs) == 0
    for m in ms:
        m.par[C._PAR_R0] = 30100  # a captured map: not nominal
    assert C.bend_nominal(fs) == 0
    ms[1].set_nominal()
    assert C.bend_nominal(fs) == 1


@pytest.mark.vm
@pytest.mark.skipif(not vm_available(), reason="MicroPython VM not installed")
def test_vm_bit_identical_to_cpython_and_allocation_free(cp_out):
    vm = run_vm(SCRIPT, timeout=120).splitlines()
    assert vm == cp_out
