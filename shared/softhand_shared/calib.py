# SPDX-License-Identifier: MIT
"""Calibration file ``/calib.json``: schema, canonical text, CRC-32 checksum, validation.

Schema exactly as DESIGN.md "Calibration file": JSON, integers only (floats would not be identical on the
board and the host), one object with "schema", "version", "board", "created", "preset", "divider_ohm",
"fingers" (three finger objects, finger numbers 1, 2, 3 in order) and "checksum" (CRC-32 of the canonical
text of everything else, 8 lower-case hex digits). Unknown fields are refused: a misspelt field would
otherwise silently fall back to a default.

``validate`` and ``loads`` never raise: on the board they run at boot on a file that may be truncated, hand
edited or half written (issue 7), and answer ``None`` or a one-line reason the board reports.

Runs unchanged on MicroPython and CPython. Not used in the control step (allocation is fine here).
"""
import json

from . import fixedpoint
from .protocol import PRESET_NAMES

SCHEMA = "softhand-calib"
VERSION = 2                     # written by the host; the board reads VERSIONS
VERSIONS = (1, 2)               # 1: no "est"/"ctl" blocks (the thesis estimator); migrate() makes a 2

# Accepted ranges (inclusive). Wide enough for every part the thesis and the datasheets mention
# (plant-parameters.md), narrow enough that the firmware's integer sensing stays inside +-2**30.
DIVIDER_OHM_MIN = 1000          # thesis 5.1.1: 47 kOhm recommended, 10-100 kOhm usable
DIVIDER_OHM_MAX = 1000000
R_OHM_MIN = 1000                # flex sensor: ~30 kOhm flat, ~70 kOhm at 90 deg (thesis 3.2.1); 10 kOhm parts
R_OHM_MAX = 1000000
BEND_SPAN_OHM_MIN = 1000        # r90_ohm - r0_ohm: the two-point angle map (eq. 3.3) divides by it
FSR_GAIN_Q8_MIN = 1             # mN per uS of FSR conductance, * 2**8 (Adafruit fit ~12.5 mN/uS = 3200)
FSR_GAIN_Q8_MAX = 65535
FSR_OFFSET_US_MIN = -10000      # conductance at which the FSR force reads zero, uS
FSR_OFFSET_US_MAX = 10000
THRESHOLD_MN_MIN = 50           # contact threshold on F_c (thesis fig. 5.9 used 2 N, 0.4 N, 0.6 N)
THRESHOLD_MN_MAX = 5000
DEGREE_MIN = 1                  # BIC over degrees 1-10, degree 4 chosen (thesis 5.3)
DEGREE_MAX = fixedpoint.MAX_DEGREE
CENTER_CDEG_MIN = -18000        # centre of the polynomial's domain; angles above 120 deg occur (thesis 5.3)
CENTER_CDEG_MAX = 36000
HALF_CDEG_MIN = 100             # half width of the domain, >= 1 deg
HALF_CDEG_MAX = 18000           # <= fixedpoint.HALF_LIMIT
COEF_Q6_LIMIT = fixedpoint.COEF_LIMIT   # |coef_q6| <= this, and poly_range_ok on the whole set
TEXT_MAX = 64                   # "board", "created": printable ASCII, at most this many characters
MAX_FILE_BYTES = 4096           # a degree-10 calibration is about 1 KB

