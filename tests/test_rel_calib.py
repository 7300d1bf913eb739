# SPDX-License-Identifier: MIT
"""Reliability: bad calibration files are refused by the host before flashing and by the board at boot.

BAD_FILES (21 kinds: truncated at 4 points, wrong checksum, schema, version, NaN / float / huge
coefficients, degree above the maximum, coefficients whose fixed-point evaluation would leave the small-int
range, thresholds, divider, domain and bend span out of range, an unknown field, a missing field, two
fingers, over 4096 bytes, not JSON, empty) are, each one, with its checksum recomputed wherever the JSON
allows so that the targeted check is the one that refuses:

1. given to ``softhand calibrate flash --port PTY FILE`` (the real CLI, a subprocess): exit code non-zero,
   the reason on stderr, and not one byte written to the port;
2. copied by hand over /calib.json of a board (the firmware on the VM, then a power-up): the board
   refuses it (calib_reason says why), never actuates on it, and falls back to the last good calibration:
   /calib.json.good, the copy of the file the hand copy overwrote (not /calib.json.bak, the one before the
   last commit) -- or, when it has none, refuses every closed-loop command (ERR calib) and keeps the valves
   at 0;
3. the same hand copy with the real ``mpremote cp`` onto the virtual board, then a soft reset, and the board
   asked over its serial port.
"""

import json
import os
import pty
import subprocess
import sys
import time

import pytest

from softhand_shared import calib

from vmrun import run_vm

pytestmark = pytest.mark.timeout(200)


def _good(th=(300, 300, 300), preset="plastic_cup"):
    import fwplant

    return fwplant.test_calibration(thresholds=th, preset=preset)


def _body(c):
    return {k: json.loads(json.dumps(v)) for k, v in c.items() if k != "checksum"}


def _reseal(mut):
    b = _body(_good())
    mut(b)
    return calib.dumps(calib.seal(b)).encode()


def _textual(good_text, old, new):
    """Replace inside the canonical text and recompute the checksum over the changed body text, so the
    checksum matches what a careless tool would write (NaN is not canonical JSON, seal() refuses it)."""
    obj = json.loads(good_text)
    body = _body(obj)
    t = calib.canonical(body)
    assert old in t
    t = t.replace(old, new, 1)
    crc = calib.crc32_hex(t.encode())
    return (t[:-1] + ',"checksum":"%s"}\n' % crc).encode()


def bad_files():
    good = calib.dumps(_good()).encode()
    c0 = _good()["fingers"][0]["internal"]["coef_q6"][0]
    out = []
    for frac in (0.25, 0.5, 0.9):
        out.append(("truncated_%d%%" % int(frac * 100), good[: int(len(good) * frac)]))
    out.append(("truncated_last_brace", good.rstrip(b"\n")[:-1]))
    i = good.index(b'"checksum":"') + 12
    flip = b"0" if good[i : i + 1] != b"0" else b"1"
    out.append(("wrong_checksum", good[:i] + flip + good[i + 1 :]))
    out.append(("wrong_schema", _reseal(lambda b: b.update(schema="softhand-calibration"))))
    out.append(("wrong_version", _reseal(lambda b: b.update(version=3))))  # the board reads 1 and 2
    out.append(("nan_coefficient", _textual(good, '"coef_q6":[%d,' % c0, '"coef_q6":[NaN,')))
    out.append(("inf_coefficient", _textual(good, '"coef_q6":[%d,' % c0, '"coef_q6":[Infinity,')))
    out.append(("float_coefficient", _textual(good, '"coef_q6":[%d,' % c0, '"coef_q6":[%d.5,' % c0)))
    out.append(("huge_coefficient", _reseal(lambda b: b["fingers"][0]["internal"]["coef_q6"].__setitem__(0, 2**40))))

    def deg11(b):
        b["fingers"][1]["internal"]["degree"] = 11
        b["fingers"][1]["internal"]["coef_q6"] = [1000] * 12

    out.append(("degree_above_max", _reseal(deg11)))

    def overflow(b):
        # every |c| below the per-coefficient limit (2**29), but Horner's sum would pass 2**30
        b["fingers"][2]["internal"]["degree"] = 10
        b["fingers"][2]["internal"]["coef_q6"] = [2**27] * 11

    out.append(("evaluation_leaves_small_int", _reseal(overflow)))
    out.append(("threshold_too_low", _reseal(lambda b: b["fingers"][0].update(threshold_mN=10))))
    out.append(("threshold_too_high", _reseal(lambda b: b["fingers"][1].update(threshold_mN=100000))))
    out.append(("divider_out_of_range", _reseal(lambda b: b.update(divider_ohm=10))))
    out.append(("domain_half_too_small", _reseal(lambda b: b["fingers"][0]["internal"].update(half_cdeg=50))))

    def span(b):
        b["fingers"][0]["bend"]["r90_ohm"] = b["fingers"][0]["bend"]["r0_ohm"]

    out.append(("bend_span_zero", _reseal(span)))
    out.append(("unknown_field", _reseal(lambda b: b.update(threshhold_mN=400))))
    out.append(("missing_field", _reseal(lambda b: b.pop("divider_ohm"))))
    out.append(("two_fingers", _reseal(lambda b: b.update(fingers=b["fingers"][:2]))))
    out.append(("over_4096_bytes", good.rstrip(b"\n") + b" " * 4200 + b"\n"))
    out.append(("not_json", b"\x00\xff softhand calibration? \x80\n"))
    out.append(("empty", b""))
    return out


