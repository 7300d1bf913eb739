# SPDX-License-Identifier: MIT
"""_native_est.py (issue 14): the viper kernels against their references (fsrmodel.fsr_correct,
estx.correct_py, estx.bands_py), bit-identical over many random inputs. On the VM the kernels are machine code; on CPython
(no viper) the module must refuse to import, and estx runs the reference."""

import sys

try:
    from softhand_fw import _native

    _native.KEEP_REFERENCES = True  # before estx is imported: keep its references to compare with
except ImportError:
    pass
from softhand_fw import estx, estx_load as L
from softhand_shared import fsrmodel

VIPER = sys.implementation.name == "micropython"


class _Rng:
    """A fixed LCG (the same sequence on CPython and MicroPython, no random module needed)."""

    def __init__(self, seed):
        self.s = seed

    def below(self, n):
        self.s = (self.s * 1103515245 + 12345) & 0x7FFFFFFF
        return (self.s >> 4) % n


def _kernels():
    from softhand_fw import _native_est

    return _native_est


def check_viper_only_where_the_port_has_it():
    if VIPER:
        assert estx.IMPL == "viper" and estx.correct is _kernels().correct and estx.bands is _kernels().bands
    else:
        try:
            _kernels()
            raise AssertionError("_native_est imported without viper")
        except ImportError:
            pass
        assert estx.IMPL == "python" and estx.correct is estx.correct_py and estx.bands is estx.bands_py


def check_log2_identical():
    if not VIPER:
        return
    k = _kernels()
    r = _Rng(7)
    xs = [1, 2, 4095, 4096, 4097, 8191, 8192, 1000, 1001, (1 << 30) - 1, (1 << 29) + 1000]
    xs += [1 + r.below((1 << 30) - 1) for _ in range(2000)] + [1 + r.below(70000) for _ in range(2000)]
    for x in xs:
        assert k.log2_q12(x) == fsrmodel.log2_q12(x), x


def _coefs(r, a):
    a[0] = (0, 9830, r.below(9831))[r.below(3)]  # creep_q16: calib.py's range, its ends included
    a[1] = (0, 2048, r.below(2049))[r.below(3)]  # hyst_q12
    a[2] = (100, 60000, 100 + r.below(59901))[r.below(3)]  # hyst_tau_ms


def _fm(r, fm):
    # loads held, ramped and dropped: F_m 0..100000 mN (fsrmodel's range), now and then a step
    c = r.below(20)
    if c == 0:
        return r.below(100001)
    if c == 1:
        return 0
    fm += r.below(801) - 400
    return 0 if fm < 0 else (100000 if fm > 100000 else fm)


