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
for nom in (0, 1):
    for ang in (0, 1500, 2364, 2365, 2399, 2400, 2500, 2549, 2550, 3999, 4000, 4001, 5500, 9000):
        for slope in (0, 50, 299, 300, 301, 399, 400, 401, 600, 1500, 100000):
            out.append("decide%s %d %d %d" % ("n" if nom else "", ang, slope, C.decide(ang, slope, nom)))

tg = array("i", [0, 0, 0])
for nom in (0, 1):
    for cls in range(5):
        for ceil in (100, 1000, 2222, 5000, 50000):
            for ang in (2200, 2600, 5500):
                C.targets(cls, ceil, tg, ang, nom)
                out.append("targets%s %d %d %d %d %d %d" % ("n" if nom else "", cls, ceil, ang, tg[0], tg[1], tg[2]))


class Model:
    def __init__(self, r0, r90):
        # estimation.FingerModel.par: divider, r0, r90, ... (only r0/r90 are read by classify)
        self.par = array("i", [47000, r0, r90, 3200, 0, 1, 1, 0, 9000])


class Est:
    def __init__(self, r0, r90):
        self.fc_mN = 0
        self.angle_cdeg = 0
        self.model = Model(r0, r90)


class F:
    def __init__(self, r0=31234, r90=68765):  # a captured bend map (not the nominal 30000 / 70000)
        self.state = 1
        self.t_ms = 0
        self.est = Est(r0, r90)
        self.c_fc = 0
        self.c_angle = 0


def feed(contact, slope_mdeg, rise_mN, n_touch, no_object_at, nominal_finger=0):
    # stand-in fingers: contact at ``contact`` cdeg with F_c 500 mN; then finger 3's F_c rises by
    # rise_mN over 400 ms and its angle by slope_mdeg (cdeg per N) * rise; finger ``nominal_finger``
    # (1..3, 0 none) has the nominal (never captured) bend map
    fs = tuple(F(30000, 70000) if i + 1 == nominal_finger else F() for i in range(3))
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
    return "feed%s %d %d %d %d %d -> %d at %d ms slope %d angle %d rise %d bend %d again %d" % (
        "n%d" % nominal_finger if nominal_finger else "",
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
        o[C.O_BEND],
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
# a hand whose bend map was never captured (one finger is enough): the same cues
for args in (
    (5200, 20, 400, 3, 99999, 3),  # can: still rigid, full rigid level
    (5200, 1500, 300, 3, 99999, 1),  # hat: still soft
    (2200, 700, 500, 3, 99999, 2),  # a cup read at 22 deg (the paper cup's angle): crushable, probe level
    (2300, 40, 500, 3, 99999, 2),  # a stiff wide object below the egg's angle: rigid by slope, probe level
    (0, 0, 0, 0, 1500, 1),  # empty hand: none, flagged too
):
    out.append(feed(*args))
for line in out:
    print(line)