def test_every_bad_file_is_refused_by_the_shared_validator():
    """21+ kinds; each refused with a one-line reason (printed). The firmware and the host call this."""
    n = 0
    for name, data in bad_files():
        obj, reason = calib.loads(data)
        assert obj is None and reason and "\n" not in reason, (name, reason)
        assert _reason_word(name) in reason, (name, reason)
        print("  %-28s -> %s" % (name, reason))
        n += 1
    print("bad calibration kinds: %d" % n)
    assert n >= 21


# ------------------------------------------------------------------------------------------- host
def _flash_cli(path, dev):
    e = dict(os.environ, SOFTHAND_PORT=dev)
    return subprocess.run(
        [sys.executable, "-m", "softhand", "calibrate", "flash", "--port", dev, str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        env=e,
    )


REASON = {  # a word the refusal must contain: the targeted check is the one that refused
    "truncated": "JSON",
    "wrong_checksum": "checksum",
    "wrong_schema": "schema",
    "wrong_version": "version",
    "nan_coefficient": "coef_q6",
    "inf_coefficient": "coef_q6",
    "float_coefficient": "integer",
    "huge_coefficient": "beyond",
    "degree_above_max": "degree",
    "evaluation_leaves_small_int": "small-int",
    "threshold_too_low": "threshold_mN",
    "threshold_too_high": "threshold_mN",
    "divider_out_of_range": "divider",
    "domain_half_too_small": "half_cdeg",
    "bend_span_zero": "r90_ohm",
    "unknown_field": "unknown field",
    "missing_field": "missing",
    "two_fingers": "fingers",
    "over_4096_bytes": "too large",
    "not_json": "UTF-8",
    "empty": "empty",
}


def _reason_word(name):
    return REASON[name.split("_")[0] if name.startswith("truncated") else name]


def test_host_refuses_before_flashing(tmp_path, capsys):
    """Each bad file (24): `softhand calibrate flash --port PTY FILE` (the CLI's main, in-process; two of
    them also as a real subprocess) exits 1 with the reason on stderr, and the port receives no byte."""
    from softhand import cli

    master, slave = pty.openpty()
    dev = os.ttyname(slave)
    os.set_blocking(master, False)
    n = 0
    try:
        for name, data in bad_files():
            p = tmp_path / (name + ".json")
            p.write_bytes(data)
            rc = cli.main(["calibrate", "flash", "--port", dev, str(p)])
            err = capsys.readouterr().err
            assert rc == 1 and "invalid calibration" in err and _reason_word(name) in err, (name, rc, err)
            n += 1
            if name in ("truncated_50%", "evaluation_leaves_small_int"):
                sp = _flash_cli(p, dev)
                assert sp.returncode == 1 and _reason_word(name) in sp.stderr, (name, sp.stderr)
        time.sleep(0.1)
        try:
            sent = os.read(master, 65536)
        except BlockingIOError:
            sent = b""
    finally:
        os.close(master)
        os.close(slave)
    assert sent == b"", ("bytes reached the port", sent[:200])
    print("host refused %d bad files, %d bytes sent to the port" % (n, len(sent)))


# ------------------------------------------------------------------------------------------- board (VM)
BOARD_SCRIPT = r"""
import json, os
import fwplant
from softhand_shared import calib
D = %(dir)r
A = %(a)r
B = %(b)r
BAD = %(bad)r
os.chdir(D)

def clean():
    for n in os.listdir("."):
        os.remove(n)

AOBJ = json.loads(A)

def rig():
    r = fwplant.Rig("calib.json", calib_obj=AOBJ)   # the plant is the hand A describes, whatever the file says
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    return r

def commit(r, text):
    crc = calib.crc32_hex(text.encode())
    assert r.cmd("calib begin %%d %%s" %% (len(text), crc)).startswith("OK")
    hx = "".join("%%02x" %% b for b in text.encode())
    for i in range(0, len(hx), 128):
        assert r.cmd("calib data " + hx[i:i + 128]).startswith("OK")
    rep = r.cmd("calib commit")
    assert rep.startswith("OK calib"), rep

out = []
for name, data in BAD:
    data = bytes(data)
    # (a) history A then B by the protocol, then the bad file copied by hand over /calib.json
    clean()
    f = open("calib.json", "w"); f.write(A); f.close()
    r = rig()
    commit(r, B)                      # /calib.json = B = /calib.json.good, /calib.json.bak = A
    f = open("calib.json", "wb"); f.write(data); f.close()
    r = rig()                         # power-up
    h = r.ctl.hand
    res = {"name": name, "a_ok": h.calib_ok, "a_src": h.calib_source, "a_ck": h.calib_checksum,
           "a_note": h.calib_reason, "a_status": json.loads(r.cmd("status")[10:])}
    g = r.cmd("grasp plastic_cup")
    r.run_ms(3000)
    res["a_grasp"] = g[:8]
    res["a_left"] = open("calib.json", "rb").read() == data   # the bad file is left for inspection
    # (c) the first calibration the board ever had, by the protocol (no .bak), then the bad copy
    clean()
    r = rig()
    commit(r, B)
    res["c_files"] = sorted(os.listdir("."))
    f = open("calib.json", "wb"); f.write(data); f.close()
    r = rig()
    h = r.ctl.hand
    res["c_ok"] = h.calib_ok
    res["c_src"] = h.calib_source
    res["c_ck"] = h.calib_checksum
    # (b) the bad file is the only calibration
    clean()
    f = open("calib.json", "wb"); f.write(data); f.close()
    r = rig()
    h = r.ctl.hand
    res["b_ok"] = h.calib_ok
    res["b_reason"] = h.calib_reason
    g = r.cmd("grasp plastic_cup")
    t = r.cmd("target 500 500 1000")
    r.run_ms(1000)
    res["b_grasp"] = g.strip()
    res["b_target"] = t[:15]
    res["b_duties"] = r.duties()
    res["b_tele_fault"] = r.ctl.tele[3]
    res["b_status_calib"] = json.loads(r.cmd("status")[10:])["calib"]
    out.append(res)
print("RESULT " + json.dumps(out))
"""


@pytest.mark.vm
def test_board_refuses_hand_copied_files(tmp_path):
    """Each bad file copied over /calib.json: the board boots, refuses it and keeps its LAST good
    calibration, the one the copy overwrote (source "good", checksum of B, not the older A in .bak), also
    when B was the first calibration it ever had; status says calib true, source good, and why
    /calib.json was refused. With no good one left: ERR calib for grasp and target, valves 0, telemetry
    fault CALIB, status says calib false with the reason."""
    import fwplant

    lib = fwplant.compile_mpy(tmp_path / "lib")
    d = tmp_path / "flash"
    d.mkdir()
    a = _good()
    b = _good((350, 350, 350), "paper_cup")
    bad = [(n, list(x)) for n, x in bad_files()]
    out = run_vm(
        BOARD_SCRIPT % {"dir": str(d), "a": calib.dumps(a), "b": calib.dumps(b), "bad": bad},
        path=[lib],
        heapsize="1m",
        timeout=150,
    )
    res = json.loads(out.split("RESULT ", 1)[1])
    assert len(res) == len(bad)
    for r in res:
        assert r["a_ok"] == 1 and r["a_src"] == "good" and r["a_ck"] == b["checksum"], r
        st = r["a_status"]
        assert st["calib"] is True and st["calib_source"] == "good", st
        assert st["calib_reason"].startswith("calib.json") and "using calib.json.good" in st["calib_reason"], st
        assert r["a_grasp"] == "OK grasp" and r["a_left"], r
        assert r["c_files"] == ["calib.json", "calib.json.good"], r
        assert r["c_ok"] == 1 and r["c_src"] == "good" and r["c_ck"] == b["checksum"], r
        assert r["b_ok"] == 0 and r["b_reason"], r
        assert r["b_grasp"].startswith("ERR grasp calib ") and r["b_target"].startswith("ERR target"), r
        assert r["b_duties"] == [0, 0, 0] and r["b_tele_fault"] == 6 and r["b_status_calib"] is False, r
        print("  %-28s board: %s" % (r["name"], r["b_reason"][:110]))
    print(
        "board refused %d hand-copied bad files; each time it kept the last good calibration (.good), "
        "also after a first-ever commit" % len(res)
    )


# ------------------------------------------------------------------------------------------- mpremote
@pytest.mark.vm
@pytest.mark.timeout(180)
def test_mpremote_copy_onto_the_virtual_board(tmp_path):
    """The real mpremote copies 3 bad files (truncated, NaN, huge coefficient) onto the virtual board and
    soft-resets it: each time the board says the file is invalid and runs on the last good calibration
    (B, the one the copy overwrote), and `softhand status` says so."""
    from softhand import calibrate, link
    from test_host_commands import _flash_with_firmware
    from test_vboard_common import mp
    from softhand_sim.vboard import VirtualBoard

    flash = tmp_path / "flash"
    flash.mkdir()
    (tmp_path / "mpy").mkdir()
    _flash_with_firmware(flash, tmp_path / "mpy")
    a = _good()
    b = _good((350, 350, 350), "paper_cup")
    (flash / "calib.json").write_text(calib.dumps(a))
    # heap: the subject is the calibration path over the serial link, not the heap budget (test_fw_heap)
    vb = VirtualBoard(flash, object="none", plant_seed=3, seed=5, heapsize="512k")
    dev = vb.start()
    try:
        with link.Board.open(dev) as bd:
            bd.ensure_running(timeout=30)
            assert calibrate.flash_calibration(bd, b) == b["checksum"]  # .bak = A, calib.json = B
        kinds = dict(bad_files())
        for name in ("truncated_50%", "nan_coefficient", "huge_coefficient"):
            p = tmp_path / (name + ".json")
            p.write_bytes(kinds[name])
            mp(dev, "cp", str(p), ":calib.json", "+", "soft-reset", timeout=40)
            with link.Board.open(dev) as bd:
                bd.ensure_running(timeout=30)
                st = bd.status()
                show = bd.command("calib show")
            print(
                "  mpremote cp %-20s -> calib %s source %s checksum %s"
                % (name, st["calib"], st["calib_source"], show["checksum"])
            )
            assert st["calib"] is True and st["calib_source"] == "good", st
            assert st["calib_reason"].endswith("using /calib.json.good"), st
            assert show["checksum"] == b["checksum"], show
            # what `softhand status` prints for it (exactly the CLI's code path, on this port)
            proc = subprocess.run(
                [sys.executable, "-m", "softhand", "status", "--port", dev], capture_output=True, text=True, timeout=60
            )
            line = [x for x in proc.stdout.splitlines() if x.startswith("calibration:")]
            print("    softhand status: " + line[0] if line else proc.stdout + proc.stderr)
            assert (
                proc.returncode == 0
                and line
                and "valid" in line[0]
                and "WARNING" in line[0]
                and "using /calib.json.good" in line[0]
            ), (proc.returncode, proc.stdout, proc.stderr)
            assert (flash / "calib.json").read_bytes() == kinds[name]
    finally:
        vb.stop()
