# SPDX-License-Identifier: MIT
"""sensing.py: ADC counts -> bend angle and F_m for one finger (thesis 3.2, corrected eq. 3.1-3.3)."""

import fakehw
from softhand_fw.estimation import FingerModel
from softhand_fw.sensing import FingerSensing

R_E = 47000


def counts(r_s):
    """The divider's ADC counts for a sensor of r_s ohm (3V3 - R_S - node - R_E - GND)."""
    return 65535 * R_E // (r_s + R_E)


def _fs(bend, force, press=None):
    m = FingerModel()  # nominal: R0 30 kOhm (0 deg), R90 70 kOhm (90 deg)
    return FingerSensing(fakehw.In(bend), fakehw.In(force), press, m)


def check_nominal_bend_end_points():
    s = _fs(counts(30000), 0)
    s.read()
    assert abs(s.angle_cdeg) <= 30, s.angle_cdeg
    s.bend_in.v = counts(70000)
    s.read()
    assert abs(s.angle_cdeg - 9000) <= 30, s.angle_cdeg
    s.bend_in.v = counts(50000)
    s.read()
    assert 4000 < s.angle_cdeg < 5000  # linear in resistance between them


def check_raw_counts_and_no_pressure_sensor():
    s = _fs(12345, 0)
    s.read()
    assert s.bend_raw == 12345 and s.force_raw == 0
    assert s.press_raw == -1 and s.press_Pa == 0
    assert s.fm_mN == 0  # an unloaded FSR (open, > 10 MOhm) reads no force


def check_force_rises_with_fsr_conductance():
    last = -1
    for r_fsr in (1000000, 100000, 30000, 10000):
        s = _fs(counts(30000), counts(r_fsr))
        s.read()
        assert s.fm_mN > last, (r_fsr, s.fm_mN)
        last = s.fm_mN


def check_pressure_is_read_when_fitted():
    s = _fs(counts(30000), 0, fakehw.In(6554))  # 10 % of supply: the ASDX zero
    s.read()
    assert s.press_raw == 6554 and abs(s.press_Pa) < 2000
    s.press_in.v = 32768  # 50 %: half of the 0..100 psi span
    s.read()
    assert abs(s.press_Pa - 689476 // 2) < 5000, s.press_Pa