# Version 2, optional per-finger block "est" (issue 14: the FSR's creep and unloading hysteresis, inverted
# on the board before F_i is subtracted; the F_i fitted on the corrected sweep; contact detection bands).
# Evaluated on the board as (softhand_shared.fsrmodel.fsr_correct): creep factor 1 + creep_q16 / 2**16 *
# log10(1 + t_load_s), log10 in q12 <= 5 * 4096 over 27 h; hysteresis h = hyst_q12 / 2**12 of the
# envelope, forgotten with time constant hyst_tau_ms. Every product of these with an F_m <= 100000 mN stays
# inside +-2**30 at the limits below (tests/test_shared_calib.py checks the corners).
CREEP_Q16_MAX = 9830            # 15 % per decade (datasheet: < 5 %; the simulator's parts 1-3 %)
HYST_Q12_MAX = 2048             # 50 % of the envelope (datasheet: ~10 %)
HYST_TAU_MS_MIN = 100
HYST_TAU_MS_MAX = 60000
BANDS_MAX = 8                   # per-angle-band contact thresholds: at most this many bands
CUSUM_K_MN_MAX = 2000           # CUSUM drift allowance, mN
CUSUM_H_MNS_MAX = 2000          # CUSUM decision level, mN s (sum of (F_c - k) * dt / 1000)
# est 2's pressure channel (estx.fuse_py): the free-space angle at pressures 0, step, 2 step, ... Pa, from the
# calibration sweep; interpolated as free[k] + (free[k+1] - free[k]) * f // step with f <= 2 step: with these
# limits that product stays below 2 * 20000 * 9000 = 3.6e8
FREE_STEP_PA_MIN = 1000
FREE_STEP_PA_MAX = 20000
FREE_KNOTS_MAX = 8
FREE_CDEG_MIN = -1000
FREE_CDEG_MAX = 36000
FREE_DIFF_CDEG_MAX = 9000       # |free[k+1] - free[k]|
EST_FIELDS = ("creep_q16", "hyst_q12", "hyst_tau_ms", "internal", "band_cdeg", "band_mN", "cusum_k_mN",
              "cusum_h_mNs", "free_step_Pa", "free_cdeg")
EST_REQUIRED = ("creep_q16", "hyst_q12", "hyst_tau_ms")
# Version 2, optional per-finger block "ctl": reserved for the force controller's identified gains (issue
# 15 adds its fields here; none are defined yet, so an empty object is the only valid one).
CTL_FIELDS = ()

TOP_FIELDS = ("schema", "version", "board", "created", "preset", "divider_ohm", "fingers", "checksum")
FINGER_FIELDS = ("finger", "bend", "fsr", "internal", "threshold_mN")
FINGER_FIELDS_V2 = FINGER_FIELDS + ("est", "ctl")
BEND_FIELDS = ("r0_ohm", "r90_ohm")
FSR_FIELDS = ("mN_per_uS_q8", "offset_uS")
INTERNAL_FIELDS = ("degree", "center_cdeg", "half_cdeg", "coef_q6")
NFINGERS = 3


# ---------------------------------------------------------------------------------------------- CRC-32
def _make_tables():
    # CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320), 16-entry nibble table split into 16-bit halves
    # so the board never forms an int above 2**16 (32-bit values are big ints on a 32-bit MicroPython).
    th = []
    tl = []
    for n in range(16):
        hi = 0
        lo = n
        for _ in range(4):
            if lo & 1:
                lo = ((lo >> 1) | ((hi & 1) << 15)) ^ 0x8320
                hi = (hi >> 1) ^ 0xEDB8
            else:
                lo = (lo >> 1) | ((hi & 1) << 15)
                hi >>= 1
        th.append(hi)
        tl.append(lo)
    return tuple(th), tuple(tl)


_CRC_TH, _CRC_TL = _make_tables()


def _as_bytes(data):
    if isinstance(data, str):
        return data.encode("utf-8")
    return data


def _crc32_parts(data, hi, lo):
    """Run CRC-32 over ``data`` from the register (hi, lo) (already inverted); return the new halves."""
    th = _CRC_TH
    tl = _CRC_TL
    for b in _as_bytes(data):
        i = (lo ^ b) & 15
        lo = (((lo >> 4) | ((hi & 15) << 12)) ^ tl[i])
        hi = (hi >> 4) ^ th[i]
        i = (lo ^ (b >> 4)) & 15
        lo = (((lo >> 4) | ((hi & 15) << 12)) ^ tl[i])
        hi = (hi >> 4) ^ th[i]
    return hi, lo


