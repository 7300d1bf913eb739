# SPDX-License-Identifier: MIT
"""Wire protocol between host and board, exactly DESIGN.md "Wire protocol" (PROTOCOL_VERSION 1).

Host -> board: one printable-ASCII line (0x20..0x7e, ended by "\\n", "\\r" ignored), at most MAX_LINE bytes,
tokens separated by single spaces, integers only. Never 0x03, so Ctrl-C stays the REPL's (mpremote needs it).
Board -> host: ``OK <cmd> <json>``, ``ERR <cmd|?> <code> <message>``, ``EV <json>`` and telemetry records
``T,<6 head fields>,<11 fields per finger x 3>*<CRC-16/CCITT-FALSE, 4 upper-case hex>``.

The board's hot paths (TelemetryEncoder.encode, crc16, LineReader.push on a byte that does not end a line)
allocate nothing; the decoders raise only ValueError / ProtocolError whatever bytes they get (fuzzed).
Runs unchanged on MicroPython and CPython.
"""
from array import array

from . import const

PROTOCOL_VERSION = 1
MAX_LINE = 160  # bytes of one host -> board line, without "\r" and "\n"

# Finger and hand states (DESIGN); the switching controller of thesis fig. 4.9/4.10 plus SWEEP and MANUAL.
STATE_IDLE = 0
STATE_APPROACH = 1
STATE_FORCE = 2
STATE_RELEASE = 3
STATE_FAULT = 4
STATE_SWEEP = 5
STATE_MANUAL = 6
STATE_NAMES = ("IDLE", "APPROACH", "FORCE", "RELEASE", "FAULT", "SWEEP", "MANUAL")

# Object-detection status, in the spirit of Robotiq's gOBJ.
STATUS_IDLE = 0
STATUS_MOVING = 1
STATUS_CONTACT = 2
STATUS_HOLDING = 3
STATUS_NO_OBJECT = 4
STATUS_LOST = 5
STATUS_FAULT = 6
STATUS_NAMES = ("IDLE", "MOVING", "CONTACT", "HOLDING", "NO_OBJECT", "LOST", "FAULT")
# Which contact detector declared contact (board/softhand_fw/contact.py FIRED_*; `status` "detector", the
# state event's "det"): none yet, the thesis threshold (det 0), the angle band's threshold or the CUSUM (det 1).
DETECTOR_NAMES = ("none", "threshold", "band", "cusum")

FAULT_NONE = 0
FAULT_MAX_DUTY = 1
FAULT_INFLATION_TIME = 2
FAULT_FORCE_CEILING = 3
FAULT_PRESSURE = 4
FAULT_ADC_RAIL = 5
FAULT_CALIB = 6
FAULT_WATCHDOG = 7
FAULT_LEAK = 8
FAULT_STUCK_VALVE = 9
FAULT_SENSOR_STUCK = 10
FAULT_NOISE = 11
FAULT_OVERRUN = 12
FAULT_NAMES = ("NONE", "MAX_DUTY", "INFLATION_TIME", "FORCE_CEILING", "PRESSURE", "ADC_RAIL", "CALIB",
               "WATCHDOG", "LEAK", "STUCK_VALVE", "SENSOR_STUCK", "NOISE", "OVERRUN")

# Grasp presets, targets per finger in mN, all with F1 + F2 = F3 (fingers 1, 2 face finger 3; thesis 5.8:
# the best plastic-cup and paper-cup levels of tables 5.1/5.2; eggs never broke at any level the hand makes).
# "auto" (issue 16, the button's default): approach with its targets (the lowest cup level, a probe), then the
# board classifies the object (board softhand_fw/classify.py) and sets that class's targets. Appended last so
# the other presets keep their telemetry index.
PRESET_NAMES = ("plastic_cup", "paper_cup", "eggshell", "auto")
PRESETS = {"plastic_cup": (500, 500, 1000), "paper_cup": (1000, 1000, 2000), "eggshell": (1000, 1000, 2000),
           "auto": (400, 400, 800)}
PRESET_AUTO = 3
# The auto grasp's object classes (status "object", EV "object"; board softhand_fw/classify.py)
OBJECT_CLASS_NAMES = ("none", "unknown", "rigid", "soft", "crushable")
PRESET_CUSTOM = -1  # telemetry preset index when the targets were given as numbers

