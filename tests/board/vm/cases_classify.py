# SPDX-License-Identifier: MIT
"""The object classifier cases for tests/board/test_classify.py: run as a script on CPython and on
the MicroPython VM, whose outputs must be identical (the VM runs it under heap_lock where it says so)."""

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
        again = C.update(o, fs, 0)  # reported once: PENDING afterwards
    finally:
        unlock()
    return "feed %d %d %d %d %d -> %d at %d ms slope %d angle %d rise %d again %d" % (
        contact,
        slope_mdeg,
        rise_mN,
        n_touch,
        no_object_at,
        res,
        t,
        o[C.O_SLOPE],
        o[C.O_CONTACT],
        o[C.O_RISE],
        again,
    )


for args in (
    (5200, 20, 400, 3, 99999),
    (5200, 1500, 300, 3, 99999),
    (2600, 700, 400, 3, 99999),
    (2200, 250, 500, 3, 99999),
    (2800, 40, 500, 3, 99999),
    (2500, 40, 500, 3, 99999),
    (2300, 700, 100, 3, 99999),
    (2300, 700, 400, 1, 99999),
    (0, 0, 0, 0, 1500),
    (3000, 50, 400, 0, 99999),
):
    out.append(feed(*args))
print("\n".join(out))
