# SPDX-License-Identifier: MIT
"""Band thresholds and the CUSUM (det 1, issue 14) for tests/board/test_contact.py: run on CPython and
on the MicroPython VM, whose outputs must be identical."""

import json
from softhand_fw.contact import ContactDetector
from softhand_fw.estimation import FingerModel

try:
    import micropython

    lock, unlock = micropython.heap_lock, micropython.heap_unlock
except (ImportError, AttributeError):
    lock = unlock = lambda: None
m = FingerModel()
m.apply(
    {
        "bend": {"r0_ohm": 30000, "r90_ohm": 70000},
        "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
        "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [0, 0]},
        "threshold_mN": 500,
        "est": {
            "creep_q16": 0,
            "hyst_q12": 0,
            "hyst_tau_ms": 1000,
            "band_cdeg": [3000, 6000],
            "band_mN": [200, 400, 600],
            "cusum_k_mN": 100,
            "cusum_h_mNs": 5,
        },
    },
    47000,
)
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
    return hit, m.ext[15]  # estx.X_FIRED


out = {"nbands": m.ext[11]}  # estx.X_NBANDS
quiet = [noise() for _ in range(2000)]
out["free"] = run(quiet, [j * 6 for j in range(2000)])  # 0..120 deg, noise only: no contact
for a in (1000, 4500, 9000):  # a step to 450 mN in each band
    s = [noise() for _ in range(100)] + [450 + noise() for _ in range(100)]
    out["step%d" % a] = run(s, [a] * 200)
s = [noise() for _ in range(100)] + [180 + noise() // 4 for _ in range(400)]  # 180 mN held in the 600 mN band
out["cusum"] = run(s, [9000] * 500)
print("RESULT " + json.dumps(out))
