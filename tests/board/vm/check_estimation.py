# SPDX-License-Identifier: MIT
"""estimation.py: median-of-3 + IIR, F_i = h(theta) and F_c = F_m - F_i (thesis 3.3, eq. 3.10, 3.13)."""
from softhand_fw.estimation import Estimator, FingerModel, med3

P_VALID = 5   # estimation's _P_VALID slot of FingerModel.par (a const, folded on the board)


def check_med3():
    for a, b, c in ((1, 2, 3), (3, 2, 1), (2, 3, 1), (2, 1, 3), (5, 5, 1), (-4, 9, 0)):
        assert med3(a, b, c) == sorted((a, b, c))[1]


def _settle(e, angle, fm, n=100):
    for _ in range(n):
        e.update(angle, fm)


def check_without_a_model_fc_is_fm():
    m = FingerModel()
    assert not m.par[P_VALID]
    e = Estimator(m)
    _settle(e, 4500, 800)
    assert e.fi_mN == 0 and abs(e.fm_mN - 800) <= 1 and e.fc_mN == e.fm_mN
    assert abs(e.angle_cdeg - 4500) <= 1


def check_one_wild_sample_is_removed():
    e = Estimator(FingerModel())
    _settle(e, 3000, 200)
    e.update(3000, 60000)                 # a connector glitch
    assert e.fc_mN < 300, e.fc_mN
    e.update(3000, 200)
    assert e.fc_mN < 300


def check_iir_follows_a_step_within_tens_of_ms():
    e = Estimator(FingerModel())
    _settle(e, 0, 0)
    out = []
    for _ in range(10):                   # 50 ms at 200 Hz
        e.update(0, 1000)
        out.append(e.fm_mN)
    assert out[0] < 500                   # not a jump (median + alpha 1/4)
    assert out == sorted(out)             # monotone
    assert out[-1] > 900                  # ~17 ms time constant


def check_internal_force_model_is_subtracted():
    m = FingerModel()
    fc = {"bend": {"r0_ohm": 30000, "r90_ohm": 70000}, "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
          "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [64000, 64000]},
          "threshold_mN": 300}
    m.apply(fc, 47000)
    assert m.par[P_VALID]
    e = Estimator(m)
    _settle(e, 6000, 3000)                # at the centre, F_i = c0 = 64000 / 64 = 1000 mN
    assert abs(e.fi_mN - 1000) <= 2, e.fi_mN
    assert abs(e.fc_mN - 2000) <= 3, e.fc_mN
    _settle(e, 13000, 3000)               # at centre + half, F_i = c0 + c1 = 2000 mN
    assert abs(e.fi_mN - 2000) <= 2, e.fi_mN