# ERR codes
ERR_PARSE = "parse"
ERR_UNKNOWN = "unknown"
ERR_ARITY = "arity"
ERR_RANGE = "range"
ERR_STATE = "state"
ERR_CALIB = "calib"
ERR_BUSY = "busy"
ERR_IO = "io"
ERR_CODES = (ERR_PARSE, ERR_UNKNOWN, ERR_ARITY, ERR_RANGE, ERR_STATE, ERR_CALIB, ERR_BUSY, ERR_IO)

# Command -> (min_args, max_args). grasp takes 1 (a preset) or 3 (forces), never 2; calib's first
# argument is a sub-command whose own arity is in CALIB_COMMANDS.
COMMANDS = {
    "hello": (0, 0), "status": (0, 0), "grasp": (1, 3), "target": (3, 3), "release": (0, 0),
    "clear": (0, 0), "tele": (1, 1), "set": (2, 2), "get": (1, 1), "params": (0, 0), "sweep": (2, 2),
    "raw": (0, 0), "duty": (2, 2), "vent": (0, 0), "calib": (1, 3), "presets": (0, 5),
}
CALIB_COMMANDS = {"begin": (2, 2), "data": (1, 1), "commit": (0, 0), "abort": (0, 0), "show": (0, 0)}
CALIB_DATA_MAX_HEX = 128  # hex characters per "calib data" line
USAGE = {
    "hello": "hello", "status": "status", "grasp": "grasp <preset> | grasp <f1_mN> <f2_mN> <f3_mN>",
    "target": "target <f1_mN> <f2_mN> <f3_mN>", "release": "release", "clear": "clear", "tele": "tele <hz>",
    "set": "set <key> <int>", "get": "get <key>", "params": "params", "sweep": "sweep <1|2|3|all> <cycles>",
    "raw": "raw", "duty": "duty <finger> <u16>", "vent": "vent",
    "calib": "calib begin <nbytes> <crc32hex> | calib data <hex> | calib commit | calib abort | calib show",
    "presets": "presets [list] | presets add <name> <f1_mN> <f2_mN> <f3_mN> | presets rm <name>",
}

# Telemetry record layout.
# (field names, wire order: softhand_shared.teledecode.TELE_HEAD / TELE_FINGER; host side only)
TELE_NFIELDS = 6 + 3 * 11
# Indices into the vals array the board fills: head field h at TH_<h>; finger n (1..3) field f at
# TELE_FINGER_BASE + (n - 1) * TELE_FINGER_STRIDE + TF_<f>.
TH_SEQ = 0
TH_T_MS = 1
TH_HAND_STATE = 2
TH_FAULT_CODE = 3
TH_FAULT_FINGER = 4
TH_PRESET = 5
TELE_FINGER_BASE = 6
TELE_FINGER_STRIDE = 11
TF_STATE = 0
TF_STATUS = 1
TF_ANGLE_CDEG = 2
TF_FM_MN = 3
TF_FI_MN = 4
TF_FC_MN = 5
TF_TARGET_MN = 6
TF_DUTY_U16 = 7
TF_BEND_RAW = 8
TF_FORCE_RAW = 9
TF_PRESS_RAW = 10
TELE_VALUE_LIMIT = (1 << 30) - 1  # encoder clamps every value to +-this (the 32-bit small-int range)
# Longest record: "T" + 39 * ",-1073741823" + "*XXXX\n"
TELE_MAX_LINE = 1 + TELE_NFIELDS * 12 + 6

_T = const(0x54)
_COMMA = const(0x2C)
_MINUS = const(0x2D)
_STAR = const(0x2A)
_NL = const(0x0A)
_CR = const(0x0D)
_ZERO = const(0x30)
_VLIM = const((1 << 30) - 1)
_HEX = b"0123456789ABCDEF"


# ------------------------------------------------------------------------------------------ CRC-16
def _make_crc16_table():
    t = array("H", [0] * 256)
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
            c &= 0xFFFF
        t[i] = c
    return t


_CRC16_T = _make_crc16_table()


