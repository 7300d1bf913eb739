# SPDX-License-Identifier: MIT
"""estx.py (issue 14): the F_i swap, the FSR correction in the step and the band + CUSUM detector."""

from softhand_fw import estx, estx_load
from softhand_fw.contact import ContactDetector
from softhand_fw.estimation import Estimator, FingerModel

_FC = {
    "bend": {"r0_ohm": 30000, "r90_ohm": 70000},
    "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
    "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [64000, 64000]},
    "threshold_mN": 300,
    "est": {
        "creep_q16": 0,
        "hyst_q12": 0,
        "hyst_tau_ms": 1000,
        "internal": {"degree": 2, "center_cdeg": 5000, "half_cdeg": 8000, "coef_q6": [6400, 0, 640]},
        "band_cdeg": [4000],
        "band_mN": [200, 800],
        "cusum_k_mN": 100,
        "cusum_h_mNs": 50,
        "free_step_Pa": 10000,
        "free_cdeg": [0, 3000, 6000, 9000, 12000],
    },
}


def _model():
    m = FingerModel()
    m.apply(_FC, 47000)
    return m


def check_select_swaps_and_swaps_back():
    m = _model()
    assert m.x is estx and m.ext[estx_load.X_SEL] == 0
    thesis = (list(m.par), list(m.coefs_q6))
    estx.select(m, 1)
    assert (m.par[6], m.par[7], m.par[8]) == (2, 5000, 8000) and m.coefs_q6[2] == 640
    estx.select(m, 1)  # already selected: nothing moves
    assert m.par[6] == 2
    estx.select(m, 0)
    assert (list(m.par), list(m.coefs_q6)) == thesis


def check_correct_with_identity_coefficients_is_fm_minus_fi():
    m = _model()
    estx.select(m, 1)
    e = Estimator(m)
    for _ in range(200):
        e.update(5000, 2000)
        estx.correct(e, 5, 0, 0)
    assert e.fc_mN == m.ext[estx_load.X_FMC] - e.fi_mN and abs(e.fc_mN - 1900) <= 3, (e.fc_mN, e.fi_mN)


def check_hold_low_pass_only_when_holding():
    out = []
    for hold in (0, 1):
        m = _model()
        estx.select(m, 1)
        e = Estimator(m)
        for _ in range(200):
            e.update(5000, 2000)
            estx.correct(e, 5, 3 if hold else 1, 0)
        for _ in range(4):  # F_m steps up by 1 N for 20 ms
            e.update(5000, 3000)
            estx.correct(e, 5, 3 if hold else 1, 0)
        out.append(e.fc_mN - 1900)
    fast, held = out
    assert fast > 500 and held < fast // 2, (fast, held)


def check_band_threshold_follows_the_angle():
    m = _model()
    for angle, fc, want in ((3000, 250, 1), (5000, 250, 0), (5000, 900, 1)):
        d = ContactDetector()
        estx.reset(m)
        hit = 0
        for k in range(5):
            hit = estx.bands(d, fc if k else -50, angle, m, 1000, 5) or hit
        assert hit == want, (angle, fc, hit)
        if want:
            assert m.ext[estx_load.X_FIRED] == 2


def check_cusum_fires_below_the_threshold():
    m = _model()
    d = ContactDetector()
    estx.reset(m)
    n = 0
    hit = estx.bands(d, -20, 5000, m, 1000, 5)
    while not hit and n < 400:
        hit = estx.bands(d, 400, 5000, m, 1000, 5)  # 400 mN, under the 800 mN band: (400-100)*5 per step
        n += 1
    assert hit and m.ext[estx_load.X_FIRED] == 3 and n == 34, n  # 50 mN s = 50000 mN ms
    estx.reset(m)
    assert m.ext[estx_load.X_CUSUM] == 0 and m.ext[estx_load.X_FIRED] == 0


def _grasp(m, fm_of, est_sel, steps=2000):
    """A simulated grasp for est 1 / 2 on _FC's free-angle table (free angle = 0.3 cdeg per Pa): the finger
    follows its free angle, touches at 30 kPa (90 deg) and stops there while the pressure rises to 50 kPa;
    the contact force is 0.3 mN per cdeg it is held short (30 mN/deg); then HOLDING at 50 kPa. The FSR reads
    the force + 1 N of internal force + a little noise + fm_of(k) (drift). -> [(status, F_c, true), ...]."""
    estx.select(m, est_sel)
    estx.reset(m)
    e = Estimator(m)
    out = []
    for k in range(steps):
        if k < 20:
            st, p = 1, 20000 + k * 500
            ang = 3 * p // 10
        else:
            st, p = (2, 30000 + (k - 20) * 200) if k < 120 else (3, 50000)
            ang = 9000
        true = 3 * (3 * p // 10 - ang) // 10
        fm = true + fm_of(k) + 1000 + (17 * k % 7) * 20 - 60
        e.update(ang, fm)
        estx.correct(e, 5, st, p)
        out.append((st, e.fc_mN, true))
    return out


def check_pressure_fusion_holds_through_fsr_drift():
    # the FSR creeps up by 300 mN during the hold; est 2's F_c follows the pressure channel, est 1's the FSR
    def drift(k):
        return 0 if k < 300 else (k - 300) * 300 // 1700

    m = _model()
    e1 = _grasp(m, drift, 1)
    m = _model()
    e2 = _grasp(m, drift, 2)
    # the F_c offset (this F_i misses 0.9 N of the 1 N internal force) is the same for both; its change over
    # the hold is the FSR's drift for est 1, almost none for est 2
    d1 = (e1[-1][1] - e1[-1][2]) - (e1[250][1] - e1[250][2])
    d2 = (e2[-1][1] - e2[-1][2]) - (e2[250][1] - e2[250][2])
    assert m.ext[estx_load.X_A] > 0, m.ext[estx_load.X_A]
    assert d1 > 280 and abs(d2) < 100, (d1, d2)
    # without a pressure sensor (press_Pa 0 at the touch) est 2 is est 1
    m = _model()
    estx.select(m, 2)
    estx.reset(m)
    e = Estimator(m)
    for st in (1, 1, 2, 2, 3, 3):
        e.update(9000, 2000)
        estx.correct(e, 5, st, 0)
    assert m.ext[estx_load.X_A] == -1