def crc32(data, crc=0):
    """CRC-32 of bytes-like ``data`` (a str is UTF-8 encoded), continuing from ``crc``; same value as
    CPython's ``binascii.crc32(data, crc)``. Returns an int 0..2**32-1 (a big int on a 32-bit board)."""
    crc = int(crc) & 0xFFFFFFFF
    hi, lo = _crc32_parts(data, (crc >> 16) ^ 0xFFFF, (crc & 0xFFFF) ^ 0xFFFF)
    return ((hi ^ 0xFFFF) << 16) | (lo ^ 0xFFFF)


def crc32_hex(data):
    """CRC-32 of ``data`` as 8 lower-case hex digits, computed without any int above 2**16."""
    hi, lo = _crc32_parts(data, 0xFFFF, 0xFFFF)
    return "%04x%04x" % (hi ^ 0xFFFF, lo ^ 0xFFFF)


# ------------------------------------------------------------------------------------ canonical text
_ESC = {0x22: '\\"', 0x5C: "\\\\", 0x0A: "\\n", 0x0D: "\\r", 0x09: "\\t", 0x08: "\\b", 0x0C: "\\f"}


def _canon_str(s, out):
    # Same escaping as CPython's json.dumps(ensure_ascii=True), so the text is pure ASCII and identical
    # on both sides whatever the board's string internals. Iterates characters (MicroPython indexes a
    # non-ASCII str in O(n)).
    out.append('"')
    for ch in s:
        c = ord(ch)
        if 0x20 <= c < 0x7F and c != 0x22 and c != 0x5C:
            out.append(ch)
            continue
        e = _ESC.get(c)
        if e is not None:
            out.append(e)
        elif c < 0x10000:
            out.append("\\u%04x" % c)
        else:  # outside the BMP: a UTF-16 surrogate pair, as json.dumps writes it
            c -= 0x10000
            out.append("\\u%04x\\u%04x" % (0xD800 | (c >> 10), 0xDC00 | (c & 0x3FF)))
    out.append('"')


def _canon(v, out, where):
    t = type(v)
    if t is str:
        _canon_str(v, out)
    elif t is int:
        out.append(str(v))
    elif v is True:
        out.append("true")
    elif v is False:
        out.append("false")
    elif v is None:
        out.append("null")
    elif t is list or t is tuple:
        out.append("[")
        for i in range(len(v)):
            if i:
                out.append(",")
            _canon(v[i], out, where)
        out.append("]")
    elif t is dict:
        keys = list(v.keys())
        for k in keys:
            if type(k) is not str:
                raise ValueError("canonical: dict key %s is not a string" % _show(k))
        # sorted() orders str by code point on CPython and by UTF-8 bytes on MicroPython: the same order.
        keys.sort()
        out.append("{")
        first = True
        for k in keys:
            if not first:
                out.append(",")
            first = False
            _canon_str(k, out)
            out.append(":")
            _canon(v[k], out, k)
        out.append("}")
    else:
        raise ValueError("canonical: %s not allowed (in %s); integers, strings, lists, dicts, true/false/null only"
                         % (_typename(v), where))


def canonical(obj):
    """Deterministic JSON text of ``obj``: sorted keys, separators "," and ":", no spaces, ASCII only.

    Allowed: int (not bool), str, list/tuple (as a list), dict with str keys, True/False/None. Anything
    else (float, bytes, ...) raises ValueError. Identical bytes on MicroPython (unordered dicts) and CPython;
    on CPython it equals json.dumps(obj, sort_keys=True, separators=(",", ":")) for allowed objects.
    """
    out = []
    _canon(obj, out, "top level")
    return "".join(out)


def _body(obj):
    b = {}
    for k in obj:
        if k != "checksum":
            b[k] = obj[k]
    return b


