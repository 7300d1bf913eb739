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
    assert len(rows) == 75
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


@pytest.mark.vm
@pytest.mark.skipif(not vm_available(), reason="MicroPython VM not installed")
def test_vm_bit_identical_to_cpython_and_allocation_free(cp_out):
    vm = run_vm(SCRIPT, timeout=120).splitlines()
    assert vm == cp_out
