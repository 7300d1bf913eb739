# SPDX-License-Identifier: MIT
"""Issue 16: the object classifier (board/softhand_fw/classify.py) on CPython and the MicroPython VM.

The same script runs on both: the decision rule over a grid of cues, the per-class targets over force
ceilings, and classify.update fed by stand-in fingers through a contact; the outputs must be identical
line for line, and on the VM update() and targets() run under micropython.heap_lock().
The simulated-hand scenarios (one per object kind) are in test_sim_auto_grasp.py.
"""
import subprocess
import sys

import pytest

from vmrun import BOARD, SHARED, run_vm, vm_available

SCRIPT = r"""
from array import array
from softhand_fw import classify as C

try:
    import micropython
    lock, unlock = micropython.heap_lock, micropython.heap_unlock
except ImportError:
    lock = unlock = lambda: None

out = []
for ang in (0, 1500, 2399, 2400, 2500, 2549, 2550, 3999, 4000, 4001, 5500, 9000):
    for slope in (0, 50, 299, 300, 301, 399, 400, 401, 600, 1500, 100000):
        out.append("decide %d %d %d" % (ang, slope, C.decide(ang, slope)))

tg = array("i", [0, 0, 0])
for cls in range(5):
    for ceil in (100, 1000, 2222, 5000, 50000):
        for ang in (2200, 2600, 5500):
            C.targets(cls, ceil, tg, ang)
            out.append("targets %d %d %d %d %d %d" % (cls, ceil, ang, tg[0], tg[1], tg[2]))


class Est:
    def __init__(self):
        self.fc_mN = 0
        self.angle_cdeg = 0


class F:
    def __init__(self):
        self.state = 1
        self.t_ms = 0
        self.est = Est()
        self.c_fc = 0
        self.c_angle = 0


def feed(contact, slope_mdeg, rise_mN, n_touch, no_object_at):
    # stand-in fingers: contact at ``contact`` cdeg with F_c 500 mN; then finger 3's F_c rises by
    # rise_mN over 400 ms and its angle by slope_mdeg (cdeg per N) * rise
    fs = (F(), F(), F())
    for i in range(n_touch):
        f = fs[2 - i]
        f.state = 2
        f.c_angle = contact + 37 * i
        f.c_fc = 500
        f.est.angle_cdeg = f.c_angle
        f.est.fc_mN = 500
    o = C.new()
    res = C.CLS_PENDING
    t = 0
    lock()
    try:
        while t < 3000 and res == C.CLS_PENDING:
            t += 5
            for f in fs:
                if f.state == 2:
                    f.t_ms += 5
            f3 = fs[2]
            if f3.state == 2 and f3.t_ms <= 400:
                f3.est.fc_mN = 500 + rise_mN * f3.t_ms // 400
                f3.est.angle_cdeg = f3.c_angle + slope_mdeg * (f3.est.fc_mN - 500) // 1000
            res = C.update(o, fs, t >= no_object_at)
        again = C.update(o, fs, 0)          # reported once: PENDING afterwards
    finally:
        unlock()
    return "feed %d %d %d %d %d -> %d at %d ms slope %d angle %d rise %d again %d" % (
        contact, slope_mdeg, rise_mN, n_touch, no_object_at, res, t, o[C.O_SLOPE], o[C.O_CONTACT], o[C.O_RISE], again)

for args in ((5200, 20, 400, 3, 99999), (5200, 1500, 300, 3, 99999), (2600, 700, 400, 3, 99999),
             (2200, 250, 500, 3, 99999), (2800, 40, 500, 3, 99999), (2500, 40, 500, 3, 99999),
             (2300, 700, 100, 3, 99999),
             (2300, 700, 400, 1, 99999), (0, 0, 0, 0, 1500), (3000, 50, 400, 0, 99999)):
    out.append(feed(*args))
print("\n".join(out))
"""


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
            want = C._CLS_CRUSHABLE               # cups (the thin paper one first): whatever the slope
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
    assert by[(C._CLS_RIGID, 5000, 5500)] == [2000, 2000, 4000]      # a can
    assert by[(C._CLS_RIGID, 5000, 2600)] == [600, 600, 1200]        # an egg-sized rigid object
    assert by[(C._CLS_SOFT, 5000, 5500)] == [1000, 1000, 2000]
    assert by[(C._CLS_CRUSHABLE, 5000, 2600)] == [400, 400, 800]     # plastic-cup-like
    assert by[(C._CLS_CRUSHABLE, 5000, 2200)] == [900, 900, 1800]    # the thin paper-cup-like wall
    assert by[(C._CLS_UNKNOWN, 5000, 2600)] == [400, 400, 800]       # unknown keeps the probe's (lowest) level
    assert by[(C.CLS_NONE, 5000, 2600)] == [0, 0, 0]
    assert by[(C._CLS_RIGID, 2222, 5500)] == [999, 999, 1998]       # a lower ceiling scales rigid down
    from softhand_shared import protocol
    assert tuple(protocol.PRESETS["auto"]) == C.PROBE_MN            # the approach runs at the probe level


def test_classifier_from_stand_in_fingers(cp_out):
    from softhand_fw import classify as C
    res = {tuple(l[:5]): l for l in _lines(cp_out, "feed")}
    got = {k: int(v[6]) for k, v in res.items()}
    assert got[("5200", "20", "400", "3", "99999")] == C._CLS_RIGID            # can
    assert got[("5200", "1500", "300", "3", "99999")] == C._CLS_SOFT           # hat
    assert got[("2600", "700", "400", "3", "99999")] == C._CLS_CRUSHABLE       # plastic cup
    assert got[("2200", "250", "500", "3", "99999")] == C._CLS_CRUSHABLE       # paper cup, slope like an egg's
    assert got[("2800", "40", "500", "3", "99999")] == C._CLS_RIGID            # egg
    assert got[("2500", "40", "500", "3", "99999")] == C._CLS_CRUSHABLE        # a cup read stiff: not an egg
    assert got[("2300", "700", "100", "3", "99999")] == C._CLS_UNKNOWN         # force never rose: unknown
    assert got[("0", "0", "0", "0", "1500")] == C.CLS_NONE                    # empty hand
    assert got[("3000", "50", "400", "0", "99999")] == C.CLS_PENDING          # nothing touched yet
    # decided 400 ms after finger 3's contact; the unknown case waits for _WAIT_MAX_MS
    assert int(res[("5200", "20", "400", "3", "99999")][8]) == 400
    assert int(res[("2300", "700", "100", "3", "99999")][8]) == 1500
    for v in res.values():
        assert int(v[-1]) == C.CLS_PENDING                                    # reported once
    # one finger touched: the contact angle is that finger's
    assert int(res[("2300", "700", "400", "1", "99999")][13]) == 2300


@pytest.mark.vm
@pytest.mark.skipif(not vm_available(), reason="MicroPython VM not installed")
def test_vm_bit_identical_to_cpython_and_allocation_free(cp_out):
    vm = run_vm(SCRIPT, timeout=120).splitlines()
    assert vm == cp_out