class _CrcSink:
    """An ``out`` for _canon that folds every piece into a running CRC-32 instead of keeping it: the board
    checks a calibration's checksum without holding its whole canonical text as a list of small strings
    (for a 1.6 KB version-2 file that list needed ~24 KB more heap than the board can spare at boot)."""

    def __init__(self):
        self.hi = 0xFFFF
        self.lo = 0xFFFF

    def append(self, piece):
        self.hi, self.lo = _crc32_parts(piece, self.hi, self.lo)


def checksum(obj):
    """8 lower-case hex digits: CRC-32 of canonical(obj without "checksum"). ValueError on non-canonical."""
    sink = _CrcSink()
    _canon(_body(obj), sink, "top level")
    return "%04x%04x" % (sink.hi ^ 0xFFFF, sink.lo ^ 0xFFFF)


def seal(obj):
    """A new dict: ``obj`` (not modified) with "checksum" set to checksum(obj)."""
    out = _body(obj)
    out["checksum"] = checksum(obj)
    return out


# ------------------------------------------------------------------------------------------ helpers
def _typename(v):
    if v is True or v is False:
        return "a boolean"
    t = type(v)
    if t is int:
        return "an integer"
    if t is float:
        return "a float"
    if t is str:
        return "a string"
    if t is list or t is tuple:
        return "a list"
    if t is dict:
        return "an object"
    if v is None:
        return "null"
    return "a " + t.__name__ if hasattr(t, "__name__") else "an unsupported value"


def _show(v):
    # Short, single-line, printable rendering of a value for an error message.
    try:
        if type(v) is int:
            if -10 ** 15 < v < 10 ** 15:
                return str(v)
            return "a huge number"
        s = repr(v)
    except Exception:
        s = "?"
    r = []
    for ch in s[:40]:
        r.append(ch if " " <= ch <= "~" else "?")
    if len(s) > 40:
        r.append("...")
    return "".join(r)


class _Bad(Exception):
    pass


def _get_int(d, key, lo, hi, where):
    if key not in d:
        raise _Bad("%s%s missing" % (where, key))
    v = d[key]
    if type(v) is not int:
        if type(v) is float:
            raise _Bad("%s%s must be an integer, not %s" % (where, key, _show(v)))
        raise _Bad("%s%s must be an integer, not %s" % (where, key, _typename(v)))
    if v < lo:
        raise _Bad("%s%s %s below %d" % (where, key, _show(v), lo))
    if v > hi:
        raise _Bad("%s%s %s above %d" % (where, key, _show(v), hi))
    return v


def _get_dict(d, key, fields, where):
    if key not in d:
        raise _Bad("%s%s missing" % (where, key))
    v = d[key]
    if type(v) is not dict:
        raise _Bad("%s%s must be an object, not %s" % (where, key, _typename(v)))
    _no_extra(v, fields, where + key + ".")
    return v


def _no_extra(d, fields, where):
    for k in d:
        if k not in fields:
            raise _Bad("%sunknown field %s" % (where, _show(k)))


def _get_text(d, key):
    if key not in d:
        raise _Bad("%s missing" % key)
    v = d[key]
    if type(v) is not str:
        raise _Bad("%s must be a string, not %s" % (key, _typename(v)))
    if len(v) > TEXT_MAX:
        raise _Bad("%s longer than %d characters" % (key, TEXT_MAX))
    for ch in v:
        if not (" " <= ch <= "~"):
            raise _Bad("%s must be printable ASCII" % key)
    return v