def check_fsr_correct_identical():
    if not VIPER:
        return
    from array import array

    k = _kernels()
    r = _Rng(12345)
    n = 0
    for trial in range(60):
        a = array("i", [0] * fsrmodel.N)
        b = array("i", [0] * fsrmodel.N)
        _coefs(r, a)
        for i in range(3):
            b[i] = a[i]
        fm = r.below(100001)
        for step in range(400):
            fm = _fm(r, fm)
            dt = (1, 5, 50, 1 + r.below(50))[r.below(4)]
            if r.below(300) == 0:
                a[fsrmodel.PRIMED] = 0
                b[fsrmodel.PRIMED] = 0
            want = fsrmodel.fsr_correct(a, fm, dt)
            got = k.fsr_correct(b, fm, dt)
            assert got == want and list(a) == list(b), (trial, step, fm, dt, got, want, list(a), list(b))
            n += 1
    # long loads: the creep clock to its cap (2**29 ms) in big steps
    a = array("i", [9830, 2048, 60000, 0, 0, 0, 0, 0, 0])
    b = array("i", a)
    for step in range(3000):
        fm = 100000 if step < 2900 else r.below(3000)
        if step % 100 == 50:
            a[fsrmodel.TLOAD] = b[fsrmodel.TLOAD] = (1 << 29) - 30 * (step // 100)
        assert k.fsr_correct(b, fm, 50) == fsrmodel.fsr_correct(a, fm, 50) and list(a) == list(b), step
        n += 1
    assert n == 27000


class _M:
    pass


class _E:
    pass


def check_correct_identical():
    if not VIPER:
        return
    from array import array

    k = _kernels()
    r = _Rng(99)
    learnt = [0, 0]
    for trial in range(60):
        es = []
        for _ in range(2):
            m = _M()
            m.ext = array("i", [0] * L.X_N)
            e = _E()
            e.model = m
            es.append(e)
        _coefs(r, es[0].model.ext)
        sel = r.below(3)  # est 0..2; est 2 with a free-angle table most of the time
        nk = 2 + r.below(7)
        step_pa = (1000, 20000, 1000 + r.below(19001))[r.below(3)]
        fa = [r.below(2000) - 1000]
        for i in range(1, nk):
            fa.append(min(36000, max(-1000, fa[-1] + r.below(18001) - 9000)))
        table = r.below(4) != 0
        for e in es:
            x = e.model.ext
            for i in range(3):
                x[i] = es[0].model.ext[i]
            x[L.X_SEL] = sel
            if table:
                x[L.X_FSTEP] = step_pa
                x[L.X_FN] = nk
                for i in range(nk):
                    x[L.X_FREE + i] = fa[i]

        fm = r.below(20001)
        status = 1
        left = 1 + r.below(60)
        ang = r.below(12000)
        press = r.below(30000)
        for step in range(300):
            fi = r.below(20001) - 10000
            dt = 1 + r.below(50)
            left -= 1
            if left <= 0 or r.below(100) == 0:  # approach -> touch -> hold (-> lost / idle), in random spans
                status = {1: 2, 2: 3, 3: (3, 5, 0, 1)[r.below(4)], 5: 1, 0: 1}[status]
                left = 5 + r.below(100)
            if r.below(300) == 0:
                for e in es:
                    estx.reset(e.model)
            if status == 2:  # in contact: the angle stops, the pressure and the force rise
                press += r.below(600)
                fm += r.below(300)
            else:
                ang += r.below(201) - 100
                press += r.below(2001) - 1000
                fm = _fm(r, fm)
            if r.below(60) == 0:
                press = r.below(2 * 689476) - 100000  # sensors.pressure_Pa's range, and below 0
            fm = 0 if fm < 0 else (100000 if fm > 100000 else fm)
            for e in es:
                e.fm_mN = fm
                e.fi_mN = fi
                e.angle_cdeg = ang
                e.fc_mN = -1
            estx.correct_py(es[0], dt, status, press)
            k.correct(es[1], dt, status, press)
            assert es[0].fc_mN == es[1].fc_mN, (trial, step)
            assert list(es[0].model.ext) == list(es[1].model.ext), (trial, step)
            learnt[0 if es[0].model.ext[L.X_A] <= 0 else 1] += 1
    assert learnt[1] > 40, learnt  # the fusion ran with a learnt stiffness


def check_constants_match_the_references():
    # the kernel's inlined layout numbers are fsrmodel's and estx's (both private there: read the source)
    import re

    def consts(path):
        out = {}
        for ln in open(path):
            mt = re.match(r"(\w+) = const\((\d+)\)", ln)
            if mt:
                out[mt.group(1)] = int(mt.group(2))
        return out

    root = __file__.rsplit("/tests/", 1)[0]
    k = consts(root + "/board/softhand_fw/_native_est.py")
    f = consts(root + "/shared/softhand_shared/fsrmodel.py")
    x = consts(root + "/board/softhand_fw/estx.py")
    for n, v in k.items():
        if n.startswith("_FC_"):
            ref = f.get(n, f.get(n[4:]))
            assert ref == v, (n, v, ref)
        elif n.startswith("_X_") or n.startswith("_ST_") or n.startswith("_FUSE_") or n == "_HOLD_SHIFT":
            assert x[n] == v, (n, v, x.get(n))
        else:
            assert f[n] == v, (n, v, f.get(n))
    assert len(k) == 41


def _det_state(d):
    return (d.base_mN, d.above, d.contact, d.low_ms, d.lost)


def check_bands_identical():
    if not VIPER:
        return
    from array import array
    from softhand_fw.contact import ContactDetector

    k = _kernels()
    r = _Rng(2024)
    fired = [0, 0, 0, 0]
    for trial in range(120):
        ms = []
        for _ in range(2):
            m = _M()
            m.ext = array("i", [0] * L.X_N)
            ms.append(m)
        nb = 1 + r.below(8)
        edge = r.below(3000)
        for i in range(nb):
            th = 100 + r.below(900)
            for m in ms:
                m.ext[L.X_EDGES + i] = edge if i < nb - 1 else 0x3FFFFFFF
                m.ext[L.X_TH + i] = th
            edge += 1 + r.below(3000)
        kk, hh = r.below(600), (0, 1 << 20, 1 + r.below(60))[r.below(3)]
        for m in ms:
            m.ext[L.X_NBANDS] = nb
            m.ext[L.X_CUSUM_K] = kk
            m.ext[L.X_CUSUM_H] = hh
        ds = [ContactDetector(), ContactDetector()]
        fc = r.below(400) - 200
        ang = r.below(12000)
        target = 500 + r.below(5000)
        for step in range(200):
            fc += r.below(81) - 30
            ang += r.below(101) - 50
            if r.below(50) == 0:
                fc = r.below(3000) - 500
            dt = 1 + r.below(50)
            want = estx.bands_py(ds[0], fc, ang, ms[0], target, dt)
            got = k.bands(ds[1], fc, ang, ms[1], target, dt)
            assert got == want, (trial, step, got, want)
            assert list(ms[0].ext) == list(ms[1].ext) and _det_state(ds[0]) == _det_state(ds[1]), (
                trial,
                step,
                list(ms[0].ext),
                list(ms[1].ext),
                _det_state(ds[0]),
                _det_state(ds[1]),
            )
            if want:
                fired[ms[0].ext[L.X_FIRED]] += 1
                for d in ds:
                    d.reset()
                for m in ms:
                    estx.reset(m)
    assert fired[2] > 20 and fired[3] > 20, fired  # both detectors exercised
