# SPDX-License-Identifier: MIT
"""Stored grasp presets (issue 16): the text of the board's ``/presets.txt``, for board and host alike.

Format (ASCII lines ended by ``\\n``)::

    softhand-presets 1
    <name> <f1_mN> <f2_mN> <f3_mN>        (0 .. MAX_PRESETS lines)
    crc <crc32 of every byte before this line, 8 lower-case hex digits>

``dumps(presets)`` -> bytes, ``loads(data)`` -> (list of (name, f1, f2, f3), None) or (None, reason);
``check(name, f1, f2, f3, builtin_names)`` -> None or the reason a preset is refused. Names: 1..16 of
``a-z 0-9 _``, not a built-in preset's name, unique. Targets: integers 0..MAX_TARGET_MN (the stored
presets' crush guard: 90 % of the default 5 N force ceiling, params.py), at least one above 0.
The CRC is softhand_shared.calib's (one implementation); the file is written atomically by the board's
calstore.py, like the calibration.
"""
MAGIC = "softhand-presets"
VERSION = 1
MAX_PRESETS = 8
MAX_NAME = 16
MAX_TARGET_MN = 4500


def _crc(data):
    from .calib import crc32_hex
    return crc32_hex(data)


def check(name, f1, f2, f3, builtin_names=()):
    if not isinstance(name, str) or not 1 <= len(name) <= MAX_NAME:
        return "name must be 1..%d characters" % MAX_NAME
    for ch in name:
        if not ("a" <= ch <= "z" or "0" <= ch <= "9" or ch == "_"):
            return "name %r: only a-z, 0-9 and _" % name
    if name in builtin_names:
        return "%s is a built-in preset" % name
    for v in (f1, f2, f3):
        if not isinstance(v, int) or v < 0 or v > MAX_TARGET_MN:
            return "targets must be 0..%d mN (the stored presets' crush guard)" % MAX_TARGET_MN
    if f1 == 0 and f2 == 0 and f3 == 0:
        return "at least one target must be above 0"
    return None


def dumps(presets):
    body = "%s %d\n" % (MAGIC, VERSION) + "".join("%s %d %d %d\n" % tuple(p) for p in presets)
    b = body.encode()
    return b + ("crc %s\n" % _crc(b)).encode()


def loads(data, builtin_names=()):
    if isinstance(data, str):
        data = data.encode()
    k = data.rfind(b"crc ")
    if k < 0 or not data.endswith(b"\n"):
        return None, "no crc line (truncated?)"
    if data[k + 4:].strip() != _crc(data[:k]).encode():
        return None, "checksum mismatch"
    try:
        lines = data[:k].decode().split("\n")
    except UnicodeError:
        return None, "not ASCII text"
    if lines[0] != "%s %d" % (MAGIC, VERSION):
        return None, "not a version %d preset file" % VERSION
    out = []
    for ln in lines[1:]:
        if not ln:
            continue
        w = ln.split(" ")
        if len(w) != 4:
            return None, "bad line %r" % ln
        try:
            t = (int(w[1]), int(w[2]), int(w[3]))
        except ValueError:
            return None, "bad targets in %r" % ln
        why = check(w[0], t[0], t[1], t[2], builtin_names)
        if why is None and any(p[0] == w[0] for p in out):
            why = "%s twice" % w[0]
        if why:
            return None, why
        out.append((w[0], t[0], t[1], t[2]))
    if len(out) > MAX_PRESETS:
        return None, "more than %d presets" % MAX_PRESETS
    return out, None