def _check_internal(internal, w):
    degree = _get_int(internal, "degree", DEGREE_MIN, DEGREE_MAX, w)
    _get_int(internal, "center_cdeg", CENTER_CDEG_MIN, CENTER_CDEG_MAX, w)
    _get_int(internal, "half_cdeg", HALF_CDEG_MIN, HALF_CDEG_MAX, w)
    if "coef_q6" not in internal:
        raise _Bad(w + "coef_q6 missing")
    coefs = internal["coef_q6"]
    if type(coefs) is not list:
        raise _Bad("%scoef_q6 must be a list, not %s" % (w, _typename(coefs)))
    if len(coefs) != degree + 1:
        raise _Bad("%scoef_q6 has %d coefficients, degree %d needs %d" % (w, len(coefs), degree, degree + 1))
    for i in range(len(coefs)):
        c = coefs[i]
        if type(c) is not int:
            raise _Bad("%scoef_q6[%d] must be an integer, not %s" % (w, i, _show(c) if type(c) is float else _typename(c)))
        if c > COEF_Q6_LIMIT or c < -COEF_Q6_LIMIT:
            raise _Bad("%scoef_q6[%d] %s beyond +-%d" % (w, i, _show(c), COEF_Q6_LIMIT))
    if not fixedpoint.poly_range_ok(coefs, degree):
        raise _Bad("%scoef_q6 could leave the small-int range +-2**30 in evaluation (bound %s)"
                   % (w, _show(fixedpoint.poly_bound_q6(coefs, degree))))


def _int_list(v, key, lo, hi, w):
    for i in range(len(v)):
        c = v[i]
        if type(c) is not int:
            raise _Bad("%s%s[%d] must be an integer, not %s" % (w, key, i, _show(c) if type(c) is float else _typename(c)))
        if c > hi or c < lo:
            raise _Bad("%s%s[%d] %s outside %d..%d" % (w, key, i, _show(c), lo, hi))


def _check_est(est, w):
    for k in EST_REQUIRED:
        if k not in est:
            raise _Bad("%s%s missing" % (w, k))
    _get_int(est, "creep_q16", 0, CREEP_Q16_MAX, w)
    _get_int(est, "hyst_q12", 0, HYST_Q12_MAX, w)
    _get_int(est, "hyst_tau_ms", HYST_TAU_MS_MIN, HYST_TAU_MS_MAX, w)
    if "internal" in est:
        v = est["internal"]
        if type(v) is not dict:
            raise _Bad("%sinternal must be an object, not %s" % (w, _typename(v)))
        _no_extra(v, INTERNAL_FIELDS, w + "internal.")
        _check_internal(v, w + "internal.")
    if ("band_cdeg" in est) != ("band_mN" in est):
        raise _Bad("%sband_cdeg and band_mN go together" % w)
    if "band_cdeg" in est:
        edges = est["band_cdeg"]
        th = est["band_mN"]
        if type(edges) is not list or type(th) is not list:
            raise _Bad("%sband_cdeg and band_mN must be lists" % w)
        if len(th) != len(edges) + 1 or len(th) > BANDS_MAX:
            raise _Bad("%sband_mN needs len(band_cdeg) + 1 thresholds, at most %d (got %d and %d)"
                       % (w, BANDS_MAX, len(edges), len(th)))
        _int_list(edges, "band_cdeg", CENTER_CDEG_MIN, CENTER_CDEG_MAX, w)
        _int_list(th, "band_mN", THRESHOLD_MN_MIN, THRESHOLD_MN_MAX, w)
        for i in range(1, len(edges)):
            if edges[i] <= edges[i - 1]:
                raise _Bad("%sband_cdeg must be increasing" % w)
    if "cusum_k_mN" in est:
        _get_int(est, "cusum_k_mN", 0, CUSUM_K_MN_MAX, w)
    if "cusum_h_mNs" in est:
        _get_int(est, "cusum_h_mNs", 1, CUSUM_H_MNS_MAX, w)
    if ("free_step_Pa" in est) != ("free_cdeg" in est):
        raise _Bad("%sfree_step_Pa and free_cdeg go together" % w)
    if "free_cdeg" in est:
        _get_int(est, "free_step_Pa", FREE_STEP_PA_MIN, FREE_STEP_PA_MAX, w)
        fa = est["free_cdeg"]
        if type(fa) is not list or not 2 <= len(fa) <= FREE_KNOTS_MAX:
            raise _Bad("%sfree_cdeg must be a list of 2..%d angles" % (w, FREE_KNOTS_MAX))
        _int_list(fa, "free_cdeg", FREE_CDEG_MIN, FREE_CDEG_MAX, w)
        for i in range(1, len(fa)):
            if abs(fa[i] - fa[i - 1]) > FREE_DIFF_CDEG_MAX:
                raise _Bad("%sfree_cdeg[%d] %d cdeg from its neighbour (at most %d)"
                           % (w, i, fa[i] - fa[i - 1], FREE_DIFF_CDEG_MAX))


