# SPDX-License-Identifier: MIT
"""`softhand calibrate fit|predict|flash` through softhand.cli.main, on files; predict vs the board's evaluator
on the real MicroPython VM. Budget: ~10 s (one VM run).
"""

import json
import zlib

import numpy as np
import pytest

from softhand import calibrate, cli
from softhand_shared import calib as calibmod
from softhand_shared import fixedpoint
from test_fit_recovery import CURVES, NOISE_N, bump_curve, sweep_angles
from vmrun import run_vm

FINGER_CURVES = {1: bump_curve, 2: CURVES["saturating"][0], 3: CURVES["exponential"][0]}


def write_sweep(
    path,
    curves=FINGER_CURVES,
    seed=0,
    header=("# softhand calibration sweep", "# board: synthetic"),
    raw_from=None,
    angle_col_garbage=False,
):
    """A sweep CSV like `calibrate record` writes. With raw_from=<calibration>, the raw columns are the ADC
    counts that calibration's divider/flex/FSR would read (inverse of softhand_shared.sensors)."""
    a = sweep_angles()
    rng = np.random.default_rng(seed)
    lines = list(header) + [",".join(calibrate.SWEEP_COLUMNS)]
    for f, curve in curves.items():
        y = curve(a) + rng.normal(0, NOISE_N, a.size)
        for i, (ai, yi) in enumerate(zip(a, y)):
            braw = fraw = 0
            if raw_from is not None:
                braw, fraw = raw_counts_for(raw_from, f, ai, yi)
            ang = 0.0 if angle_col_garbage else ai
            lines.append("%d,%d,%d,%.2f,%.3f,%d,%d,%d,-1" % (i, 10 * i, f, ang, yi, braw, fraw, 100 * i % 65536))
    path.write_text("\n".join(lines) + "\n")
    return path


def raw_counts_for(cal, finger, angle_deg, force_n):
    """read_u16 counts a divider with the calibration's sensors would give at this angle and force."""
    fc = cal["fingers"][finger - 1]
    re_ohm = cal["divider_ohm"]
    r0, r90 = fc["bend"]["r0_ohm"], fc["bend"]["r90_ohm"]
    r_bend = r0 + (r90 - r0) * angle_deg / 90.0
    gain_mN_per_uS = fc["fsr"]["mN_per_uS_q8"] / 256.0
    g_uS = fc["fsr"]["offset_uS"] + max(force_n, 0.0) * 1000.0 / gain_mN_per_uS
    r_fsr = 1e6 / g_uS
    # V_O / V_I = R_E / (R_S + R_E)  (corrected thesis eq. 3.1)
    return (int(round(65535 * re_ohm / (r_bend + re_ohm))), int(round(65535 * re_ohm / (r_fsr + re_ohm))))


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    d = tmp_path_factory.mktemp("fit")
    csv = write_sweep(d / "sweep.csv")
    out = d / "calib.json"
    summary = calibrate.fit_file(str(csv), out_json=str(out), plot_dir=str(d / "plots"))
    return d, csv, out, summary