def crc16_py(buf, n, crc=0xFFFF):
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of buf[0:n], pure Python.

    The reference implementation (crc16 below may be a faster equivalent). buf: bytes, bytearray or
    memoryview; n <= len(buf). "123456789" gives 0x29B1. Allocation-free (256-entry table in an
    array('H'); every intermediate below 2**24).
    """
    t = _CRC16_T
    for i in range(n):
        # (crc >> 8) ^ byte is already < 256: no mask needed
        crc = ((crc << 8) & 0xFF00) ^ t[(crc >> 8) ^ buf[i]]
    return crc


crc16 = crc16_py
CRC16_IMPL = "python"
try:
    from binascii import crc_hqx as _crc_hqx  # CPython: the same CRC in C (MicroPython's binascii lacks it)

    def crc16(buf, n, crc=0xFFFF):
        """CRC-16/CCITT-FALSE of buf[0:n] (see crc16_py); here binascii.crc_hqx."""
        return _crc_hqx(memoryview(buf)[:n], crc)
    CRC16_IMPL = "binascii"
except ImportError:
    try:
        from ._native import crc16_ccitt as _crc16_viper

        def crc16(buf, n, crc=0xFFFF):
            """CRC-16/CCITT-FALSE of buf[0:n] (see crc16_py); here viper machine code, allocation-free."""
            return _crc16_viper(buf, n, crc, _CRC16_T)
        CRC16_IMPL = "viper"
    except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
        pass  # no native emitter on this port: keep crc16_py


# --------------------------------------------------------------------------------------- telemetry
_D2 = b"".join([b"%02d" % i for i in range(100)])  # "000102...99": two digits per division
_tele_viper = None
try:
    from ._native import tele_encode as _tele_viper
except (ImportError, AttributeError, SyntaxError, NotImplementedError, ValueError, MemoryError):
    pass  # no native emitter (CircuitPython, CPython): TelemetryEncoder.encode_py
TELE_IMPL = "python" if _tele_viper is None else "viper"


class TelemetryEncoder:
    """Builds telemetry records in a preallocated buffer; encode() allocates nothing.

    Usage on the board: ``n = enc.encode(vals); uart.write(enc.buf, n)`` (or ``stream.write(buf, n)``).
    """

    def __init__(self):
        self.buf = bytearray(TELE_MAX_LINE)

    def encode(self, vals):
        """Write ``T,...*XXXX\\n`` for vals (array('i') or list of TELE_NFIELDS ints) into self.buf.

        Returns the record's length in bytes. vals[TH_SEQ] is taken modulo 2**24; every value is clamped to
        +-(2**30 - 1). Values in mN, cdeg, u16 as named in teledecode.TELE_HEAD / TELE_FINGER; press_raw -1 = no sensor.
        An array('i') goes through the viper encoder where the port has one (_native.tele_encode, ~20x
        faster on a Cortex-M0); anything else, or a port without viper, through encode_py, the reference.
        """
        if _tele_viper is not None and type(vals) is array:
            return _tele_viper(self.buf, vals, TELE_NFIELDS, _D2, _CRC16_T)
        return self.encode_py(vals)

    def encode_py(self, vals):
        """encode() in pure Python: the reference implementation (the fallback where there is no viper)."""
        buf = self.buf
        d = _D2
        buf[0] = _T
        pos = 1
        # Hand-rolled decimal writer (str() allocates), inlined: 39 calls per record would cost about a
        # third of the encoder's time. Digit count by comparisons, digits two at a time from _D2.
        for i in range(TELE_NFIELDS):
            buf[pos] = _COMMA
            pos += 1
            v = vals[i]
            if i == 0:
                v &= 0xFFFFFF
            elif v > _VLIM:
                v = _VLIM
            elif v < -_VLIM:
                v = -_VLIM
            if v < 0:
                buf[pos] = _MINUS
                pos += 1
                v = -v
            if v < 10:
                buf[pos] = _ZERO + v
                pos += 1
                continue
            if v < 100:
                nd = 2
            elif v < 10000:
                nd = 3 if v < 1000 else 4
            elif v < 1000000:
                nd = 5 if v < 100000 else 6
            elif v < 100000000:
                nd = 7 if v < 10000000 else 8
            else:
                nd = 9 if v < 1000000000 else 10
            j = pos + nd - 1
            pos += nd
            while v >= 100:
                r = (v % 100) << 1
                v //= 100
                buf[j] = d[r + 1]
                buf[j - 1] = d[r]
                j -= 2
            if v >= 10:
                r = v << 1
                buf[j] = d[r + 1]
                buf[j - 1] = d[r]
            else:
                buf[j] = _ZERO + v
        c = crc16(buf, pos)
        h = _HEX
        buf[pos] = _STAR
        buf[pos + 1] = h[c >> 12]
        buf[pos + 2] = h[(c >> 8) & 15]
        buf[pos + 3] = h[(c >> 4) & 15]
        buf[pos + 4] = h[c & 15]
        buf[pos + 5] = _NL
        return pos + 6

    def encode_bytes(self, vals):
        """encode() and return the record as a new bytes object (host/tests convenience; allocates)."""
        n = self.encode(vals)
        return bytes(self.buf[:n])


# ---------------------------------------------------------------------------------------- commands
class ProtocolError(Exception):
    """A refused host line. ``code`` is one of ERR_CODES, ``message`` one printable line, ``cmd`` the
    command name if it was recognised, else "?" (what the ERR reply names)."""

    def __init__(self, code, message, cmd="?"):
        super().__init__(code, message)
        self.code = code
        self.message = message
        self.cmd = cmd

    def __str__(self):
        return "%s: %s" % (self.code, self.message)


def _printable(s, limit=120):
    # One printable-ASCII line from any str/bytes: other characters become "?", cut to ``limit``.
    if isinstance(s, (bytes, bytearray, memoryview)):
        s = "".join([chr(c) if 0x20 <= c <= 0x7E else "?" for c in bytes(s)])
    elif not isinstance(s, str):
        s = str(s)
    if len(s) <= limit:  # common case, already clean: no per-character list (a 128 KB board heap)
        for ch in s:
            if not (" " <= ch <= "~"):
                break
        else:
            return s
    r = []
    for ch in s:
        if len(r) >= limit:
            r.append("...")
            break
        r.append(ch if " " <= ch <= "~" else "?")
    return "".join(r)


def parse_int(tok, lo, hi, what="value"):
    """Parse a decimal integer token: optional "-" then 1..10 digits, nothing else ("+5", "0x10", "1e3",
    "nan", "inf", " 5", "1_000" are all refused). Returns lo <= v <= hi, else raises
    ProtocolError("parse", ...) for a malformed token or ProtocolError("range", ...) for a value outside
    [lo, hi]. ``what`` names the argument in the message. Never forms an int beyond 2**30."""
    if not isinstance(tok, str):
        tok = _printable(tok, 40)
    n = len(tok)
    neg = n > 0 and tok[0] == "-"
    i = 1 if neg else 0
    if n - i < 1 or n - i > 10:
        raise ProtocolError(ERR_PARSE, "%s %r is not an integer (optional '-' and 1 to 10 digits)"
                            % (what, _printable(tok, 16)))
    v = 0
    too_big = False
    while i < n:
        c = ord(tok[i]) - 0x30
        if c < 0 or c > 9:
            raise ProtocolError(ERR_PARSE, "%s %r is not an integer (digits only)" % (what, _printable(tok, 16)))
        if not too_big:
            if v > (_VLIM - c) // 10:
                too_big = True
            else:
                v = v * 10 + c
        i += 1
    if neg:
        v = -v
    if too_big or v < lo or v > hi:
        raise ProtocolError(ERR_RANGE, "%s %s out of range %d..%d" % (what, tok, lo, hi))
    return v


def parse_command(line):
    """Split one host line (bytes or str, with or without its "\\n") into (name, [args as str]).

    Checks, in order: printable ASCII only ("\\r" ignored), at most MAX_LINE bytes, not empty, single
    spaces between tokens (leading/trailing spaces are dropped), a known command (and calib sub-command),
    the number of arguments. Raises ProtocolError with code "parse", "unknown" or "arity"; numbers are
    checked later with parse_int, by the handler that knows their ranges.
    """
    if isinstance(line, str):
        line = line.encode("utf-8")
    elif not isinstance(line, (bytes, bytearray, memoryview)):
        raise ProtocolError(ERR_PARSE, "expected a line of bytes")
    b = bytes(line)
    n = len(b)
    if n and b[n - 1] == _NL:
        n -= 1
    kept = 0
    for i in range(n):
        c = b[i]
        if c == _CR:
            continue
        if c < 0x20 or c > 0x7E:
            raise ProtocolError(ERR_PARSE, "byte 0x%02x at column %d not allowed (printable ASCII only)" % (c, i + 1))
        kept += 1
    if kept > MAX_LINE:
        raise ProtocolError(ERR_PARSE, "line too long (%d bytes, at most %d)" % (kept, MAX_LINE))
    text = b[:n].replace(b"\r", b"").decode("ascii").strip(" ")
    if not text:
        raise ProtocolError(ERR_PARSE, "empty line")
    toks = text.split(" ")
    for t in toks:
        if not t:
            raise ProtocolError(ERR_PARSE, "separate tokens by single spaces")
    name = toks[0]
    if name not in COMMANDS:
        raise ProtocolError(ERR_UNKNOWN, "unknown command %r (try hello)" % _printable(name, 16))
    args = toks[1:]
    lo, hi = COMMANDS[name]
    na = len(args)
    if na < lo or na > hi or (name == "grasp" and na == 2):
        raise ProtocolError(ERR_ARITY, "%d arguments; usage: %s" % (na, USAGE[name]), name)
    if name == "calib":
        sub = args[0]
        if sub not in CALIB_COMMANDS:
            raise ProtocolError(ERR_UNKNOWN, "unknown calib sub-command %r; usage: %s"
                                % (_printable(sub, 16), USAGE["calib"]), name)
        lo, hi = CALIB_COMMANDS[sub]
        if not lo <= na - 1 <= hi:
            raise ProtocolError(ERR_ARITY, "calib %s takes %d arguments, got %d" % (sub, lo, na - 1), name)
    return name, args


def _text(v):
    if isinstance(v, str):
        return v
    if isinstance(v, (bytes, bytearray)):
        return _printable(v, 1 << 30)
    import json
    return json.dumps(v)


def format_ok(cmd, json_text):
    """b"OK <cmd> <json>\\n". json_text: JSON object text (a dict/list is dumped with json.dumps);
    any character outside printable ASCII becomes "?" so the reply stays one line."""
    return ("OK %s %s\n" % (_printable(cmd, 16), _printable(_text(json_text), 1 << 30))).encode()


def format_err(cmd, code, message):
    """b"ERR <cmd|?> <code> <message>\\n", message made one printable-ASCII line of at most 120 chars."""
    return ("ERR %s %s %s\n" % (_printable(cmd or "?", 16), _printable(code, 16),
                                _printable(message, 120))).encode()


def format_event(json_text):
    """b"EV <json>\\n" for an asynchronous event (state change, fault, button, sweep done, boot)."""
    return ("EV %s\n" % _printable(_text(json_text), 1 << 30)).encode()


class LineReader:
    """Assembles host lines from serial bytes in a preallocated buffer (MAX_LINE + 2 bytes).

    push(byte) per byte: returns None until "\\n" completes a line, then the line (bytes, without "\\n" and
    without any "\\r"). A line longer than MAX_LINE is discarded up to its "\\n" and reported once, at that
    "\\n", by raising ProtocolError("parse", "line too long"): the reply stays in step with the input.
    Allocation-free except for the bytes object of a completed line.
    """

    def __init__(self, max_line=MAX_LINE):
        self.buf = bytearray(max_line + 2)
        self.max_line = max_line
        self.n = 0
        self.over = False

    def push(self, b):
        """Feed one byte (int 0..255); see the class docstring."""
        if b == _NL:
            n = self.n
            self.n = 0
            if self.over:
                self.over = False
                raise ProtocolError(ERR_PARSE, "line too long (more than %d bytes)" % self.max_line)
            return bytes(self.buf[:n])
        if b == _CR or self.over:
            return None
        if self.n >= self.max_line:
            self.over = True
            return None
        self.buf[self.n] = b
        self.n += 1
        return None

    def feed(self, data):
        """Feed bytes; returns a list with one item per completed line: the line's bytes, or a
        ProtocolError instance (not raised) for an overlong line. Empty list when nothing completed."""
        out = []
        for b in data:
            try:
                line = self.push(b)
            except ProtocolError as e:
                out.append(e)
                continue
            if line is not None:
                out.append(line)
        return out

    def reset(self):
        """Drop any partial line (e.g. after a soft reset of the link)."""
        self.n = 0
        self.over = False
