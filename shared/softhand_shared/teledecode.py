# SPDX-License-Identifier: MIT
"""Host side of the telemetry record (DESIGN "Wire protocol"): field names and the decoder.

Never imported by the board (its heap is 128 KB): the board only encodes (protocol.TelemetryEncoder); the
host, the tools and the tests decode here. Record layout, CRC and limits stay in softhand_shared.protocol,
the one place board and host share. decode_telemetry raises only ValueError whatever bytes it gets
(fuzzed). Runs unchanged on MicroPython and CPython.
"""
from . import const
from .protocol import TELE_FINGER_BASE, TELE_FINGER_STRIDE, TELE_MAX_LINE, TELE_NFIELDS, crc16

_T = const(0x54)
_COMMA = const(0x2C)
_MINUS = const(0x2D)
_NL = const(0x0A)
_CR = const(0x0D)
_ZERO = const(0x30)

# Telemetry field names in wire order: the 6 head fields, then these 11 per finger (protocol.TH_* / TF_*).
TELE_HEAD = ("seq", "t_ms", "hand_state", "fault_code", "fault_finger", "preset")
TELE_FINGER = ("state", "status", "angle_cdeg", "fm_mN", "fi_mN", "fc_mN", "target_mN", "duty_u16",
               "bend_raw", "force_raw", "press_raw")
TELE_SEQ_MOD = 1 << 24


def fsr_correction_mN(finger):
    """What the board's FSR creep/hysteresis inverse (param est 1, issue 14) removed from F_m, mN, from one
    decoded finger dict: F_m - F_i - F_c (0 with est 0). The record carries it implicitly, so its layout
    (and every older decoder) stays as it was."""
    return finger["fm_mN"] - finger["fi_mN"] - finger["fc_mN"]


def tele_index(finger, field):
    """Index in the telemetry vals array of ``field`` (a TELE_FINGER name) of finger 1..3."""
    return TELE_FINGER_BASE + (finger - 1) * TELE_FINGER_STRIDE + TELE_FINGER.index(field)


def _hexval(c):
    if 0x30 <= c <= 0x39:
        return c - 0x30
    if 0x41 <= c <= 0x46:
        return c - 0x37
    if 0x61 <= c <= 0x66:
        return c - 0x57
    return -1


def _dec_field(f, k):
    n = len(f)
    i = 1 if n and f[0] == _MINUS else 0
    if n - i < 1 or n - i > 10:
        raise ValueError("telemetry: field %d is not an integer" % k)
    v = 0
    while i < n:
        c = f[i] - _ZERO
        if c < 0 or c > 9:
            raise ValueError("telemetry: field %d is not an integer" % k)
        v = v * 10 + c
        i += 1
    return -v if f[0] == _MINUS else v


def decode_telemetry(line):
    """Decode one telemetry record (bytes; trailing "\\r\\n" allowed) into a dict:

    {"seq", "t_ms", "hand_state", "fault_code", "fault_finger", "preset", "fingers": [{TELE_FINGER: int} x 3]}.
    Raises ValueError (and nothing else, whatever the input) for a line that is not a record, a bad or
    missing checksum, a wrong field count or a field that is not a plain decimal integer.
    """
    if isinstance(line, str):
        try:
            line = line.encode("utf-8")
        except Exception:
            raise ValueError("telemetry: not encodable text")
    elif not isinstance(line, (bytes, bytearray, memoryview)):
        raise ValueError("telemetry: expected bytes")
    b = bytes(line)
    n = len(b)
    while n and (b[n - 1] == _NL or b[n - 1] == _CR):
        n -= 1
    if n < 2 or b[0] != _T or b[1] != _COMMA:
        raise ValueError("telemetry: not a record (must start with 'T,')")
    if n > TELE_MAX_LINE:
        raise ValueError("telemetry: record too long")
    star = b.rfind(b"*", 0, n)
    if star < 0 or n - star != 5:
        raise ValueError("telemetry: missing '*' and 4-digit checksum")
    want = 0
    for j in range(star + 1, n):
        h = _hexval(b[j])
        if h < 0:
            raise ValueError("telemetry: checksum is not hex")
        want = (want << 4) | h
    got = crc16(b, star)
    if want != got:
        raise ValueError("telemetry: checksum mismatch (record %04X, computed %04X)" % (want, got))
    fields = b[2:star].split(b",")
    if len(fields) != TELE_NFIELDS:
        raise ValueError("telemetry: %d fields, expected %d" % (len(fields), TELE_NFIELDS))
    vals = [_dec_field(fields[k], k) for k in range(TELE_NFIELDS)]
    if not 0 <= vals[0] < TELE_SEQ_MOD:
        raise ValueError("telemetry: seq out of range")
    out = {}
    for k in range(6):
        out[TELE_HEAD[k]] = vals[k]
    fingers = []
    for f in range(3):
        base = TELE_FINGER_BASE + f * TELE_FINGER_STRIDE
        d = {}
        for k in range(TELE_FINGER_STRIDE):
            d[TELE_FINGER[k]] = vals[base + k]
        fingers.append(d)
    out["fingers"] = fingers
    return out


def telemetry_values(rec):
    """Inverse of decode_telemetry: the list of TELE_NFIELDS ints in wire order (for encoders and tests)."""
    vals = [rec[h] for h in TELE_HEAD]
    for f in rec["fingers"]:
        for k in TELE_FINGER:
            vals.append(f[k])
    return vals
