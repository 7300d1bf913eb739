# SPDX-License-Identifier: MIT
"""Contact detection (board/softhand_fw/contact.py): the threshold on F_c, measured from the lowest F_c since
the approach began, so an FSR still reading a load it has just shed is not contact. The same script runs on
CPython and on the MicroPython VM (integer inputs from an integer PRNG, so both see the same samples) and
must give the same step numbers, under heap_lock on the VM."""
import json
import subprocess
import sys

import pytest

from vmrun import BOARD, ROOT, SHARED, run_vm

SCRIPT = r"""
import json, sys
from softhand_fw.contact import ContactDetector
try:
    import micropython
    lock, unlock = micropython.heap_lock, micropython.heap_unlock
except (ImportError, AttributeError):
    lock = unlock = lambda: None
TH = 300          # mN
DT = 5            # ms per step (200 Hz)
seed = [12345]
def noise():      # about +-60 mN, integer LCG: identical on both interpreters
    seed[0] = (seed[0] * 1103515245 + 12345) & 0x7FFFFFFF
    return (seed[0] >> 16) % 121 - 60

def first_contact(samples):
    d = ContactDetector()
    n = len(samples)
    k = 0
    hit = -1
    lock()
    try:
        while k < n:                     # (a for loop would allocate its iterator)
            if d.update(samples[k], TH, 1000, DT):
                hit = k
                break
            k += 1
    finally:
        unlock()
    return hit, d.base_mN

out = {}
# 1. rested sensor, then an object: F_c rises 20 mN per step from step 200 -> contact as soon as it is over
#    the threshold for 3 steps (the base is 0: noise takes the minimum below 0 at once)
s = [noise() for _ in range(200)] + [20 * j + noise() // 4 for j in range(1, 60)]
out["rested"] = first_contact(s)
out["rested_first_over"] = next(i for i in range(len(s)) if s[i] > TH)
# 2. an FSR that still reads 450 mN after a full closure, decaying (tau ~3 s): no contact in 8 s of approach
off = [450 * 1000 // (1000 + 2 * j) for j in range(1600)]            # 450 -> ~107 mN, slowly
out["decaying"] = first_contact([o + noise() for o in off])
# 3. the same offset, then an object pushing 20 mN per step on top from step 400: detected once the rise
#    over the lowest reading so far exceeds the threshold
s = [off[j] + noise() for j in range(400)] + [off[400 + j] + 20 * j + noise() // 4 for j in range(60)]
out["offset_then_object"] = first_contact(s)
out["offset_at_400"] = off[400]
print("RESULT " + json.dumps(out))
"""


def _parse(text):
    return json.loads(text.split("RESULT ", 1)[1])


def _cpython():
    env = {"PYTHONPATH": "%s:%s" % (BOARD, SHARED)}
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60, cwd=ROOT,
                       env=dict(__import__("os").environ, **env))
    assert p.returncode == 0, p.stderr
    return _parse(p.stdout)


@pytest.mark.vm
def test_contact_base_on_vm_and_cpython():
    vm = _parse(run_vm(SCRIPT, timeout=60))
    cp = _cpython()
    print("\nVM %s\nCPython %s" % (vm, cp))
    assert vm == cp
    # rested: exactly the thesis threshold rule, 3 consecutive samples above it
    k, base = vm["rested"]
    assert base <= 0 and k == vm["rested_first_over"] + 2, vm     # (a base below 0 is not subtracted)
    # a decaying offset above the threshold is never taken for contact
    assert vm["decaying"][0] == -1 and vm["decaying"][1] > 0, vm
    # an object on top of the offset is found, one threshold above the lowest reading so far
    k, base = vm["offset_then_object"]
    assert k > 400 and base > 0, vm
    rise = (k - 400) * 20
    assert 300 - 60 <= rise - (vm["offset_at_400"] - base) <= 300 + 80, (rise, base, vm)


SCRIPT_BANDS = r"""
import json
from softhand_fw.contact import ContactDetector
from softhand_fw.estimation import FingerModel
try:
    import micropython
    lock, unlock = micropython.heap_lock, micropython.heap_unlock
except (ImportError, AttributeError):
    lock = unlock = lambda: None
m = FingerModel()
m.apply({"bend": {"r0_ohm": 30000, "r90_ohm": 70000}, "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
         "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [0, 0]},
         "threshold_mN": 500,
         "est": {"creep_q16": 0, "hyst_q12": 0, "hyst_tau_ms": 1000, "band_cdeg": [3000, 6000],
                 "band_mN": [200, 400, 600], "cusum_k_mN": 100, "cusum_h_mNs": 5}}, 47000)
seed = [777]
def noise():
    seed[0] = (seed[0] * 1103515245 + 12345) & 0x7FFFFFFF
    return (seed[0] >> 16) % 81 - 40

def run(fc, angle):
    d = ContactDetector()
    m.x.reset(m)
    k = 0
    hit = -1
    lock()
    try:
        while k < len(fc):
            if m.x.bands(d, fc[k], angle[k], m, 1000, 5):
                hit = k
                break
            k += 1
    finally:
        unlock()
    return hit, m.ext[15]          # estx.X_FIRED

out = {"nbands": m.ext[11]}          # estx.X_NBANDS
quiet = [noise() for _ in range(2000)]
out["free"] = run(quiet, [j * 6 for j in range(2000)])              # 0..120 deg, noise only: no contact
for a in (1000, 4500, 9000):                                         # a step to 450 mN in each band
    s = [noise() for _ in range(100)] + [450 + noise() for _ in range(100)]
    out["step%d" % a] = run(s, [a] * 200)
s = [noise() for _ in range(100)] + [180 + noise() // 4 for _ in range(400)]   # 180 mN held in the 600 mN band
out["cusum"] = run(s, [9000] * 500)
print("RESULT " + json.dumps(out))
"""


@pytest.mark.vm
def test_band_thresholds_and_cusum_on_vm_and_cpython():
    """det 1 (issue 14): the angle band picks the threshold; the CUSUM catches a sustained force below it."""
    vm = _parse(run_vm(SCRIPT_BANDS, timeout=60))
    env = {"PYTHONPATH": "%s:%s" % (BOARD, SHARED)}
    p = subprocess.run([sys.executable, "-c", SCRIPT_BANDS], capture_output=True, text=True, timeout=60, cwd=ROOT,
                       env=dict(__import__("os").environ, **env))
    assert p.returncode == 0, p.stderr
    cp = _parse(p.stdout)
    print("\nVM %s\nCPython %s" % (vm, cp))
    assert vm == cp
    assert vm["nbands"] == 3
    assert vm["free"] == [-1, 0], vm
    # 450 mN: above the 200 and 400 mN bands' thresholds at once (3 samples), not the 600 mN band's
    assert vm["step1000"] == [102, 2] and vm["step4500"] == [102, 2], vm
    k, fired = vm["step9000"]
    assert fired == 3 and 101 <= k <= 104, vm         # the CUSUM, not the 600 mN band: (450 - 100) * 5 ms per step
    k, fired = vm["cusum"]
    assert fired == 3 and 100 < k < 200, vm           # 80 mN/step over k: 5000 / (80 * 5) ~ 13 steps
