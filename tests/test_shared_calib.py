# SPDX-License-Identifier: MIT
"""softhand_shared.calib on CPython: CRC-32, canonical text, validation reasons, robust loading (issue 7)."""

import binascii
import copy
import json

import pytest
from hypothesis import given, settings, strategies as st

from softhand_shared import calib, fixedpoint as fp


def test_crc32_matches_binascii():
    import random

    rnd = random.Random(7)
    for n in list(range(0, 40)) + [255, 256, 1000, 4096]:
        data = bytes(rnd.getrandbits(8) for _ in range(n))
        assert calib.crc32(data) == binascii.crc32(data)
        assert calib.crc32_hex(data) == "%08x" % binascii.crc32(data)
        start = rnd.getrandbits(32)
        assert calib.crc32(data, start) == binascii.crc32(data, start)
    assert calib.crc32(b"123456789") == 0xCBF43926  # the standard check value
    assert calib.crc32("héllo") == binascii.crc32("héllo".encode())
    assert calib.crc32(bytearray(b"abc")) == calib.crc32(memoryview(b"abc")) == binascii.crc32(b"abc")


@settings(max_examples=300, deadline=None, database=None)
@given(st.binary(max_size=300), st.integers(0, 0xFFFFFFFF))
def test_crc32_property(data, start):
    assert calib.crc32(data, start) == binascii.crc32(data, start)


# JSON-like values the canonical form accepts
_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(1 << 70), 1 << 70) | st.text(max_size=12),
    lambda kids: st.lists(kids, max_size=5) | st.dictionaries(st.text(max_size=8), kids, max_size=6),
    max_leaves=30,
)


@settings(max_examples=400, deadline=None, database=None)
@given(_json)
def test_canonical_equals_sorted_compact_json_dumps(obj):
    text = calib.canonical(obj)
    assert text == json.dumps(obj, sort_keys=True, separators=(",", ":"))
    assert text.isascii() and "\n" not in text
    assert json.loads(text) == obj


def test_canonical_key_order_independent():
    a = {"b": 1, "a": [1, {"z": None, "y": True}], "é": "x", "\U0001f600": 2}
    b = dict(reversed(list(a.items())))
    assert calib.canonical(a) == calib.canonical(b)
    assert calib.canonical(a) == '{"a":[1,{"y":true,"z":null}],"b":1,"\\u00e9":"x","\\ud83d\\ude00":2}'


@pytest.mark.parametrize("bad", [1.0, float("nan"), b"x", {1: 2}, {"a": {3.5}}, [1, (2, 1e3)], object()])
def test_canonical_rejects_non_json_integers(bad):
    with pytest.raises(ValueError):
        calib.canonical(bad)


def test_example_is_valid_and_round_trips():
    ex = calib.example_calibration()
    assert calib.validate(ex) is None
    assert (
        ex["checksum"]
        == calib.checksum(ex)
        == calib.crc32_hex(calib.canonical({k: v for k, v in ex.items() if k != "checksum"}))
    )
    text = calib.dumps(ex)
    obj, reason = calib.loads(text)
    assert reason is None and obj == ex
    assert calib.loads(text.encode())[0] == ex
    # seal() does not touch its argument and is idempotent
    body = {k: v for k, v in ex.items() if k != "checksum"}
    before = copy.deepcopy(body)
    assert calib.seal(body) == ex and body == before and calib.seal(ex) == ex
    # and the example's F_i curves look like the thesis's: rising with the bend, a few N by 120 deg
    for f in ex["fingers"]:
        it = f["internal"]
        fi = [
            fp.eval_poly_mN(it["coef_q6"], it["degree"], a, it["center_cdeg"], it["half_cdeg"])
            for a in range(0, 12001, 500)
        ]
        assert fi == sorted(fi) and 0 <= fi[0] < 1000 and 2000 < fi[-1] < 8000


