# SPDX-License-Identifier: MIT
"""estx_load.py (issue 14): a calibration's "est" block into FingerModel.ext (layout estx.X_*)."""

from softhand_fw import estx, estx_load as X
from softhand_fw.estimation import FingerModel

_BASE = {
    "bend": {"r0_ohm": 30000, "r90_ohm": 70000},
    "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 0},
    "internal": {"degree": 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": [64000, 64000]},
    "threshold_mN": 350,
}


def _with(est):
    fc = dict(_BASE)
    fc["est"] = est
    m = FingerModel()
    m.apply(fc, 47000)
    return m


def check_full_block():
    m = _with(
        {
            "creep_q16": 1300,
            "hyst_q12": 410,
            "hyst_tau_ms": 3000,
            "internal": {"degree": 2, "center_cdeg": 5000, "half_cdeg": 8000, "coef_q6": [1, 2, 3]},
            "band_cdeg": [2000, 4000],
            "band_mN": [200, 300, 400],
            "cusum_k_mN": 150,
            "cusum_h_mNs": 9,
            "free_step_Pa": 8000,
            "free_cdeg": [0, 2400, 5000],
        }
    )
    x = m.ext
    assert len(x) == X.X_N and (x[0], x[1], x[2]) == (1300, 410, 3000)
    assert (x[X.X_POLY], x[X.X_POLY + 1], x[X.X_POLY + 2]) == (2, 5000, 8000)
    assert [x[X.X_POLY + 3 + i] for i in range(4)] == [1, 2, 3, 0]
    assert x[X.X_NBANDS] == 3 and [x[X.X_EDGES + i] for i in range(3)] == [2000, 4000, 0x3FFFFFFF]
    assert [x[X.X_TH + i] for i in range(3)] == [200, 300, 400]
    assert (x[X.X_CUSUM_K], x[X.X_CUSUM_H], x[X.X_SEL]) == (150, 9, 0)
    assert (x[X.X_FSTEP], x[X.X_FN], [x[X.X_FREE + i] for i in range(4)]) == (8000, 3, [0, 2400, 5000, 0])
    assert x[X.X_A] == -1  # est 2 learns from a touch only


def check_minimal_block_keeps_the_thesis_parts():
    m = _with({"creep_q16": 0, "hyst_q12": 0, "hyst_tau_ms": 1000})
    x = m.ext
    # no corrected F_i: the thesis one both ways; no bands: the finger's threshold; no CUSUM level: never
    assert (x[X.X_POLY], x[X.X_POLY + 1], x[X.X_POLY + 2]) == (1, 6000, 7000)
    assert x[X.X_POLY + 3] == 64000 and x[X.X_POLY + 4] == 64000
    assert x[X.X_NBANDS] == 1 and x[X.X_TH] == 350
    assert x[X.X_CUSUM_H] * 1000 > (1 << 28)
    assert x[X.X_FSTEP] == 0  # no table: est 2 runs as est 1


def check_a_v1_finger_drops_a_previous_block():
    m = _with({"creep_q16": 0, "hyst_q12": 0, "hyst_tau_ms": 1000})
    m.apply(_BASE, 47000)
    assert m.x is None and m.ext is None


def check_layout_matches_estx():
    # estx keeps the layout as private consts (no heap per name on MicroPython, where they are gone at run
    # time); on CPython they are module attributes: the two copies must be the same numbers
    names = [n for n in dir(X) if n.startswith("X_")]
    assert len(names) == 22, names
    if hasattr(estx, "_X_N"):
        for n in names:
            assert getattr(estx, "_" + n) == getattr(X, n), n
