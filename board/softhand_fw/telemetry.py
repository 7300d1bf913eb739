# SPDX-License-Identifier: MIT
"""Telemetry record: fills the array('i') of protocol.TELE_NFIELDS ints every control step.

Layout (DESIGN "Wire protocol"): seq, t_ms, hand_state, fault_code, fault_finger, preset_idx, then per
finger 1..3: state, status, angle_cdeg, fm_mN, fi_mN, fc_mN, target_mN, duty_u16 (what the PWM got),
bend_raw, force_raw, press_raw (-1 without a pressure sensor). fault_code shows the latched fault, or
FAULT_CALIB (6) while there is no valid calibration. preset_idx is protocol.PRESET_CUSTOM (-1) for numeric
targets. protocol.TelemetryEncoder turns it into the ``T,...*CRC`` line. Allocation-free.
"""
from softhand_shared import protocol

_B = protocol.TELE_FINGER_BASE
_S = protocol.TELE_FINGER_STRIDE


def fill_py(v, hand, seq, t_ms):
    """The reference; ``fill`` is softhand_fw._native.tele_fill, its machine-code twin, where the port has the
    native emitter (tests/test_fw_native.py proves them identical)."""
    v[protocol.TH_SEQ] = seq
    v[protocol.TH_T_MS] = t_ms
    v[protocol.TH_HAND_STATE] = hand.state
    v[protocol.TH_FAULT_CODE] = hand.display_fault()
    v[protocol.TH_FAULT_FINGER] = hand.fault_finger
    v[protocol.TH_PRESET] = hand.preset_idx
    fs = hand.fingers
    for i in range(3):
        f = fs[i]
        j = _B + i * _S
        e = f.est
        s = f.sense
        v[j + protocol.TF_STATE] = f.state
        v[j + protocol.TF_STATUS] = f.status
        v[j + protocol.TF_ANGLE_CDEG] = e.angle_cdeg
        v[j + protocol.TF_FM_MN] = e.fm_mN
        v[j + protocol.TF_FI_MN] = e.fi_mN
        v[j + protocol.TF_FC_MN] = e.fc_mN
        v[j + protocol.TF_TARGET_MN] = f.target_mN
        v[j + protocol.TF_DUTY_U16] = f.valve.out_u16
        v[j + protocol.TF_BEND_RAW] = s.bend_raw
        v[j + protocol.TF_FORCE_RAW] = s.force_raw
        v[j + protocol.TF_PRESS_RAW] = s.press_raw


try:
    from ._native import tele_fill as fill, KEEP_REFERENCES
    if not KEEP_REFERENCES:
        del fill_py                 # the kernel runs instead: free the reference's bytecode
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    fill = fill_py  # no native emitter (CircuitPython, CPython)


def direct_encoder(enc):
    """``(kernel, buf, nfields, d2, table)`` for the main loop, or None where the port has no viper: then
    ``kernel(buf, vals, nfields, d2, table)`` is what ``enc.encode(vals)`` runs for an array('i') (the same
    kernel, the same bytes), without the method's call layer and type check (~5,000 ARMv6-M instructions
    per line, ~20 % of it; tools/bench_arm.py measures the line this way)."""
    k = protocol._tele_viper
    if k is None:
        return None
    return (k, enc.buf, protocol.TELE_NFIELDS, protocol._D2, protocol._CRC16_T)