def test_fit_cli_json_summary_and_output(tmp_path, capsys):
    csv = write_sweep(tmp_path / "s.csv", seed=1)
    out = tmp_path / "calib.json"
    code, stdout, err = run_cli(
        capsys, "calibrate", "fit", str(csv), "-o", str(out), "--json", "--plot", str(tmp_path / "png")
    )
    assert code == 0, err
    s = json.loads(stdout)
    assert sorted(s["fingers"]) == ["1", "2", "3"]
    for k, f in s["fingers"].items():
        assert 1 <= f["degree"] <= 10
        assert len(f["bic"]) == 10 and all(isinstance(b, float) for b in f["bic"])
        assert 0.9 < f["r2"] < 1.0
        assert 0.3 <= f["threshold_n"] < 1.5
        assert 0 < f["max_quantization_error_n"] <= 0.001
        assert f["residual_min_n"] < 0 < f["residual_max_n"]
    # finger 1 is the thesis-like case: BIC's favourite was refused and the reason printed
    f1 = s["fingers"]["1"]
    assert f1["degree"] != f1["bic_degree"] and str(f1["bic_degree"]) in f1["rejected"]
    obj, why = calibmod.loads(out.read_text())
    assert why is None
    for k, f in s["fingers"].items():
        fo = obj["fingers"][int(k) - 1]
        assert fo["internal"]["degree"] == f["degree"]
        assert fo["threshold_mN"] == round(f["threshold_n"] * 1000)
    assert obj["checksum"] == s["checksum"] and obj["board"] == "synthetic"
    for name in ("bic.png", "fits.png", "residuals.png"):
        data = (tmp_path / "png" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_fit_cli_text_report_names_rejections(tmp_path, capsys):
    csv = write_sweep(tmp_path / "s.csv", curves={1: bump_curve})
    code, stdout, err = run_cli(capsys, "calibrate", "fit", str(csv), "-o", str(tmp_path / "c.json"))
    assert code == 0, err
    assert "finger 1: degree" in stdout and "rejected: turns down" in stdout and "BIC:" in stdout


def test_fit_keeps_other_fingers_and_base_from_csv_header(tmp_path):
    base = calibmod.example_calibration()
    body = dict(base)
    body["board"] = "lab-hand-7"
    body["fingers"] = json.loads(json.dumps(base["fingers"]))
    body["fingers"][1]["bend"] = {"r0_ohm": 25000, "r90_ohm": 81000}
    base = calibmod.seal(body)
    hdr = (
        "# softhand calibration sweep",
        "# board: lab-hand-7",
        "# calibration: " + base["checksum"],
        "# calibration_json: " + calibmod.canonical(base),
    )
    csv = write_sweep(tmp_path / "s.csv", curves={2: CURVES["cubic"][0]}, header=hdr)
    s = calibrate.fit_file(str(csv), out_json=str(tmp_path / "c.json"))
    assert list(s["fingers"]) == ["2"] and s["base"].startswith("calibration recorded")
    obj = calibrate.load_calibration(str(tmp_path / "c.json"))
    assert obj["fingers"][1]["bend"] == {"r0_ohm": 25000, "r90_ohm": 81000}
    assert obj["fingers"][0]["internal"] == base["fingers"][0]["internal"]  # untouched
    assert obj["fingers"][2]["internal"] == base["fingers"][2]["internal"]
    assert obj["fingers"][1]["internal"] != base["fingers"][1]["internal"]


def test_fit_with_sensors_recomputes_from_raw_counts(tmp_path):
    cal = calibmod.example_calibration()
    curves = {1: lambda a: 0.6 + 0.015 * a, 3: lambda a: 0.5 + CURVES["saturating"][0](a)}
    csv = write_sweep(tmp_path / "s.csv", curves=curves, raw_from=cal, angle_col_garbage=True)
    # the CSV's own angle column is useless (all 0): the plain fit refuses it ...
    with pytest.raises(calibrate.CalibrateError, match="bent only"):
        calibrate.fit_file(str(csv))
    sfile = tmp_path / "sensors.json"
    sfile.write_text(calibmod.dumps(cal))
    s = calibrate.fit_file(str(csv), sensors_calib=str(sfile), out_json=str(tmp_path / "c.json"))
    obj = calibrate.load_calibration(str(tmp_path / "c.json"))
    g = np.arange(0, 131, 5.0)
    pred = calibrate.predict(obj, list(g))
    for f, curve in curves.items():
        assert np.abs(np.array(pred[str(f)]) - curve(g)).max() < NOISE_N, f
        assert obj["fingers"][f - 1]["bend"] == cal["fingers"][f - 1]["bend"]
        assert s["fingers"][str(f)]["angle_max_deg"] == pytest.approx(130.0, abs=0.2)


def test_fit_with_the_sensors_the_board_recorded_with_uses_its_filtered_columns(tmp_path):
    """A --sensors calibration identical (divider, bend, fsr) to the one the board used while recording: the
    CSV's own angle/F_m columns (board-filtered, what the contact detector sees) are fitted, not a
    recomputation from single raw counts. Shown with raw columns of a different curve: the fit follows the
    CSV's columns; with other sensor values given, it follows the raw counts."""
    cal = calibmod.example_calibration()
    hdr = (
        "# softhand calibration sweep",
        "# board: synthetic",
        "# calibration: " + cal["checksum"],
        "# calibration_json: " + calibmod.canonical(cal),
    )
    cols = {1: lambda a: 0.6 + 0.015 * a}
    raw = {1: lambda a: 0.2 + 0.030 * a}
    c1 = write_sweep(tmp_path / "cols.csv", curves=cols, header=hdr)
    c2 = write_sweep(tmp_path / "raw.csv", curves=raw, header=hdr, raw_from=cal)
    # splice: the CSV columns of c1 with the raw counts of c2 (same rows)
    l1, l2 = c1.read_text().splitlines(), c2.read_text().splitlines()
    out = []
    for a, b in zip(l1, l2):
        if a[:1].isdigit():
            pa, pb = a.split(","), b.split(",")
            pa[5], pa[6] = pb[5], pb[6]
            a = ",".join(pa)
        out.append(a)
    csv = tmp_path / "s.csv"
    csv.write_text("\n".join(out) + "\n")
    g = np.arange(0, 131, 5.0)
    same = tmp_path / "same.json"
    same.write_text(calibmod.dumps(cal))
    calibrate.fit_file(str(csv), sensors_calib=str(same), out_json=str(tmp_path / "a.json"))
    pred = np.array(calibrate.predict(calibrate.load_calibration(str(tmp_path / "a.json")), list(g))["1"])
    assert np.abs(pred - cols[1](g)).max() < NOISE_N
    other = json.loads(json.dumps(cal))
    other["fingers"][1]["bend"] = {"r0_ohm": 26000, "r90_ohm": 74000}  # finger 2 differs
    other = calibmod.seal({k: v for k, v in other.items() if k != "checksum"})
    (tmp_path / "other.json").write_text(calibmod.dumps(other))
    calibrate.fit_file(str(csv), sensors_calib=str(tmp_path / "other.json"), out_json=str(tmp_path / "b.json"))
    pred = np.array(calibrate.predict(calibrate.load_calibration(str(tmp_path / "b.json")), list(g))["1"])
    assert np.abs(pred - raw[1](g)).max() < NOISE_N


BAD_CSVS = {
    "missing_column": ("# x\nseq,finger,angle_deg\n1,1,10\n", "missing column"),
    "not_a_number": ("finger,angle_deg,force_n\n1,10,abc\n", "'abc' is not a number"),
    "bad_finger": ("finger,angle_deg,force_n\n4,10,0.1\n", "finger 4"),
    "no_rows": ("# only a header\nfinger,angle_deg,force_n\n", "no data rows"),
    "empty": ("", "no header"),
    "ragged": ("finger,angle_deg,force_n\n1,10\n", "2 values"),
    "nan": ("finger,angle_deg,force_n\n1,nan,0.2\n", "non-finite"),
    "too_few": ("finger,angle_deg,force_n\n" + "".join("1,%d,0.1\n" % i for i in range(20)), "only 20 samples"),
    "binary": (b"\xff\xfe\x00garbage", "not a text"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSVS))
def test_fit_rejects_bad_csv_and_writes_nothing(tmp_path, capsys, case):
    content, msg = BAD_CSVS[case]
    p = tmp_path / "bad.csv"
    (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    out = tmp_path / "calib.json"
    code, stdout, err = run_cli(capsys, "calibrate", "fit", str(p), "-o", str(out), "--plot", str(tmp_path / "png"))
    assert code == 1
    assert msg in err and "error" in err
    assert not out.exists() and not (tmp_path / "png").exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.csv"]  # no temp files left either


def test_fit_missing_file(tmp_path, capsys):
    code, _, err = run_cli(capsys, "calibrate", "fit", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "c.json"))
    assert code == 1 and "cannot read" in err and not (tmp_path / "c.json").exists()


def test_predict_cli_matches_board_evaluator_in_process(fitted, capsys):
    d, csv, out, summary = fitted
    code, stdout, err = run_cli(capsys, "calibrate", "predict", str(out), "--angles", "0,45.5,90,120,-30,200", "--json")
    assert code == 0, err
    res = json.loads(stdout)
    obj = calibrate.load_calibration(str(out))
    assert sorted(res) == ["1", "2", "3"]
    for fo in obj["fingers"]:
        it = fo["internal"]
        want = [
            fixedpoint.eval_poly_mN(it["coef_q6"], it["degree"], a, it["center_cdeg"], it["half_cdeg"]) / 1000.0
            for a in (0, 4550, 9000, 12000, -3000, 20000)
        ]
        assert res[str(fo["finger"])] == want
    # and near the generating curves (the whole point of the calibration)
    assert abs(res["2"][2] - CURVES["saturating"][0](90.0)) < NOISE_N
    code, stdout, _ = run_cli(capsys, "calibrate", "predict", str(out), "--angles", "30,60")
    assert code == 0 and "angle_deg" in stdout and len(stdout.strip().splitlines()) == 3


@pytest.mark.vm
def test_predict_agrees_with_the_board_evaluator_on_the_vm(fitted, capsys):
    d, csv, out, summary = fitted
    angles = [-1000, 0, 1, 2999, 4550, 9000, 12000, 13000, 13650, 20000]
    code = (
        "import softhand_shared.calib as c, softhand_shared.fixedpoint as fp\n"
        "f = open(%r); obj, why = c.loads(f.read()); f.close()\n"
        "print('why', why)\n"
        "for fo in obj['fingers']:\n"
        "    it = fo['internal']\n"
        "    print(fo['finger'], ','.join(str(fp.eval_poly_mN(it['coef_q6'], it['degree'], a, it['center_cdeg'],"
        " it['half_cdeg'])) for a in %r))\n" % (str(out), angles)
    )
    vm = run_vm(code, timeout=60).strip().splitlines()
    assert vm[0] == "why None"
    # "--angles=" form: the list starts with a negative angle, which argparse would take for an option
    code, stdout, err = run_cli(
        capsys, "calibrate", "predict", str(out), "--json", "--angles=" + ",".join("%g" % (a / 100.0) for a in angles)
    )
    assert code == 0, err
    host = json.loads(stdout)
    for line in vm[1:]:
        f, vals = line.split(" ")
        assert [int(v) for v in vals.split(",")] == [round(x * 1000) for x in host[f]]


BAD_JSON = {
    "not_json": (lambda c: "{not json", "not valid JSON"),
    "checksum": (lambda c: calibmod.dumps(dict(c, checksum="00000000")), "checksum mismatch"),
    "float_coef": (lambda c: json.dumps(_with_internal(c, coef0=1.5)), "must be an integer"),
    "degree": (lambda c: json.dumps(_with_internal(c, degree=11)), "degree"),
    "empty": (lambda c: "", "empty"),
}


def _with_internal(c, coef0=None, degree=None):
    obj = json.loads(json.dumps(c))
    it = obj["fingers"][0]["internal"]
    if coef0 is not None:
        it["coef_q6"][0] = coef0
    if degree is not None:
        it["degree"] = degree
    return obj


@pytest.mark.parametrize("case", sorted(BAD_JSON))
@pytest.mark.parametrize("step", ["predict", "flash"])
def test_bad_calibration_json_refused_with_reason(tmp_path, capsys, case, step):
    make, msg = BAD_JSON[case]
    p = tmp_path / "c.json"
    p.write_text(make(calibmod.example_calibration()))
    argv = ["calibrate", step, str(p)] + (
        ["--angles", "10"] if step == "predict" else ["--port", str(tmp_path / "no-such-port")]
    )
    code, stdout, err = run_cli(capsys, *argv)
    # refused on the host (exit 1, the reason), never reaching for the port (which would be exit 3)
    assert code == 1, err
    assert msg in err and stdout == ""


def test_predict_bad_angles(fitted, capsys):
    d, csv, out, summary = fitted
    for bad in ("10,abc", "", "1e9"):
        code, _, err = run_cli(capsys, "calibrate", "predict", str(out), "--angles", bad)
        assert code == 1 and "--angles" in err


class FakeCalibBoard:
    """The board's side of `calib begin/data/commit/abort` as DESIGN.md states it, for the host logic only
    (line limits, chunking, CRC, checksum comparison); the real firmware is tested through the simulator."""

    def __init__(self, corrupt_checksum=False, refuse_at=None):
        self.lines, self.buf, self.want, self.stored = [], None, None, None
        self.corrupt_checksum, self.refuse_at = corrupt_checksum, refuse_at

    def command(self, text, timeout=5.0):
        from softhand.link import BoardError, check_command_text

        check_command_text(text)
        self.lines.append(text)
        t = text.split(" ")
        if self.refuse_at is not None and len(self.lines) == self.refuse_at:
            raise BoardError(t[0], "io", "flash full")
        if t[:2] == ["calib", "begin"]:
            self.want, self.buf = (int(t[2]), t[3]), b""
            return {}
        if t[:2] == ["calib", "data"]:
            assert len(t[2]) <= 128
            self.buf += bytes.fromhex(t[2])
            return {"have": len(self.buf)}
        if t[:2] == ["calib", "commit"]:
            assert (len(self.buf), "%08x" % zlib.crc32(self.buf)) == self.want
            obj, why = calibmod.loads(self.buf)
            if why:
                raise BoardError("calib", "calib", why)
            self.stored = obj
            return {"checksum": "deadbeef" if self.corrupt_checksum else obj["checksum"]}
        if t[:2] == ["calib", "abort"]:
            self.buf = None
            return {}
        raise BoardError(t[0], "unknown", text)


def test_flash_calibration_uploads_in_chunks_and_compares_checksum(fitted):
    d, csv, out, summary = fitted
    obj = calibrate.load_calibration(str(out))
    b = FakeCalibBoard()
    assert calibrate.flash_calibration(b, obj) == obj["checksum"]
    assert b.stored == obj
    data = calibmod.dumps(obj).encode()
    assert b.lines[0] == "calib begin %d %08x" % (len(data), zlib.crc32(data))
    assert b.lines[-1] == "calib commit"
    assert len(b.lines) == 2 + -(-len(data) // 64)
    with pytest.raises(calibrate.CalibrateError, match="checksum"):
        calibrate.flash_calibration(FakeCalibBoard(corrupt_checksum=True), obj)
    from softhand.link import BoardError

    b = FakeCalibBoard(refuse_at=3)
    with pytest.raises(BoardError):
        calibrate.flash_calibration(b, obj)
    assert b.lines[-1] == "calib abort"
    bad = dict(obj, checksum="00000000")
    b = FakeCalibBoard()
    with pytest.raises(calibrate.CalibrateError, match="refusing to flash: checksum mismatch"):
        calibrate.flash_calibration(b, bad)
    assert b.lines == []


def test_calibrate_without_step_is_usage_error(capsys):
    code, _, err = run_cli(capsys, "calibrate")
    assert code == 2 and "record" in err


def test_fit_reads_a_monitor_recording_of_a_sweep(tmp_path):
    """`softhand monitor --record` writes one wide row per record (softhand.recorder): fit takes each finger's
    SWEEP samples from it."""
    from softhand import recorder
    from softhand_shared import teledecode

    a = sweep_angles(120.0, 2400, 2)
    rng = np.random.default_rng(9)
    curves = {1: CURVES["cubic"][0], 3: CURVES["saturating"][0]}
    lines = ["# softhand telemetry", "# board: monitor-test", ",".join(recorder.COLUMNS)]
    for i, ai in enumerate(a):
        fingers = []
        for k in (1, 2, 3):
            sweeping = k in curves and i >= 100  # the first second: not yet sweeping
            fm = int(round(1000 * (curves[k](ai) + rng.normal(0, NOISE_N)))) if k in curves else 0
            fd = dict.fromkeys(teledecode.TELE_FINGER, 0)
            fd.update(
                {
                    "state": 5 if sweeping else 0,
                    "angle_cdeg": int(round(ai * 100)),
                    "fm_mN": max(fm, 0) if sweeping else 9999,
                    "press_raw": -1,
                }
            )
            fingers.append(fd)
        rec = dict.fromkeys(teledecode.TELE_HEAD, 0)
        rec.update({"seq": i, "t_ms": 10 * i, "hand_state": 5, "fingers": fingers})
        lines.append(",".join(recorder.record_row(rec, 1.0e9 + i / 100.0)))
    lines.append("# end records=%d" % a.size)
    p = tmp_path / "mon.csv"
    p.write_text("\n".join(lines) + "\n")
    s = calibrate.fit_file(str(p), out_json=str(tmp_path / "c.json"))
    assert sorted(s["fingers"]) == ["1", "3"]
    assert all(s["fingers"][k]["n"] <= a.size - 100 for k in ("1", "3"))  # only the SWEEP rows
    obj = calibrate.load_calibration(str(tmp_path / "c.json"))
    g = list(np.linspace(0, 120, 25))
    pred = calibrate.predict(obj, g)
    for k, curve in curves.items():
        assert np.abs(np.array(pred[str(k)]) - curve(np.array(g))).max() < NOISE_N


def test_fit_max_degree_limits_the_comparison(tmp_path, capsys):
    csv = write_sweep(tmp_path / "s.csv", curves={2: CURVES["saturating"][0]})
    code, out, err = run_cli(
        capsys, "calibrate", "fit", str(csv), "-o", str(tmp_path / "c.json"), "--json", "--max-degree", "4"
    )
    assert code == 0, err
    f = json.loads(out)["fingers"]["2"]
    assert f["degrees"] == [1, 2, 3, 4] and len(f["bic"]) == 4 and f["degree"] <= 4
    code, _, err = run_cli(capsys, "calibrate", "fit", str(csv), "-o", str(tmp_path / "d.json"), "--max-degree", "11")
    assert code == 1 and "--max-degree" in err and not (tmp_path / "d.json").exists()
