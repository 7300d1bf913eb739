# SPDX-License-Identifier: MIT
"""telemetry.py: one record per step into protocol.TELE_NFIELDS ints, in the DESIGN's layout."""

from array import array

from softhand_shared import protocol as P, teledecode as TD
from softhand_fw import telemetry


class O:
    pass


def _hand():
    h = O()
    h.state = P.STATE_FORCE
    h.fault_finger = 2
    h.preset_idx = 1
    h.fault_code = P.FAULT_LEAK  # what hand.display_fault() reads (the viper fill inlines it)
    h.calib_ok = 1
    h.display_fault = lambda: P.FAULT_LEAK
    h.fingers = []
    for i in range(3):
        f = O()
        f.state = P.STATE_FORCE
        f.status = P.STATUS_HOLDING
        f.target_mN = 1000 * (i + 1)
        f.est = O()
        f.est.angle_cdeg, f.est.fm_mN, f.est.fi_mN, f.est.fc_mN = 4000 + i, 1500 + i, 500 + i, 1000 + i
        f.valve = O()
        f.valve.out_u16 = 20000 + i
        f.sense = O()
        f.sense.bend_raw, f.sense.force_raw, f.sense.press_raw = 30000 + i, 10000 + i, -1
        h.fingers.append(f)
    return h


def check_layout():
    v = array("i", [0] * P.TELE_NFIELDS)
    telemetry.fill(v, _hand(), 77, 123456)
    assert v[P.TH_SEQ] == 77 and v[P.TH_T_MS] == 123456
    assert v[P.TH_HAND_STATE] == P.STATE_FORCE and v[P.TH_FAULT_CODE] == P.FAULT_LEAK
    assert v[P.TH_FAULT_FINGER] == 2 and v[P.TH_PRESET] == 1
    for i in range(3):
        assert TD.tele_index(i + 1, "fc_mN") == P.TELE_FINGER_BASE + i * P.TELE_FINGER_STRIDE + P.TF_FC_MN
        assert v[TD.tele_index(i + 1, "fc_mN")] == 1000 + i
        assert v[TD.tele_index(i + 1, "duty_u16")] == 20000 + i
        assert v[TD.tele_index(i + 1, "target_mN")] == 1000 * (i + 1)
        assert v[TD.tele_index(i + 1, "press_raw")] == -1


def check_record_round_trips_through_the_wire_format():
    v = array("i", [0] * P.TELE_NFIELDS)
    telemetry.fill(v, _hand(), 5, 42)
    enc = P.TelemetryEncoder()
    n = enc.encode(v)
    rec = TD.decode_telemetry(bytes(enc.buf[:n]))
    assert rec["seq"] == 5 and rec["t_ms"] == 42
    assert rec["fingers"][2]["fc_mN"] == 1002 and rec["fingers"][0]["angle_cdeg"] == 4000


def check_no_calibration_shows_fault_calib():
    h = _hand()
    h.fault_code = 0
    h.calib_ok = 0
    h.display_fault = lambda: P.FAULT_CALIB
    v = array("i", [0] * P.TELE_NFIELDS)
    telemetry.fill(v, h, 1, 1)
    assert v[P.TH_FAULT_CODE] == P.FAULT_CALIB
