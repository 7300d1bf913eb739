# SPDX-License-Identifier: MIT
"""softhand_shared.protocol on CPython: CRC-16, telemetry encode/decode, command parsing, line assembly,
and hypothesis fuzzing of the two decoders the outside world feeds (issue 7)."""

import binascii
import re
from array import array

import pytest
from hypothesis import given, settings, strategies as st, HealthCheck

from softhand_shared import protocol as pr, teledecode as td, version

FUZZ = settings(max_examples=3000, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


def test_constants_match_design():
    assert pr.PROTOCOL_VERSION == version.PROTOCOL_VERSION == 1 and version.FW_VERSION == "0.1.0"
    assert pr.MAX_LINE == 160
    assert pr.STATE_NAMES[pr.STATE_FAULT] == "FAULT" and len(pr.STATE_NAMES) == 7
    assert pr.STATUS_NAMES[pr.STATUS_NO_OBJECT] == "NO_OBJECT" and len(pr.STATUS_NAMES) == 7
    assert pr.FAULT_NAMES[pr.FAULT_OVERRUN] == "OVERRUN" and pr.FAULT_NAMES[0] == "NONE" and len(pr.FAULT_NAMES) == 13
    assert set(pr.PRESETS) == set(pr.PRESET_NAMES)
    for name, (f1, f2, f3) in pr.PRESETS.items():
        assert f1 + f2 == f3, name  # fingers 1 and 2 oppose finger 3 (thesis 5.8)
    assert pr.PRESETS["plastic_cup"] == (500, 500, 1000) and pr.PRESETS["paper_cup"] == (1000, 1000, 2000)
    assert len(td.TELE_HEAD) == 6 and len(td.TELE_FINGER) == 11 and pr.TELE_NFIELDS == 39
    assert td.tele_index(1, "state") == 6 and td.tele_index(3, "press_raw") == 38
    assert td.tele_index(2, "duty_u16") == pr.TELE_FINGER_BASE + pr.TELE_FINGER_STRIDE + pr.TF_DUTY_U16


@settings(max_examples=300, deadline=None, database=None)
@given(st.binary(max_size=300))
def test_crc16_is_ccitt_false(data):
    # binascii.crc_hqx with init 0xFFFF is CRC-16/CCITT-FALSE: an independent reference
    want = binascii.crc_hqx(data, 0xFFFF)
    buf = bytearray(data + b"trailing")
    for f in (pr.crc16_py, pr.crc16):  # the pure reference (the board's fallback) and the fast path
        assert f(data, len(data)) == want and f(buf, len(data)) == want
        assert f(memoryview(buf), len(data), 0x1D0F) == binascii.crc_hqx(data, 0x1D0F)


def test_crc16_check_value():
    assert pr.crc16(b"123456789", 9) == pr.crc16_py(b"123456789", 9) == 0x29B1
    assert pr.CRC16_IMPL == "binascii"  # CPython uses the C implementation


# ---------------------------------------------------------------------------------------- telemetry
_val = st.integers(-(1 << 30) + 1, (1 << 30) - 1)
_vals = st.lists(_val, min_size=pr.TELE_NFIELDS, max_size=pr.TELE_NFIELDS).map(
    lambda v: [v[0] % td.TELE_SEQ_MOD] + v[1:]
)


@settings(max_examples=800, deadline=None, database=None)
@given(_vals)
def test_encode_decode_round_trip(vals):
    enc = pr.TelemetryEncoder()
    n = enc.encode(array("i", vals))
    line = bytes(enc.buf[:n])
    assert line == enc.encode_bytes(vals)
    # the wire format, independently: T, the fields in plain decimal, *CRC over everything before '*'
    body = "T," + ",".join(str(v) for v in vals)
    assert line == ("%s*%04X\n" % (body, binascii.crc_hqx(body.encode(), 0xFFFF))).encode()
    assert n <= pr.TELE_MAX_LINE
    rec = td.decode_telemetry(line)
    assert td.telemetry_values(rec) == vals
    assert rec["seq"] == vals[0] and rec["preset"] == vals[5]
    assert rec["fingers"][2]["press_raw"] == vals[38]
    assert td.decode_telemetry(line.rstrip(b"\n") + b"\r\n") == rec


def test_encode_seq_wraps_and_values_clamp():
    enc = pr.TelemetryEncoder()
    vals = [0] * pr.TELE_NFIELDS
    vals[0] = td.TELE_SEQ_MOD + 5
    vals[1] = (1 << 31) - 1
    vals[2] = -(1 << 31)
    rec = td.decode_telemetry(enc.encode_bytes(array("i", vals)))
    assert rec["seq"] == 5 and rec["t_ms"] == pr.TELE_VALUE_LIMIT and rec["hand_state"] == -pr.TELE_VALUE_LIMIT
    longest = enc.encode_bytes([td.TELE_SEQ_MOD - 1] + [-pr.TELE_VALUE_LIMIT] * (pr.TELE_NFIELDS - 1))
    assert len(longest) <= pr.TELE_MAX_LINE


def _good_line():
    vals = list(range(pr.TELE_NFIELDS))
    return pr.TelemetryEncoder().encode_bytes(vals)


@pytest.mark.parametrize(
    "mutate,want",
    [
        (lambda l: l.replace(b"T,", b"X,", 1), "not a record"),
        (lambda l: l[:-6] + b"\n", "missing '*'"),
        (lambda l: l[:-2] + b"G\n", "not hex"),
        (lambda l: l.replace(b",5,", b",6,", 1), "checksum mismatch"),
        (lambda l: l[:-6] + b"*00\n", "missing '*'"),
        (lambda l: b"", "not a record"),
        (lambda l: b"T,", "missing '*'"),
    ],
)
def test_decode_rejects(mutate, want):
    with pytest.raises(ValueError, match=re.escape(want)):
        td.decode_telemetry(mutate(_good_line()))


def _sealed(body):
    return b"%s*%04X\n" % (body, binascii.crc_hqx(body, 0xFFFF))


@pytest.mark.parametrize(
    "body,want",
    [
        (b"T," + b",".join(b"1" for _ in range(38)), "38 fields"),
        (b"T," + b",".join(b"1" for _ in range(40)), "40 fields"),
        (b"T," + b",".join([b"1"] * 38 + [b"+1"]), "field 38 is not an integer"),
        (b"T," + b",".join([b"1"] * 38 + [b"1.5"]), "field 38 is not an integer"),
        (b"T," + b",".join([b"1"] * 38 + [b""]), "field 38 is not an integer"),
        (b"T," + b",".join([b"1"] * 38 + [b"-"]), "field 38 is not an integer"),
        (b"T," + b",".join([b"1"] * 38 + [b"12345678901"]), "field 38 is not an integer"),
        (b"T," + b",".join([b"-1"] + [b"1"] * 38), "seq out of range"),
        (b"T," + b",".join([b"16777216"] + [b"1"] * 38), "seq out of range"),
    ],
)
def test_decode_rejects_bad_fields_with_good_crc(body, want):
    with pytest.raises(ValueError, match=want):
        td.decode_telemetry(_sealed(body))


def test_decode_accepts_lower_case_crc_and_memoryview():
    line = _good_line()
    low = line[:-5] + line[-5:-1].lower() + b"\n"
    assert td.decode_telemetry(low) == td.decode_telemetry(memoryview(line)) == td.decode_telemetry(line.decode())


@FUZZ
@given(st.binary(max_size=300) | st.binary(max_size=60).map(lambda b: b"T," + b))
def test_fuzz_decode_telemetry_random_bytes(data):
    try:
        rec = td.decode_telemetry(data)
    except ValueError:
        return
    assert len(td.telemetry_values(rec)) == pr.TELE_NFIELDS  # only a valid record gets here


@settings(max_examples=1500, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(_vals, st.lists(st.tuples(st.integers(0, 600), st.integers(0, 255)), min_size=1, max_size=4), st.booleans())
def test_fuzz_decode_telemetry_corrupted_records(vals, edits, fix_crc):
    """Valid records with bytes replaced/inserted/deleted (a noisy serial line), optionally re-checksummed
    so the field parser itself is fuzzed: ValueError or a correct decode, nothing else."""
    line = bytearray(pr.TelemetryEncoder().encode_bytes(vals))
    for pos, b in edits:
        pos %= len(line) + 1
        kind = b % 3
        if kind == 0 and pos < len(line):
            line[pos] = b
        elif kind == 1:
            line.insert(pos, b)
        elif pos < len(line):
            del line[pos]
    data = bytes(line)
    if fix_crc and b"*" in data:
        data = _sealed(data[: data.rfind(b"*")])
    try:
        rec = td.decode_telemetry(data)
    except ValueError:
        return
    # a corrupted line that still decodes says exactly what its own text says
    fields = data.rstrip(b"\r\n").split(b"*")[0][2:].split(b",")
    assert [int(f) for f in fields] == td.telemetry_values(rec)


def test_decode_never_raises_other_than_valueerror_for_odd_types():
    for x in (None, 5, 3.5, [1, 2], object()):
        with pytest.raises(ValueError):
            td.decode_telemetry(x)
    with pytest.raises(ValueError):
        td.decode_telemetry("T,\udcff")  # unencodable str


# ----------------------------------------------------------------------------------------- commands
@pytest.mark.parametrize(
    "line,name,args",
    [
        (b"hello\n", "hello", []),
        (b"hello\r\n", "hello", []),
        (b"  status  ", "status", []),
        (b"grasp plastic_cup", "grasp", ["plastic_cup"]),
        (b"grasp 500 500 1000\n", "grasp", ["500", "500", "1000"]),
        (b"target 1 2 3", "target", ["1", "2", "3"]),
        (b"tele 100", "tele", ["100"]),
        (b"sweep all 3", "sweep", ["all", "3"]),
        (b"calib begin 1024 0a1b2c3d", "calib", ["begin", "1024", "0a1b2c3d"]),
        (b"calib data " + b"ab" * 64, "calib", ["data", "ab" * 64]),
        (b"calib commit", "calib", ["commit"]),
        ("duty 2 30000", "duty", ["2", "30000"]),
        (b"set kp_u16_per_N 6554", "set", ["kp_u16_per_N", "6554"]),
    ],
)
def test_parse_command_ok(line, name, args):
    assert pr.parse_command(line) == (name, args)


@pytest.mark.parametrize(
    "line,code,cmd,msg",
    [
        (b"", "parse", "?", "empty line"),
        (b"\n", "parse", "?", "empty line"),
        (b"   ", "parse", "?", "empty line"),
        (b"hel\x00lo", "parse", "?", "byte 0x00 at column 4"),
        (b"hello\x03", "parse", "?", "byte 0x03"),
        (b"grasp\tplastic_cup", "parse", "?", "byte 0x09"),
        (b"tele \xff", "parse", "?", "byte 0xff at column 6"),
        (b"hello\nstatus", "parse", "?", "byte 0x0a at column 6"),
        (b"status " + b"x" * 160, "parse", "?", "line too long (167 bytes, at most 160)"),
        (b"grasp  500 500 1000", "parse", "?", "single spaces"),
        (b"frobnicate", "unknown", "?", "unknown command 'frobnicate'"),
        (b"HELLO", "unknown", "?", "unknown command 'HELLO'"),
        (b"hello 1", "arity", "hello", "1 arguments; usage: hello"),
        (b"grasp", "arity", "grasp", "usage: grasp <preset>"),
        (b"grasp 1 2", "arity", "grasp", "2 arguments"),
        (b"grasp 1 2 3 4", "arity", "grasp", "4 arguments"),
        (b"target 1 2", "arity", "target", "usage: target"),
        (b"calib", "arity", "calib", "usage: calib begin"),
        (b"calib flash", "unknown", "calib", "unknown calib sub-command 'flash'"),
        (b"calib begin 12", "arity", "calib", "calib begin takes 2 arguments, got 1"),
        (b"calib commit now", "arity", "calib", "calib commit takes 0 arguments, got 1"),
    ],
)
def test_parse_command_errors(line, code, cmd, msg):
    with pytest.raises(pr.ProtocolError) as ei:
        pr.parse_command(line)
    e = ei.value
    assert (e.code, e.cmd) == (code, cmd) and msg in e.message, e.message
    assert e.code in pr.ERR_CODES


def test_line_of_exactly_max_line_is_accepted():
    pad = b"sweep all " + b"1" * (pr.MAX_LINE - len(b"sweep all "))
    assert len(pad) == pr.MAX_LINE
    assert pr.parse_command(pad + b"\r\n")[0] == "sweep"  # "\r" and "\n" do not count
    with pytest.raises(pr.ProtocolError, match="line too long"):
        pr.parse_command(pad + b"1")


@pytest.mark.parametrize(
    "tok,lo,hi,want",
    [
        ("0", 0, 10, 0),
        ("-0", 0, 10, 0),
        ("007", 0, 10, 7),
        ("-5", -10, 10, -5),
        ("5000", 0, 5000, 5000),
        ("1073741823", 0, (1 << 30) - 1, (1 << 30) - 1),
        ("-1073741823", -(1 << 30) + 1, 0, -(1 << 30) + 1),
    ],
)
def test_parse_int_ok(tok, lo, hi, want):
    assert pr.parse_int(tok, lo, hi, "x") == want


@pytest.mark.parametrize(
    "tok,code",
    [
        ("nan", "parse"),
        ("NaN", "parse"),
        ("inf", "parse"),
        ("-inf", "parse"),
        ("1e3", "parse"),
        ("+5", "parse"),
        ("+-", "parse"),
        ("-", "parse"),
        ("", "parse"),
        ("0x10", "parse"),
        ("1_000", "parse"),
        (" 5", "parse"),
        ("5 ", "parse"),
        ("1.0", "parse"),
        ("٣", "parse"),
        ("12345678901", "parse"),
        ("--1", "parse"),
        ("5001", "range"),
        ("-1", "range"),
        ("9999999999", "range"),
        ("1073741824", "range"),
    ],
)
def test_parse_int_refuses(tok, code):
    with pytest.raises(pr.ProtocolError) as ei:
        pr.parse_int(tok, 0, 5000, "f2_mN")
    assert ei.value.code == code and "f2_mN" in ei.value.message


@settings(max_examples=1500, deadline=None, database=None)
@given(
    st.text(max_size=14) | st.integers(-(10**11), 10**11).map(str) | st.binary(max_size=12),
    st.integers(-(1 << 30) + 1, 0),
    st.integers(0, (1 << 30) - 1),
)
def test_parse_int_grammar(tok, lo, hi):
    """Accepted exactly when the token is -?[0-9]{1,10} (ASCII) and its value is in [lo, hi]."""
    s = tok.decode("latin-1") if isinstance(tok, bytes) else tok
    good = re.fullmatch(r"-?[0-9]{1,10}", s, re.ASCII) is not None
    try:
        v = pr.parse_int(tok, lo, hi, "v")
    except pr.ProtocolError as e:
        assert e.code == ("range" if good else "parse")
        if good:
            assert not lo <= int(s) <= hi
        return
    assert good and v == int(s) and lo <= v <= hi


_cmd_words = st.sampled_from(sorted(pr.COMMANDS) + ["calib begin", "calib data", "calib show", "grasp", "x", ""])
_tokens = st.sampled_from(["1", "-1", "500", "nan", "all", "plastic_cup", "1e3", "", "\x00", "\xff", "0x10"])


@FUZZ
@given(
    st.binary(max_size=200)
    | st.builds(
        lambda w, t, sep: (w + sep + sep.join(t)).encode("utf-8", "surrogatepass"),
        _cmd_words,
        st.lists(_tokens, max_size=5),
        st.sampled_from([" ", "  ", "\r", "\t"]),
    )
)
def test_fuzz_parse_command(data):
    try:
        name, args = pr.parse_command(data)
    except pr.ProtocolError as e:
        assert e.code in pr.ERR_CODES and e.cmd in list(pr.COMMANDS) + ["?"]
        reply = pr.format_err(e.cmd, e.code, e.message)
        assert reply.endswith(b"\n") and reply.count(b"\n") == 1
        assert all(0x20 <= b <= 0x7E for b in reply[:-1]) and len(reply) < 200
        return
    lo, hi = pr.COMMANDS[name]
    assert lo <= len(args) <= hi
    assert all(a and " " not in a and a.isascii() and a.isprintable() for a in args)
    assert len(data.replace(b"\r", b"").rstrip(b"\n")) <= pr.MAX_LINE


def test_parse_command_odd_types():
    for x in (None, 5, ["hello"]):
        with pytest.raises(pr.ProtocolError):
            pr.parse_command(x)


# ---------------------------------------------------------------------------------------- replies
def test_format_replies():
    assert pr.format_ok("hello", '{"proto":1}') == b'OK hello {"proto":1}\n'
    assert pr.format_ok("status", {"a": 1}) == b'OK status {"a": 1}\n'
    assert pr.format_err("?", "parse", "bad\nline\r\x00end") == b"ERR ? parse bad?line??end\n"
    long = pr.format_err("grasp", "range", "x" * 500)
    assert len(long) == len(b"ERR grasp range ") + 120 + len(b"...\n") and long.endswith(b"...\n")
    assert pr.format_err(None, "unknown", "m") == b"ERR ? unknown m\n"
    assert pr.format_event('{"ev":"boot"}') == b'EV {"ev":"boot"}\n'
    assert pr.format_event({"ev": "fault", "why": "caf\u00e9\n"}) == b'EV {"ev": "fault", "why": "caf\\u00e9\\n"}\n'


# ----------------------------------------------------------------------------------------- lines
def test_line_reader_basic():
    r = pr.LineReader()
    assert r.feed(b"hel") == []
    assert r.feed(b"lo\r\nstat") == [b"hello"]
    assert r.feed(b"us\n\n") == [b"status", b""]
    assert len(r.buf) == pr.MAX_LINE + 2


def test_line_reader_overlong_reported_once_then_recovers():
    r = pr.LineReader()
    out = r.feed(b"x" * 1000)
    assert out == []
    out = r.feed(b"y" * 50 + b"\nhello\n")
    assert len(out) == 2 and isinstance(out[0], pr.ProtocolError) and out[1] == b"hello"
    assert out[0].code == "parse" and "line too long" in out[0].message
    exact = b"z" * pr.MAX_LINE
    assert r.feed(exact + b"\n") == [exact]
    assert isinstance(r.feed(exact + b"z\n")[0], pr.ProtocolError)
    # push() raises at the newline that ends the overlong line, exactly once
    for b in b"q" * 300:
        assert r.push(b) is None
    with pytest.raises(pr.ProtocolError):
        r.push(10)
    assert r.push(10) == b""


@settings(max_examples=500, deadline=None, database=None)
@given(st.binary(max_size=600), st.lists(st.integers(1, 50), max_size=30))
def test_line_reader_chunking_does_not_matter(data, cuts):
    """Any split of the byte stream gives the same lines as splitting the whole stream at once."""

    def norm(items):
        return [("ERR" if isinstance(i, pr.ProtocolError) else i) for i in items]

    whole = norm(pr.LineReader().feed(data))
    r = pr.LineReader()
    got = []
    pos = 0
    for c in cuts:
        got += norm(r.feed(data[pos : pos + c]))
        pos += c
    got += norm(r.feed(data[pos:]))
    assert got == whole
    # and it equals the obvious reference
    parts = data.split(b"\n")[:-1]
    ref = [("ERR" if len(p.replace(b"\r", b"")) > pr.MAX_LINE else p.replace(b"\r", b"")) for p in parts]
    assert whole == ref