def _check_finger(f, n, ver=VERSION):
    where = "finger %d: " % n
    if type(f) is not dict:
        raise _Bad("fingers[%d] must be an object, not %s" % (n - 1, _typename(f)))
    _no_extra(f, FINGER_FIELDS_V2 if ver >= 2 else FINGER_FIELDS, where)
    num = f.get("finger")
    if type(num) is not int or num != n:
        raise _Bad("fingers[%d].finger is %s, expected %d (fingers 1, 2, 3 in order)" % (n - 1, _show(num), n))
    bend = _get_dict(f, "bend", BEND_FIELDS, where)
    r0 = _get_int(bend, "r0_ohm", R_OHM_MIN, R_OHM_MAX, where + "bend.")
    r90 = _get_int(bend, "r90_ohm", R_OHM_MIN, R_OHM_MAX, where + "bend.")
    if r90 - r0 < BEND_SPAN_OHM_MIN:
        raise _Bad("%sbend.r90_ohm %d must exceed bend.r0_ohm %d by at least %d" % (where, r90, r0, BEND_SPAN_OHM_MIN))
    fsr = _get_dict(f, "fsr", FSR_FIELDS, where)
    _get_int(fsr, "mN_per_uS_q8", FSR_GAIN_Q8_MIN, FSR_GAIN_Q8_MAX, where + "fsr.")
    _get_int(fsr, "offset_uS", FSR_OFFSET_US_MIN, FSR_OFFSET_US_MAX, where + "fsr.")
    _check_internal(_get_dict(f, "internal", INTERNAL_FIELDS, where), where + "internal.")
    _get_int(f, "threshold_mN", THRESHOLD_MN_MIN, THRESHOLD_MN_MAX, where)
    if "est" in f:
        _check_est(_get_dict(f, "est", EST_FIELDS, where), where + "est.")
    if "ctl" in f:
        _get_dict(f, "ctl", CTL_FIELDS, where)


def _check(obj, require_checksum):
    if type(obj) is not dict:
        raise _Bad("calibration must be a JSON object, not %s" % _typename(obj))
    if obj.get("schema") != SCHEMA:
        raise _Bad("schema is %s, expected %s" % (_show(obj.get("schema")), SCHEMA))
    ver = obj.get("version")
    if type(ver) is not int:
        raise _Bad("version must be an integer, not %s" % _typename(ver))
    if ver not in VERSIONS:
        raise _Bad("version %s not supported (board supports %s)" % (_show(ver), ", ".join(str(v) for v in VERSIONS)))
    _no_extra(obj, TOP_FIELDS, "")
    _get_text(obj, "board")
    _get_text(obj, "created")
    p = _get_text(obj, "preset")
    if p not in PRESET_NAMES:
        raise _Bad("preset %s unknown (one of %s)" % (_show(p), ", ".join(PRESET_NAMES)))
    _get_int(obj, "divider_ohm", DIVIDER_OHM_MIN, DIVIDER_OHM_MAX, "")
    if "fingers" not in obj:
        raise _Bad("fingers missing")
    fingers = obj["fingers"]
    if type(fingers) is not list or len(fingers) != NFINGERS:
        raise _Bad("fingers must be a list of %d finger objects" % NFINGERS)
    for i in range(NFINGERS):
        _check_finger(fingers[i], i + 1, ver)
    if "checksum" not in obj:
        if require_checksum:
            raise _Bad("checksum missing")
        return
    cs = obj["checksum"]
    if type(cs) is not str or len(cs) != 8:
        raise _Bad("checksum must be 8 lower-case hex digits")
    want = checksum(obj)  # every value was checked above, so canonical() cannot fail here
    if cs != want:
        raise _Bad("checksum mismatch (file says %s, content gives %s): corrupt or edited by hand" % (_show(cs), want))


