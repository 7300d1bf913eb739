# SPDX-License-Identifier: MIT
"""softhand_shared on the real MicroPython VM: allocation-free hot paths under heap_lock, and byte-for-byte
agreement with CPython (canonical text, checksums, CRCs, telemetry, command parsing, calibration reasons)."""

import binascii
import copy
import json
import random
from array import array

import pytest

from softhand_shared import calib, fixedpoint as fp, protocol as pr, teledecode as td
from vmrun import run_vm, vm_available

pytestmark = [pytest.mark.vm, pytest.mark.skipif(not vm_available(), reason="MicroPython VM not installed")]

# An adversarial degree-10 set right at poly_range_ok's edge and a realistic degree-4 one.
_EDGE10 = [(-1) ** k * ((fp.SMALL_INT_LIMIT - fp.HALF_LIMIT - 200) // 11) for k in range(11)]
_REAL4 = calib.example_calibration()["fingers"][0]["internal"]["coef_q6"]


def _hot_loop_expected():
    s = 0
    for i in range(10000):
        a = i * 7 - 25000
        s += fp.eval_poly_mN(_EDGE10, 10, a, 0, calib.HALF_CDEG_MAX)
        s += fp.eval_poly_mN(_REAL4, 4, a, 6000, 7000)
    return s


def test_vm_hot_paths_allocate_nothing():
    """10,000 iterations of eval_poly_mN (array('i') and list), TelemetryEncoder.encode, crc16 and
    LineReader.push inside micropython.heap_lock(); a deliberate allocation first proves the lock bites."""
    assert fp.poly_range_ok(_EDGE10, 10)
    code = """
import micropython, gc
from array import array
from softhand_shared import fixedpoint as fp, protocol as pr
edge = array('i', %r)
real = %r
enc = pr.TelemetryEncoder()
vals = array('i', [0] * pr.TELE_NFIELDS)
for k in range(pr.TELE_NFIELDS):
    vals[k] = (k * 2654435761) %% 2000001 - 1000000
rd = pr.LineReader()
micropython.heap_lock()
try:
    junk = [1, 2, 3]
    control = 'no-alloc-detected'
except MemoryError:
    control = 'alloc-detected'
micropython.heap_unlock()
def hot():
    # locals only: a new module global would grow the globals dict, an allocation of the test itself
    failed = None
    s = 0
    n = 0
    c = 0
    i = 0
    gc.collect()
    before = gc.mem_alloc()
    micropython.heap_lock()
    try:
        while i < 10000:
            a = i * 7 - 25000
            s += fp.eval_poly_mN(edge, 10, a, 0, %d)
            s += fp.eval_poly_mN(real, 4, a, 6000, 7000)
            vals[0] = i
            vals[9] = a
            n = enc.encode(vals)
            c ^= pr.crc16(enc.buf, n) ^ pr.crc16_py(enc.buf, n)
            rd.push(65 + (i & 15))
            i += 1
    except MemoryError:
        failed = i
    micropython.heap_unlock()
    grew = gc.mem_alloc() - before
    return failed, s, n, c, grew

failed, s, n, c, grew = hot()
print(control, failed, s, n, c, grew)
print(bytes(enc.buf[:n]).decode())
""" % (_EDGE10, _REAL4, calib.HALF_CDEG_MAX)
    out = run_vm(code, timeout=60).split("\n")
    control, failed, s, n, c, grew = out[0].split()
    assert control == "alloc-detected"  # the check can fail
    assert failed == "None", "allocation in the hot path at iteration %s" % failed
    assert int(grew) == 0
    assert int(s) == _hot_loop_expected()  # same integers as CPython
    # the last record is byte-identical to CPython's encoder with the same values
    vals = array("i", [(k * 2654435761) % 2000001 - 1000000 for k in range(pr.TELE_NFIELDS)])
    vals[0], vals[9] = 9999, 9999 * 7 - 25000
    assert (out[1] + "\n").encode() == pr.TelemetryEncoder().encode_bytes(vals)
    assert int(n) == len(out[1]) + 1
    assert int(c) == 0  # viper crc16 == pure crc16_py on every record


def test_vm_crc16_viper_matches_reference():
    rnd = random.Random(11)
    blobs = [bytes(rnd.getrandbits(8) for _ in range(n)) for n in (0, 1, 2, 9, 64, 200, 475)]
    code = """
import binascii
from softhand_shared import protocol as pr
print(pr.CRC16_IMPL)
for h in %r:
    b = binascii.unhexlify(h)
    print(pr.crc16(b, len(b)), pr.crc16_py(b, len(b)), pr.crc16(bytearray(b), len(b) // 2, 0x1D0F))
""" % [b.hex() for b in blobs]
    out = run_vm(code, timeout=60).rstrip("\n").split("\n")
    assert out[0] == "viper"
    want = [
        "%d %d %d"
        % (binascii.crc_hqx(b, 0xFFFF), binascii.crc_hqx(b, 0xFFFF), binascii.crc_hqx(b[: len(b) // 2], 0x1D0F))
        for b in blobs
    ]
    assert out[1:] == want


def _json_objects():
    rnd = random.Random(42)
    objs = [calib.example_calibration()]
    words = [
        "a",
        "B",
        "z9",
        "key_with_underscore",
        "\u00e9t\u00e9",
        "\u65e5\u672c",
        '"q"',
        "back\\slash",
        "tab\tnl\n",
        "\x00\x1f\x7f",
        "\U0001f600",
        "",
        "T",
        "t",
    ]

    def val(depth):
        r = rnd.random()
        if depth > 3 or r < 0.4:
            return rnd.choice([None, True, False, 0, -1, rnd.randint(-(1 << 40), 1 << 40), rnd.choice(words)])
        if r < 0.7:
            return [val(depth + 1) for _ in range(rnd.randint(0, 4))]
        return {rnd.choice(words) + str(rnd.randint(0, 30)): val(depth + 1) for _ in range(rnd.randint(0, 8))}

    for _ in range(60):
        objs.append({"k%02d" % rnd.randint(0, 99): val(0) for _ in range(rnd.randint(1, 20))})
    return objs


def test_vm_canonical_checksum_crc32_identical(tmp_path):
    objs = _json_objects()
    blobs = [bytes(random.Random(n).getrandbits(8) for _ in range(n)) for n in (0, 1, 7, 100, 1000)]
    src = tmp_path / "objs.json"
    src.write_text(json.dumps({"objs": objs, "blobs": [b.hex() for b in blobs]}))
    code = """
import json, binascii
from softhand_shared import calib
d = json.loads(open(%r).read())
for o in d['objs']:
    t = calib.canonical(o)
    print(t)
    print(calib.checksum(o), calib.crc32(t), calib.validate(o))
for h in d['blobs']:
    b = binascii.unhexlify(h)
    print(calib.crc32(b), calib.crc32(b, 12345), calib.crc32_hex(b))
""" % str(src)
    out = run_vm(code, heapsize="8m", timeout=60).rstrip("\n").split("\n")
    want = []
    for o in json.loads(src.read_text())["objs"]:
        t = calib.canonical(o)
        want += [t, "%s %d %s" % (calib.checksum(o), binascii.crc32(t.encode()), calib.validate(o))]
    for b in blobs:
        want.append("%d %d %08x" % (binascii.crc32(b), binascii.crc32(b, 12345), binascii.crc32(b)))
    assert out == want
    assert "None" in out[1]  # the example calibration validates on the VM


def test_vm_calibration_reasons_identical(tmp_path):
    """Bad calibration files (truncated at every byte, wrong version/checksum/ranges, over-range polynomial):
    the VM refuses each, never raises, and gives the same one-line reason as CPython."""
    good = calib.dumps(calib.example_calibration())
    texts = [good[:n] for n in range(0, len(good), 3)] + [good]
    ex = calib.example_calibration()
    for path, value in [
        (("version",), 3),
        (("fingers", 1, "internal", "degree"), 12),
        (("fingers", 0, "internal", "coef_q6"), [fp.COEF_LIMIT // 2] * 5),
        (("fingers", 2, "threshold_mN"), 9000),
        (("fingers", 0, "bend", "r90_ohm"), 100),
        (("fingers", 1, "internal", "coef_q6", 2), True),
        (("divider_ohm",), "47k"),
        (("fingers", 0, "finger"), 3),
        (("extra",), 1),
        (("fingers", 2, "internal", "coef_q6", 0), 2.5),
    ]:
        o = copy.deepcopy(ex)
        d = o
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value
        try:
            o = calib.seal(o)
        except ValueError:
            pass
        texts.append(json.dumps(o))
    texts.append(json.dumps(dict(ex, checksum="deadbeef")))
    texts += ["", "[]", "{}", "null", "1" * 50, "[" * 500, '{"schema": "softhand-calib", "version": 2}']
    src = tmp_path / "texts.json"
    src.write_text(json.dumps(texts))
    code = """
import json
from softhand_shared import calib
for t in json.loads(open(%r).read()):
    try:
        obj, reason = calib.loads(t)
        print('ok' if obj is not None else 'refused', reason)
    except Exception as e:
        print('RAISED', repr(e))
""" % str(src)
    out = run_vm(code, heapsize="8m", timeout=60).rstrip("\n").split("\n")
    assert len(out) == len(texts)
    for t, line in zip(texts, out):
        obj, reason = calib.loads(t)
        status, vm_reason = line.split(" ", 1)
        assert status == ("ok" if obj is not None else "refused"), (t[:60], line)
        if reason is not None and reason.startswith("not valid JSON"):
            assert vm_reason.startswith("not valid JSON")  # parser messages differ between implementations
        else:
            assert vm_reason == str(reason), t[:80]
    i_good = texts.index(good)
    assert out[i_good].startswith("ok") and sum(l.startswith("ok") for l in out) == 1


def _random_lines(n, seed):
    rnd = random.Random(seed)
    words = sorted(pr.COMMANDS) + ["calib begin", "calib data", "calib commit", "calib bogus", "nope"]
    toks = [
        "0",
        "-1",
        "500",
        "5000",
        "5001",
        "nan",
        "inf",
        "1e3",
        "+5",
        "0x10",
        "12345678901",
        "all",
        "plastic_cup",
        "-",
        "'",
        '"',
        "\\",
    ]
    lines = []
    for i in range(n):
        r = rnd.random()
        if r < 0.4:  # random bytes, any value, any length up to 200
            lines.append(bytes(rnd.getrandbits(8) for _ in range(rnd.randint(0, 200))))
        elif r < 0.5:
            lines.append(b"x" * rnd.randint(150, 170))
        else:
            parts = [rnd.choice(words)] + [rnd.choice(toks) for _ in range(rnd.randint(0, 4))]
            line = rnd.choice([" ", "  "]).join(parts).encode()
            if rnd.random() < 0.2:
                p = rnd.randint(0, len(line))
                line = line[:p] + bytes([rnd.getrandbits(8)]) + line[p:]
            lines.append(line + rnd.choice([b"", b"\n", b"\r\n"]))
    return lines


_PARSE_CODE = """
import binascii
from softhand_shared import protocol as pr

def describe(line):
    try:
        name, args = pr.parse_command(line)
    except pr.ProtocolError as e:
        return 'ERR %s %s %s' % (e.cmd, e.code, e.message)
    vals = []
    for a in args:
        try:
            vals.append(str(pr.parse_int(a, 0, 5000, 'f_mN')))
        except pr.ProtocolError as e:
            vals.append(e.code + ':' + e.message)
    return 'OK %s %s | %s' % (name, ' '.join(args), ' / '.join(vals))
"""


def test_vm_parse_command_random_bytes_fuzz(tmp_path):
    """2,000 random and near-miss lines through the VM's parser: only ProtocolError, and exactly the
    CPython result (name, args, parse_int outcome, or error code and message) for every line."""
    lines = _random_lines(2000, 7)
    src = tmp_path / "lines.txt"
    src.write_text("\n".join(l.hex() for l in lines))
    code = (
        _PARSE_CODE
        + """
n_err = 0
for h in open(%r).read().split('\\n'):
    d = describe(binascii.unhexlify(h))
    n_err += d.startswith('ERR')
    print(d)
print('errors', n_err)
"""
        % str(src)
    )
    out = run_vm(code, heapsize="8m", timeout=60).rstrip("\n").split("\n")
    ns = {}
    exec(_PARSE_CODE, ns)
    want = [ns["describe"](l) for l in lines]
    assert out[:-1] == want
    n_err = int(out[-1].split()[1])
    assert 0 < n_err < len(lines)  # both outcomes exercised


def test_vm_line_reader_and_telemetry_decode(tmp_path):
    rnd = random.Random(3)
    stream = b"".join(
        rnd.choice([b"hello\n", b"status\r\n", b"x" * 300 + b"\n", bytes(rnd.getrandbits(8) for _ in range(20)), b"\n"])
        for _ in range(200)
    )
    recs = [
        pr.TelemetryEncoder().encode_bytes(
            [rnd.randrange(1 << 24)] + [rnd.randint(-(1 << 30) + 1, (1 << 30) - 1) for _ in range(38)]
        )
        for _ in range(50)
    ]
    bad = [r[:-3] + b"0\n" for r in recs[:10]] + [r.replace(b",", b";", 1) for r in recs[:10]]
    src = tmp_path / "s.json"
    src.write_text(json.dumps({"stream": stream.hex(), "recs": [r.hex() for r in recs + bad]}))
    code = """
import json, binascii
from softhand_shared import protocol as pr, teledecode as td
d = json.loads(open(%r).read())
rd = pr.LineReader()
s = binascii.unhexlify(d['stream'])
i = 0
while i < len(s):
    for item in rd.feed(s[i:i + 37]):
        print('E' if isinstance(item, pr.ProtocolError) else item.hex())
    i += 37
for h in d['recs']:
    try:
        r = td.decode_telemetry(binascii.unhexlify(h))
        print('R', ','.join([str(v) for v in [r[k] for k in td.TELE_HEAD]] + [str(f[k]) for f in r['fingers'] for k in td.TELE_FINGER]))
    except ValueError as e:
        print('V', e)
""" % str(src)
    out = run_vm(code, heapsize="8m", timeout=60).rstrip("\n").split("\n")
    want = ["E" if isinstance(i, pr.ProtocolError) else i.hex() for i in pr.LineReader().feed(stream)]
    for r in recs + bad:
        try:
            want.append("R " + ",".join(str(v) for v in td.telemetry_values(td.decode_telemetry(r))))
        except ValueError as e:
            want.append("V %s" % e)
    assert out == want
    assert sum(l.startswith("R ") for l in out) == 50 and sum(l.startswith("V ") for l in out) == 20


def test_vm_eval_poly_identical_to_cpython(tmp_path):
    """300 random accepted polynomials (degrees 1..10, coefficients up to the poly_range_ok edge) at 40
    angles each, in and beyond the domain: the VM returns exactly the CPython integers."""
    rnd = random.Random(5)
    cases = []
    while len(cases) < 300:
        deg = rnd.randint(1, fp.MAX_DEGREE)
        mag = rnd.choice([1 << 10, 1 << 18, 1 << 24, fp.SMALL_INT_LIMIT // 12])
        q = [rnd.randint(-mag, mag) for _ in range(deg + 1)]
        if not fp.poly_range_ok(q, deg):
            continue
        half = rnd.randint(calib.HALF_CDEG_MIN, calib.HALF_CDEG_MAX)
        center = rnd.randint(calib.CENTER_CDEG_MIN, calib.CENTER_CDEG_MAX)
        angles = [rnd.randint(center - 2 * half, center + 2 * half) for _ in range(40)]
        cases.append([q, deg, center, half, angles])
    src = tmp_path / "polys.json"
    src.write_text(json.dumps(cases))
    code = """
import json
from array import array
from softhand_shared import fixedpoint as fp
for q, deg, c, h, angles in json.loads(open(%r).read()):
    qa = array('i', q)
    print(' '.join([str(fp.eval_poly_mN(qa, deg, a, c, h)) for a in angles]))
""" % str(src)
    out = run_vm(code, heapsize="8m", timeout=60).rstrip("\n").split("\n")
    want = [" ".join(str(fp.eval_poly_mN(q, deg, a, c, h)) for a in angles) for q, deg, c, h, angles in cases]
    assert out == want


def _tele_records(n, seed):
    """Telemetry value sets for the encoder: every digit-count edge, the clamps, the seq wrap, int32 extremes,
    then random ones (mostly in the firmware's ranges, some anywhere in int32)."""
    rnd = random.Random(seed)
    edges = [
        0,
        1,
        -1,
        9,
        10,
        -10,
        99,
        100,
        999,
        1000,
        9999,
        10000,
        -10000,
        99999,
        100000,
        10**6 - 1,
        10**6,
        10**7,
        10**8 - 1,
        10**8,
        10**9 - 1,
        10**9,
        -(10**9),
        (1 << 30) - 1,
        1 << 30,
        -(1 << 30) + 1,
        -(1 << 30),
        (1 << 31) - 1,
        -(1 << 31),
        0xFFFFFF,
        1 << 24,
        65535,
        -18000,
        36000,
        123456789,
    ]
    recs = [[edges[(k + j) % len(edges)] for j in range(pr.TELE_NFIELDS)] for k in range(len(edges))]
    while len(recs) < n:
        recs.append(
            [
                rnd.randint(-(1 << 31), (1 << 31) - 1)
                if rnd.random() < 0.2
                else rnd.randint(-(10 ** rnd.randint(0, 6)), 10 ** rnd.randint(0, 6))
                for _ in range(pr.TELE_NFIELDS)
            ]
        )
    return recs


def test_vm_viper_telemetry_encoder_identical(tmp_path):
    """The viper encoder (_native.tele_encode, what TelemetryEncoder.encode runs on a port with the native
    emitter) writes exactly encode_py's bytes, the pure-Python reference that CPython and CircuitPython run,
    for 3,000 records: on the VM both are compared, and the VM's output against CPython's encode_py."""
    recs = _tele_records(3000, 17)
    src = tmp_path / "recs.json"
    src.write_text(json.dumps(recs))
    code = """
import json, binascii
from array import array
from softhand_shared import protocol as pr
print(pr.TELE_IMPL)
e = pr.TelemetryEncoder()
same = 0
for v in json.loads(open(%r).read()):
    a = array('i', v)
    n = e.encode(a)
    x = bytes(e.buf[:n])
    m = e.encode_py(a)
    same += x == bytes(e.buf[:m])
    print(binascii.hexlify(x).decode())
print(same)
""" % str(src)
    out = run_vm(code, heapsize="8m", timeout=120).rstrip("\n").split("\n")
    assert out[0] == "viper"
    assert int(out[-1]) == len(recs)
    e = pr.TelemetryEncoder()
    want = []
    for v in recs:
        n = e.encode_py(array("i", v))
        want.append(bytes(e.buf[:n]).hex())
    assert out[1:-1] == want