def _mutated(path, value, reseal=True, delete=False):
    obj = copy.deepcopy(calib.example_calibration())
    d = obj
    for k in path[:-1]:
        d = d[k]
    if delete:
        del d[path[-1]]
    else:
        d[path[-1]] = value
    if reseal:
        try:
            obj = calib.seal(obj)
        except ValueError:  # floats etc. cannot be sealed: keep the old checksum
            pass
    return obj


F = "fingers"
CASES = [
    (("version",), 3, "version 3 not supported (board supports 1, 2)"),
    (("version",), "1", "version must be an integer"),
    (("schema",), "other", "schema is 'other', expected softhand-calib"),
    ((F, 1, "internal", "degree"), 12, "finger 2: internal.degree 12 above 10"),
    ((F, 1, "internal", "degree"), 0, "finger 2: internal.degree 0 below 1"),
    ((F, 0, "internal", "degree"), 5, "finger 1: internal.coef_q6 has 5 coefficients, degree 5 needs 6"),
    ((F, 2, "internal", "coef_q6", 1), 1.5, "finger 3: internal.coef_q6[1] must be an integer, not 1.5"),
    ((F, 2, "internal", "coef_q6", 1), float("nan"), "finger 3: internal.coef_q6[1] must be an integer, not nan"),
    ((F, 2, "internal", "coef_q6", 1), True, "finger 3: internal.coef_q6[1] must be an integer, not a boolean"),
    ((F, 2, "internal", "coef_q6", 4), fp.COEF_LIMIT + 1, "finger 3: internal.coef_q6[4] 536870913 beyond +-"),
    ((F, 2, "internal", "coef_q6", 0), -(10**40), "internal.coef_q6[0] a huge number beyond"),
    (
        (F, 0, "internal", "coef_q6"),
        [fp.COEF_LIMIT // 2] * 5,
        "finger 1: internal.coef_q6 could leave the small-int range",
    ),
    ((F, 0, "internal", "coef_q6"), "1,2,3", "finger 1: internal.coef_q6 must be a list, not a string"),
    ((F, 0, "internal", "half_cdeg"), 50, "finger 1: internal.half_cdeg 50 below 100"),
    ((F, 0, "internal", "center_cdeg"), 99999, "finger 1: internal.center_cdeg 99999 above 36000"),
    ((F, 1, "threshold_mN"), 5001, "finger 2: threshold_mN 5001 above 5000"),
    ((F, 1, "threshold_mN"), 49, "finger 2: threshold_mN 49 below 50"),
    ((F, 1, "threshold_mN"), 400.0, "finger 2: threshold_mN must be an integer, not 400.0"),
    ((F, 0, "bend", "r90_ohm"), 30500, "finger 1: bend.r90_ohm 30500 must exceed bend.r0_ohm 30000 by at least 1000"),
    ((F, 0, "bend", "r0_ohm"), 10, "finger 1: bend.r0_ohm 10 below 1000"),
    ((F, 0, "fsr", "mN_per_uS_q8"), 0, "finger 1: fsr.mN_per_uS_q8 0 below 1"),
    ((F, 0, "fsr", "offset_uS"), 20000, "finger 1: fsr.offset_uS 20000 above 10000"),
    ((F, 0, "fsr", "extra"), 1, "finger 1: fsr.unknown field 'extra'"),
    ((F, 0, "finger"), 2, "fingers[0].finger is 2, expected 1"),
    ((F, 2, "bend"), [1, 2], "finger 3: bend must be an object, not a list"),
    ((F,), [], "fingers must be a list of 3 finger objects"),
    ((F, 1), "x", "fingers[1] must be an object, not a string"),
    (("divider_ohm",), 500, "divider_ohm 500 below 1000"),
    (("divider_ohm",), None, "divider_ohm must be an integer, not null"),
    (("preset",), "glass", "preset 'glass' unknown"),
    (("board",), "x" * 65, "board longer than 64 characters"),
    (("board",), "tab\there", "board must be printable ASCII"),
    (("created",), 2019, "created must be a string, not an integer"),
    (("tresholds",), 1, "unknown field 'tresholds'"),
]


@pytest.mark.parametrize("path,value,want", CASES, ids=[c[2][:40] for c in CASES])
def test_validate_reasons(path, value, want):
    reason = calib.validate(_mutated(path, value))
    assert reason is not None and want in reason, reason
    assert "\n" not in reason and len(reason) < 200


@pytest.mark.parametrize(
    "path",
    [
        ("fingers", 0, "internal", "coef_q6"),
        ("fingers", 2, "threshold_mN"),
        ("divider_ohm",),
        ("board",),
        ("fingers", 1, "fsr", "offset_uS"),
    ],
)
def test_validate_missing_field(path):
    reason = calib.validate(_mutated(path, None, delete=True))
    assert reason is not None and reason.endswith(path[-1] + " missing")


def test_validate_checksum():
    ex = calib.example_calibration()
    bad = dict(ex, checksum="00000000")
    assert "checksum mismatch" in calib.validate(bad)
    assert "checksum must be 8 lower-case hex digits" in calib.validate(dict(ex, checksum=123))
    edited = copy.deepcopy(ex)
    edited["fingers"][0]["threshold_mN"] += 1  # edited by hand, still in range
    assert "checksum mismatch" in calib.validate(edited)
    body = {k: v for k, v in ex.items() if k != "checksum"}
    assert calib.validate(body) == "checksum missing"
    assert calib.validate(body, require_checksum=False) is None


@pytest.mark.parametrize("obj", [None, [], "x", 3, {"schema": "softhand-calib"}, {"version": 1}])
def test_validate_not_a_calibration(obj):
    assert isinstance(calib.validate(obj), str)


def test_loads_truncated_everywhere():
    """A file cut at every byte (power loss mid-write): refused with a reason, never an exception."""
    text = calib.dumps(calib.example_calibration())
    for n in range(len(text) - 1):  # the last byte is the newline: without it the file is still complete
        obj, reason = calib.loads(text[:n])
        assert obj is None and isinstance(reason, str) and reason, n
    assert calib.loads(text[:-1])[1] is None


@pytest.mark.parametrize(
    "text,want",
    [
        ("", "file is empty"),
        ("   \n", "file is empty"),
        ("{", "not valid JSON"),
        ("[" * 50000, "file too large"),
        ("[" * 3000 + "]" * 3000, "file too large"),
        ("[" * 2000, "not valid JSON"),
        (b"\xff\xfe{}", "not UTF-8 text"),
        ("1" * 4000, "calibration must be a JSON object, not an integer"),
        ("NaN", "calibration must be a JSON object, not a float"),
        ("null", "calibration must be a JSON object, not null"),
    ],
)
def test_loads_garbage(text, want):
    obj, reason = calib.loads(text)
    assert obj is None and want in reason, reason


def test_loads_nan_and_huge_coefficients_in_text():
    text = calib.dumps(calib.example_calibration())
    ex = calib.example_calibration()
    c0 = ex["fingers"][1]["internal"]["coef_q6"][0]
    for repl, want in (
        ("NaN", "must be an integer, not nan"),
        ("Infinity", "must be an integer, not inf"),
        ("1e400", "must be an integer, not inf"),
        ("1" + "0" * 30, "a huge number beyond"),
        ("-0.0", "must be an integer, not -0.0"),
    ):
        bad = text.replace("[%d," % c0, "[%s," % repl, 1)
        assert bad != text
        obj, reason = calib.loads(bad)
        assert obj is None and "finger 2: internal.coef_q6[0]" in reason and want in reason, reason


@settings(max_examples=600, deadline=None, database=None)
@given(
    st.recursive(
        st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
        lambda kids: (
            st.lists(kids, max_size=4)
            | st.dictionaries(
                st.sampled_from(calib.TOP_FIELDS + calib.FINGER_FIELDS + calib.INTERNAL_FIELDS + ("x",)),
                kids,
                max_size=6,
            )
        ),
        max_leaves=25,
    )
)
def test_validate_never_raises(obj):
    r = calib.validate(obj)
    assert isinstance(r, str) and "\n" not in r


@settings(max_examples=500, deadline=None, database=None)
@given(st.data())
def test_validate_mutated_example_never_raises(data):
    """Random single-field mutations of a valid file: a reason or (for a harmless value) None, no exception."""
    obj = calib.example_calibration()
    d = obj
    while isinstance(d, (dict, list)):
        keys = list(d.keys()) if isinstance(d, dict) else list(range(len(d)))
        if not keys:
            break
        k = data.draw(st.sampled_from(keys))
        if not isinstance(d[k], (dict, list)) or data.draw(st.booleans()):
            d[k] = data.draw(
                st.none()
                | st.booleans()
                | st.integers()
                | st.floats()
                | st.text(max_size=5)
                | st.lists(st.integers(), max_size=12)
            )
            break
        d = d[k]
    r = calib.validate(calib.seal(obj) if data.draw(st.booleans()) and _sealable(obj) else obj)
    assert r is None or isinstance(r, str)


def _sealable(obj):
    try:
        calib.canonical(obj)
        return True
    except ValueError:
        return False


@settings(max_examples=800, deadline=None, database=None)
@given(st.binary(max_size=200) | st.text(max_size=200))
def test_loads_never_raises(text):
    obj, reason = calib.loads(text)
    assert (obj is None) != (reason is None)


def test_every_range_constant_is_consistent():
    assert calib.HALF_CDEG_MAX <= fp.HALF_LIMIT
    assert calib.DEGREE_MAX == fp.MAX_DEGREE == 10 and calib.DEGREE_MIN == 1
    assert (calib.THRESHOLD_MN_MIN, calib.THRESHOLD_MN_MAX) == (50, 5000)
    assert calib.SCHEMA == "softhand-calib" and calib.VERSION == 2
    # a degree-10 calibration with the widest coefficients still fits the file-size limit
    ex = calib.example_calibration()
    for f in ex["fingers"]:
        f["internal"].update(degree=10, coef_q6=[-(fp.COEF_LIMIT // 11)] * 11)
    ex["board"] = "b" * calib.TEXT_MAX
    ex["created"] = "c" * calib.TEXT_MAX
    sealed = calib.seal(ex)
    assert calib.validate(sealed) is None
    assert len(calib.dumps(sealed)) < calib.MAX_FILE_BYTES // 2


# ---------------------------------------------------------------------------- version 2 (issue 14)
def _v1():
    obj = copy.deepcopy(calib.example_calibration())
    obj["version"] = 1
    return calib.seal(obj)


def _v2_est():
    obj = copy.deepcopy(calib.example_calibration())
    for f in obj["fingers"]:
        f["est"] = {
            "creep_q16": 1300,
            "hyst_q12": 410,
            "hyst_tau_ms": 3000,
            "internal": copy.deepcopy(f["internal"]),
            "band_cdeg": [2000, 4000, 6000],
            "band_mN": [200, 250, 300, 400],
            "cusum_k_mN": 150,
            "cusum_h_mNs": 9,
            "free_step_Pa": 10000,
            "free_cdeg": [0, 2500, 5200, 7800, 10000, 12000, 13500, 14500],
        }
        f["ctl"] = {}
    return calib.seal(obj)


def test_version_1_still_valid_and_migrates_to_2():
    v1 = _v1()
    assert calib.validate(v1) is None
    v2 = calib.migrate(v1)
    assert v2["version"] == 2 and calib.validate(v2) is None
    assert [f["internal"] for f in v2["fingers"]] == [f["internal"] for f in v1["fingers"]]
    assert all("est" not in f for f in v2["fingers"])
    bad = copy.deepcopy(v1)
    bad["fingers"][0]["bend"]["r0_ohm"] = 1
    with pytest.raises(ValueError, match="r0_ohm"):
        calib.migrate(bad)


def test_version_1_refuses_the_v2_blocks():
    obj = copy.deepcopy(_v2_est())
    obj["version"] = 1
    assert "unknown field" in calib.validate(calib.seal(obj))


V2_CASES = [
    ("creep_q16", calib.CREEP_Q16_MAX + 1, "est.creep_q16 9831 above 9830"),
    ("creep_q16", -1, "est.creep_q16 -1 below 0"),
    ("hyst_q12", calib.HYST_Q12_MAX + 1, "est.hyst_q12 2049 above 2048"),
    ("hyst_tau_ms", 50, "est.hyst_tau_ms 50 below 100"),
    ("hyst_tau_ms", 1.5, "est.hyst_tau_ms must be an integer"),
    ("band_mN", [200, 250], "band_mN needs len(band_cdeg) + 1"),
    ("band_mN", [200, 250, 10, 400], "band_mN[2] 10 outside 50..5000"),
    ("band_cdeg", [2000, 2000, 6000], "band_cdeg must be increasing"),
    ("cusum_k_mN", 5000, "est.cusum_k_mN 5000 above 2000"),
    ("cusum_h_mNs", 0, "est.cusum_h_mNs 0 below 1"),
    ("free_step_Pa", 999, "est.free_step_Pa 999 below 1000"),
    ("free_step_Pa", 20001, "est.free_step_Pa 20001 above 20000"),
    ("free_cdeg", [0], "free_cdeg must be a list of 2..8 angles"),
    ("free_cdeg", [0] * 9, "free_cdeg must be a list of 2..8 angles"),
    ("free_cdeg", [0, 9001], "free_cdeg[1] 9001 cdeg from its neighbour"),
    ("free_cdeg", [-1001, 0], "free_cdeg[0] -1001 outside -1000..36000"),
    ("bogus", 1, "unknown field 'bogus'"),
]


def test_version_2_valid():
    assert calib.validate(_v2_est()) is None
    obj, reason = calib.loads(calib.dumps(_v2_est()))
    assert reason is None and obj["fingers"][2]["est"]["hyst_q12"] == 410


@pytest.mark.parametrize("key,value,want", V2_CASES, ids=[c[2][:30] for c in V2_CASES])
def test_version_2_ranges(key, value, want):
    obj = copy.deepcopy(_v2_est())
    obj["fingers"][1]["est"][key] = value
    reason = calib.validate(calib.seal(obj) if not isinstance(value, float) else obj, require_checksum=False)
    assert reason is not None and want in reason, reason
    assert reason.startswith("finger 2: est.")


def test_version_2_missing_and_ctl_reserved():
    obj = copy.deepcopy(_v2_est())
    del obj["fingers"][0]["est"]["hyst_q12"]
    assert "finger 1: est.hyst_q12 missing" in calib.validate(obj, require_checksum=False)
    obj = copy.deepcopy(_v2_est())
    obj["fingers"][0]["ctl"] = {"kp": 1}
    assert "unknown field 'kp'" in calib.validate(obj, require_checksum=False)
    obj = copy.deepcopy(_v2_est())
    obj["fingers"][0]["est"]["internal"]["coef_q6"] = [fp.COEF_LIMIT // 2] * 5
    assert "est.internal.coef_q6 could leave the small-int range" in calib.validate(obj, require_checksum=False)


def test_est_limits_keep_the_correction_in_range():
    """The corners of the "est" ranges: fsrmodel.fsr_correct's products stay inside +-2**30 (F_m 100 N, the
    largest creep factor after 2**29 ms under load, the largest hysteresis, the longest step)."""
    from softhand_shared import fsrmodel, sensors

    lam = ((fsrmodel.log2_q12(1000 + (1 << 29) - 1) - fsrmodel.log2_q12(1000)) * 1233) >> 12  # fsr_correct's log10
    cf_max = 4096 + ((calib.CREEP_Q16_MAX * lam) >> 16)
    assert calib.CREEP_Q16_MAX * lam < 2**30
    assert sensors.FORCE_MAX_MN * (cf_max - 4096) < 2**30
    assert (sensors.FORCE_MAX_MN << 4) * 50 < 2**30
    assert sensors.FORCE_MAX_MN * calib.HYST_Q12_MAX < 2**30
    assert (cf_max - 4096) * ((sensors.FORCE_MAX_MN << 4) >> 4) < 2**30
