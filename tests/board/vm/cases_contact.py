# SPDX-License-Identifier: MIT
"""The contact detection cases for tests/board/test_contact.py: run as a script on CPython and on
the MicroPython VM, whose outputs must be identical (the VM runs it under heap_lock where it says so)."""

import json
from softhand_fw.contact import ContactDetector

try:
    import micropython

    lock, unlock = micropython.heap_lock, micropython.heap_unlock
except (ImportError, AttributeError):
    lock = unlock = lambda: None
TH = 300  # mN
DT = 5  # ms per step (200 Hz)
seed = [12345]


def noise():  # about +-60 mN, integer LCG: identical on both interpreters
    seed[0] = (seed[0] * 1103515245 + 12345) & 0x7FFFFFFF
    return (seed[0] >> 16) % 121 - 60


def first_contact(samples):
    d = ContactDetector()
    n = len(samples)
    k = 0
    hit = -1
    lock()
    try:
        while k < n:  # (a for loop would allocate its iterator)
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
off = [450 * 1000 // (1000 + 2 * j) for j in range(1600)]  # 450 -> ~107 mN, slowly
out["decaying"] = first_contact([o + noise() for o in off])
# 3. the same offset, then an object pushing 20 mN per step on top from step 400: detected once the rise
#    over the lowest reading so far exceeds the threshold
s = [off[j] + noise() for j in range(400)] + [off[400 + j] + 20 * j + noise() // 4 for j in range(60)]
out["offset_then_object"] = first_contact(s)
out["offset_at_400"] = off[400]
print("RESULT " + json.dumps(out))
