# SPDX-License-Identifier: MIT
"""Calibration upload over the wire: ``calib begin <nbytes> <crc32hex>``, ``calib data <hex>``, ``calib commit``,
``calib abort``, ``calib show`` (DESIGN "Wire protocol"). Loaded by commands.py only for an upload and dropped
again after commit/abort/show, so its code does not sit in the heap of a hand that is just working.

``run(cmds, sub, args)`` -> the reply's JSON object, or raises protocol.ProtocolError. The upload state (buffer,
announced size and CRC-32) lives on the Commands object, so it survives between lines.
commit: the length and CRC-32 must match what ``begin`` announced, then softhand_shared.calib validates the
text, calstore.store() installs it atomically (the old one becomes /calib.json.bak, the new one is also
copied to /calib.json.good) and the hand takes the new model at once; the hand must be idle (ERR busy otherwise). Any refusal keeps the old calibration.
"""
import gc

from softhand_shared import protocol as P

from . import config


def run(cmds, sub, a):
    if sub == "begin":
        return cal_begin(cmds, a)
    if sub == "data":
        return cal_data(cmds, a)
    if sub == "commit":
        return cal_commit(cmds, a)
    if sub == "abort":
        return cal_abort(cmds, a)
    return cal_show(cmds, a)


def hexval(ch):
    """The value 0..15 of one hex digit ``ch`` (a 1-character str, either case), or -1."""
    c = ord(ch)
    if 48 <= c <= 57:
        return c - 48
    if 97 <= c <= 102:
        return c - 87
    if 65 <= c <= 70:
        return c - 55
    return -1


def hexbytes(s):
    """The bytes of hex text ``s`` (even length, either case) as a bytearray; ProtocolError(parse) if not hex."""
    if len(s) % 2:
        raise P.ProtocolError(P.ERR_PARSE, "odd number of hex digits")
    out = bytearray(len(s) // 2)
    for i in range(len(out)):
        hi = hexval(s[2 * i])
        lo = hexval(s[2 * i + 1])
        if hi < 0 or lo < 0:
            raise P.ProtocolError(P.ERR_PARSE, "not hex: %r" % s[2 * i:2 * i + 2])
        out[i] = (hi << 4) | lo
    return out


def cal_begin(cmds, a):
    n = P.parse_int(a[0], 1, config.CALIB_MAX_BYTES, "nbytes")
    crc = a[1].lower()
    if len(crc) != 8 or any(hexval(ch) < 0 for ch in crc):
        raise P.ProtocolError(P.ERR_PARSE, "crc32 must be 8 hex digits")
    cmds.up = bytearray(n)
    cmds.up_n = 0
    cmds.up_crc = crc
    return {"nbytes": n}


def cal_data(cmds, a):
    if cmds.up is None:
        raise P.ProtocolError(P.ERR_STATE, "no upload open (calib begin first)")
    s = a[0]
    if len(s) > P.CALIB_DATA_MAX_HEX:
        raise P.ProtocolError(P.ERR_RANGE, "at most %d hex digits per line" % P.CALIB_DATA_MAX_HEX)
    d = hexbytes(s)
    if cmds.up_n + len(d) > len(cmds.up):
        raise P.ProtocolError(P.ERR_RANGE, "more data than announced (%d bytes)" % len(cmds.up))
    cmds.up[cmds.up_n:cmds.up_n + len(d)] = d
    cmds.up_n += len(d)
    return {"have": cmds.up_n, "of": len(cmds.up)}


def cal_commit(cmds, a):
    c = cmds.ctl
    if cmds.up is None:
        raise P.ProtocolError(P.ERR_STATE, "no upload open (calib begin first)")
    if cmds.up_n != len(cmds.up):
        raise P.ProtocolError(P.ERR_RANGE, "have %d of %d bytes" % (cmds.up_n, len(cmds.up)))
    if not c.hand.idle() and not c.hand.fault_code:
        raise P.ProtocolError(P.ERR_BUSY, "hand is %s; release first" % P.STATE_NAMES[c.hand.state])
    # RAM: the schema module, the text, its parse and the file read-back must fit together in what a
    # 128 KB heap leaves; free each piece as soon as it is done with.
    up = cmds.up
    cmds.up = None
    gc.collect()
    calstore = c.board.hal.calstore()   # the port's store (calstore, or calstore_nvm on CircuitPython)
    calib = calstore.calib_module()
    try:
        got = calib.crc32_hex(up)
        if got != cmds.up_crc:
            raise P.ProtocolError(P.ERR_CALIB, "crc32 mismatch: got %s, announced %s" % (got, cmds.up_crc))
        data = bytes(up)
        up = None
        obj, reason = calib.loads(data)
        gc.collect()
        if obj is None:
            raise P.ProtocolError(P.ERR_CALIB, reason)
        obj, reason = calstore.store(c.calib_path, data, c.fs, obj)
        data = None
        if obj is None:
            raise P.ProtocolError(P.ERR_IO, reason)
        c.hand.apply_calibration(obj, None, "main")
        return {"stored": c.calib_path, "checksum": obj["checksum"], "preset": obj["preset"]}
    finally:
        calstore.unload()
        gc.collect()


def cal_abort(cmds, a):
    had = cmds.up is not None
    cmds.up = None
    return {"aborted": had}


def cal_show(cmds, a):
    h = cmds.ctl.hand
    obj = None
    if h.calib_ok:  # re-read the file rather than keep the parsed object in RAM
        calstore = cmds.ctl.board.hal.calstore()
        obj, _, _ = calstore.load(cmds.ctl.calib_path, cmds.ctl.fs)
        calstore.unload()
    return {"valid": bool(h.calib_ok), "reason": h.calib_reason, "source": h.calib_source,
            "checksum": h.calib_checksum, "calibration": obj}