def validate(obj, require_checksum=True):
    """None if ``obj`` is a valid calibration, else a one-line human reason (never raises).

    Checks: object, schema, version, fields (no unknown, none missing, integers where integers belong;
    a bool is not an integer), every range above, finger numbers 1, 2, 3 in order, len(coef_q6) ==
    degree + 1, fixedpoint.poly_range_ok (evaluation stays inside +-2**30 for every angle), r90 > r0,
    then the checksum (``require_checksum=False`` lets the host validate a body before seal()).
    """
    try:
        _check(obj, require_checksum)
    except _Bad as e:
        return e.args[0]
    except Exception as e:  # defensive: the board must report, not crash at boot
        return "calibration check failed: %s" % _show(e)
    return None


def loads(text):
    """Parse and validate calibration text (str or bytes). Returns (obj, None) or (None, reason); never raises."""
    try:
        if len(text) > MAX_FILE_BYTES:
            return None, "file too large (%d bytes, at most %d)" % (len(text), MAX_FILE_BYTES)
        if not isinstance(text, str):
            try:
                text = bytes(text).decode("utf-8")
            except Exception:
                return None, "not UTF-8 text"
        if not text.strip():
            return None, "file is empty"
        try:
            obj = json.loads(text)
        except Exception as e:
            return None, "not valid JSON, truncated or corrupt (%s)" % _show(str(e))
    except Exception as e:
        return None, "unreadable: %s" % _show(e)
    reason = validate(obj)
    if reason is not None:
        return None, reason
    return obj, None


def migrate(obj):
    """A sealed version-2 copy of a valid version-1 (or 2) calibration: the same numbers, no "est" block, so the
    board runs exactly today's thesis estimator on it until `softhand calibrate` adds the block. ValueError
    with the reason if ``obj`` is not a valid calibration. Host side (allocates)."""
    reason = validate(obj)
    if reason:
        raise ValueError(reason)
    out = json.loads(canonical(obj))
    out["version"] = VERSION
    return seal(out)


def dumps(obj):
    """File text for a sealed calibration: the canonical form plus a final newline."""
    return canonical(obj) + "\n"


# Thesis-like example: 47 kOhm dividers (5.1.1), flex ~30 kOhm flat / ~70 kOhm at 90 deg (3.2.1), FSR gain
# ~12.5 mN/uS (Adafruit fit), degree-4 internal-force curves rising to a few N by 120 deg (5.3, fig. 5.7-5.9),
# contact thresholds 2 N, 0.4 N, 0.6 N (fig. 5.9). Domain -10..130 deg: centre 60 deg, half width 70 deg.
_EXAMPLE_COEFS_MN = (
    (1900, 2100, 700, -250, 150),
    (1500, 1800, 500, -150, 100),
    (1300, 1500, 450, -100, 80),
)


def example_calibration():
    """A sealed, valid calibration with typical thesis values (for tests and docs)."""
    fingers = []
    for i in range(NFINGERS):
        coefs = fixedpoint.quantize_coefs(_EXAMPLE_COEFS_MN[i])
        fingers.append({
            "finger": i + 1,
            "bend": {"r0_ohm": 30000 + 500 * i, "r90_ohm": 70000 - 1000 * i},
            "fsr": {"mN_per_uS_q8": 3200, "offset_uS": 2},
            "internal": {"degree": len(coefs) - 1, "center_cdeg": 6000, "half_cdeg": 7000, "coef_q6": coefs},
            "threshold_mN": (2000, 400, 600)[i],
        })
    return seal({
        "schema": SCHEMA, "version": VERSION,
        "board": "example", "created": "2019-06-01T12:00:00Z", "preset": "plastic_cup",
        "divider_ohm": 47000,
        "fingers": fingers,
    })
