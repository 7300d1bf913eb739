# SPDX-License-Identifier: MIT
"""`softhand calibrate record|fit|flash|bend` through the real serial path (pyserial on a pseudo-terminal)
against a scripted board that speaks DESIGN.md's wire protocol and sweeps a finger whose internal force is a
known curve. The same commands against the real firmware on the simulated hand are in test_calibrate_sim.py.
Budget: ~10 s.
"""

import json
import os
import select
import threading
import tty

import numpy as np
import pytest

from softhand import calibrate, cli
from softhand.link import crc16_ccitt_false
from softhand_shared import calib as calibmod
from softhand_shared import sensors

pytestmark = pytest.mark.timeout(120)


def curve_n(finger, a_deg):
    """The scripted hand's internal force (N) at a bend angle: a different rising curve per finger."""
    a = np.asarray(a_deg, dtype=float)
    return (0.25 * (np.exp(a / 50.0) - 1.0), 3.0 * (1.0 - np.exp(-a / 45.0)), 2.0e-4 * a**2)[finger - 1]


class SweepBoard:
    """A pty board: hello, tele, calib show/begin/data/commit/abort, raw, vent, sweep (telemetry of a ramp
    0 -> 120 deg and back, F_m = curve + noise, encoded as the firmware would with nominal sensors)."""

    RECORDS_PER_CYCLE = 1200

    def __init__(self, seed=0):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        self._slave = slave
        self.rng = np.random.default_rng(seed)
        self.lock = threading.Lock()
        self.stop_flag = False
        self.stored = None
        self.upload = None
        self.sweeping = None  # (fingers, total records, emitted)
        self.seq = 0
        self.lines = []
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def out(self, text):
        with self.lock:
            os.write(self.master, text.encode())

    def close(self):
        self.stop_flag = True
        self.thread.join(timeout=2)
        os.close(self.master)
        os.close(self._slave)

    def _cal_fingers(self):
        obj = self.stored
        return [None] * 3 if obj is None else obj["fingers"]

    def _divider(self):
        return sensors.NOMINAL_DIVIDER_OHM if self.stored is None else self.stored["divider_ohm"]

    def _record(self, angles_deg):
        parts = ["T", self.seq % (1 << 24), 10 * self.seq, 5, 0, 0, -1]
        for i in range(3):
            a = angles_deg[i]
            if a is None:
                parts += [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1]
                continue
            fm = max(0.0, float(curve_n(i + 1, a)) + self.rng.normal(0, 0.15))
            # counts a 47 kOhm divider would read with a 30/70 kOhm flex and a 12.5 mN/uS FSR (the nominal values)
            r_bend = 30000 + 40000 * a / 90.0
            bend = int(round(65535 * 47000 / (r_bend + 47000)))
            g_us = fm * 1000.0 / 12.5 + 0.05
            force = int(round(65535 * 47000 / (1e6 / g_us + 47000)))
            fc = self._cal_fingers()[i]
            ang, fmn = sensors.finger_values(bend, force, fc, self._divider())
            parts += [5, 1, ang, fmn, 0, fmn, 0, int(a * 400) % 65536, bend, force, -1]
        body = ",".join(str(p) for p in parts)
        self.seq += 1
        return "%s*%04X\n" % (body, crc16_ccitt_false(body.encode()))

    def _handle(self, line):
        self.lines.append(line)
        t = line.split(" ")
        name = t[0]
        if name == "hello":
            self.out(
                'OK hello {"proto": 1, "fw": "test-1.0", "board": "pty-sweep", "calib": %s}\n'
                % ("true" if self.stored else "false")
            )
        elif name == "tele":
            self.out('OK tele {"hz": %s}\n' % t[1])
        elif name == "vent":
            self.sweeping = None
            self.out('OK vent {"vented": true}\n')
        elif line == "calib show":
            self.out(
                "OK calib %s\n"
                % json.dumps(
                    {
                        "valid": self.stored is not None,
                        "reason": None if self.stored else "no /calib.json",
                        "calibration": self.stored,
                    }
                )
            )
        elif t[:2] == ["calib", "begin"]:
            self.upload = [int(t[2]), t[3], b""]
            self.out('OK calib {"nbytes": %s}\n' % t[2])
        elif t[:2] == ["calib", "data"]:
            self.upload[2] += bytes.fromhex(t[2])
            self.out('OK calib {"have": %d}\n' % len(self.upload[2]))
        elif line == "calib commit":
            n, crc, data = self.upload
            obj, why = calibmod.loads(data)
            if len(data) != n or calibmod.crc32_hex(data) != crc or obj is None:
                self.out("ERR calib calib %s\n" % (why or "crc32 mismatch"))
            else:
                self.stored = obj
                self.out('OK calib {"checksum": "%s"}\n' % obj["checksum"])
        elif name == "sweep":
            fingers = [1, 2, 3] if t[1] == "all" else [int(t[1])]
            total = self.RECORDS_PER_CYCLE * int(t[2])
            self.out('OK sweep {"fingers": %s, "cycles": %s, "duration_ms": %d}\n' % (fingers, t[2], total * 2))
            self.sweeping = [fingers, total, 0]
        elif name == "raw":
            self.out('OK raw {"bend": [40000, 40000, 40000], "force": [100, 100, 100], "press": [-1, -1, -1]}\n')
        else:
            self.out("ERR %s unknown no such command\n" % name)

    def _run(self):
        buf = b""
        while not self.stop_flag:
            r, _, _ = select.select([self.master], [], [], 0.002)
            if r:
                try:
                    buf += os.read(self.master, 4096)
                except OSError:
                    return
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    self._handle(line.rstrip(b"\r").decode())
            sw = self.sweeping
            if sw is not None:
                fingers, total, k = sw
                burst = []
                for _ in range(20):  # 20 records per 2 ms: a fast but paced stream
                    if k >= total:
                        break
                    phase = (k % self.RECORDS_PER_CYCLE) / self.RECORDS_PER_CYCLE
                    a = 120.0 * (0.5 - 0.5 * np.cos(2 * np.pi * phase))
                    burst.append(self._record([a if (i + 1) in fingers else None for i in range(3)]))
                    k += 1
                sw[2] = k
                self.out("".join(burst))
                if k >= total:
                    self.sweeping = None
                    self.out("".join('EV {"ev": "sweep_done", "finger": %d}\n' % f for f in fingers))


@pytest.fixture
def board():
    b = SweepBoard()
    yield b
    b.close()


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_record_fit_flash_predict_over_the_serial_path(board, tmp_path, capsys):
    csv = tmp_path / "sweep.csv"
    code, out, err = run_cli(
        capsys, "calibrate", "record", "--port", board.path, "--finger", "all", "--cycles", "2", "-o", str(csv)
    )
    assert code == 0, err
    assert "100 %" in err and "rows" in err  # the progress bar, on stderr
    assert "sweep all 2" in board.lines
    text = csv.read_text().splitlines()
    assert text[0] == "# softhand calibration sweep"
    head = [l for l in text if l.startswith("#")]
    assert "# board: pty-sweep" in head and "# firmware: test-1.0" in head and "# protocol: 1" in head
    assert any(l.startswith("# calibration: none (no /calib.json") for l in head)
    assert any(l.startswith("# date: 20") for l in head)
    cols = next(l for l in text if not l.startswith("#")).split(",")
    for c in ("finger", "angle_deg", "force_n", "t_ms", "seq", "bend_raw", "force_raw", "duty_u16"):
        assert c in cols
    assert text[-1].startswith("# end rows=7200 ")
    sweep = calibrate.read_sweep_csv(str(csv))
    assert sweep.fingers == [1, 2, 3] and all(len(sweep.rows[f]["seq"]) == 2400 for f in (1, 2, 3))
    assert not (tmp_path / "sweep.csv.part").exists()

    cal = tmp_path / "calib.json"
    code, out, err = run_cli(capsys, "calibrate", "fit", str(csv), "-o", str(cal), "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["base"].startswith("nominal sensor values")
    obj = calibrate.load_calibration(str(cal))
    assert obj["fingers"][0]["bend"] == {"r0_ohm": 30000, "r90_ohm": 70000}

    code, out, err = run_cli(capsys, "calibrate", "flash", str(cal), "--port", board.path, "--json")
    assert code == 0, err
    assert json.loads(out)["checksum"] == obj["checksum"] and board.stored == obj

    code, out, err = run_cli(capsys, "calibrate", "predict", str(cal), "--angles", "10,40,70,100", "--json")
    pred = json.loads(out)
    for f in (1, 2, 3):
        # the angle map's integer rounding and the FSR's count resolution add a little to the noise
        assert np.abs(np.array(pred[str(f)]) - curve_n(f, [10, 40, 70, 100])).max() < 0.15, f

    # a second recording names the calibration now in force and embeds it for `fit` to build on
    code, out, err = run_cli(
        capsys,
        "calibrate",
        "record",
        "--port",
        board.path,
        "--finger",
        "2",
        "--cycles",
        "1",
        "-o",
        str(tmp_path / "s2.csv"),
        "--json",
    )
    assert code == 0, err
    rec = json.loads(out)
    assert rec["rows"] == {"2": 1200} and rec["gaps"] == 0 and rec["crc_errors"] == 0
    head = [l for l in (tmp_path / "s2.csv").read_text().splitlines() if l.startswith("#")]
    assert "# calibration: %s" % obj["checksum"] in head
    s2 = calibrate.fit_file(str(tmp_path / "s2.csv"))
    assert s2["base"] == "calibration recorded in the CSV header" and list(s2["fingers"]) == ["2"]


def test_bend_with_multimeter_values_and_flash(board, tmp_path, capsys):
    out_json = tmp_path / "bend.json"
    code, out, err = run_cli(
        capsys,
        "calibrate",
        "bend",
        "--port",
        board.path,
        "--finger",
        "2",
        "--r0",
        "28000",
        "--r90",
        "75000",
        "-o",
        str(out_json),
        "--flash",
        "--json",
    )
    assert code == 0, err
    res = json.loads(out)
    obj = calibrate.load_calibration(str(out_json))
    assert obj["fingers"][1]["bend"] == {"r0_ohm": 28000, "r90_ohm": 75000}
    assert obj["fingers"][0]["bend"] == {"r0_ohm": 30000, "r90_ohm": 70000}  # nominal, untouched
    assert res["flashed"] == obj["checksum"] and board.stored == obj


def test_bend_refuses_values_the_board_would_reject(tmp_path, capsys):
    out_json = tmp_path / "bend.json"
    # r90 below r0: the calibration check refuses it (before any board is needed)
    code, out, err = run_cli(capsys, "calibrate", "bend", "--r0", "50000", "--r90", "40000", "-o", str(out_json))
    assert code == 1 and "r90_ohm" in err and not out_json.exists()
    code, out, err = run_cli(capsys, "calibrate", "bend", "--r0", "50000", "-o", str(out_json))
    assert code == 1 and "both --r0 and --r90" in err and not out_json.exists()


def test_flash_refused_by_the_board_is_reported(board, tmp_path, capsys, monkeypatch):
    cal = tmp_path / "c.json"
    cal.write_text(calibmod.dumps(calibmod.example_calibration()))
    # the board answers a different checksum than the file's: the host must notice
    orig = board._handle

    def lying(line):
        if line == "calib commit":
            board.out('OK calib {"checksum": "0badf00d"}\n')
        else:
            orig(line)

    board._handle = lying
    code, out, err = run_cli(capsys, "calibrate", "flash", str(cal), "--port", board.path)
    assert code == 1 and "0badf00d" in err


def test_record_on_a_port_that_does_not_exist(tmp_path, capsys):
    code, out, err = run_cli(
        capsys, "calibrate", "record", "--port", str(tmp_path / "ttyNONE"), "-o", str(tmp_path / "x.csv")
    )
    assert code == 3 and "cannot open" in err and not (tmp_path / "x.csv").exists()


def test_record_interrupted_vents_and_keeps_the_partial_file(board, tmp_path, capsys, monkeypatch):
    from softhand import calibrate_cli as cal  # the CLI looks progress_bar up in its own module

    seen = []

    def impatient(stream=None, width=30):
        def show(frac, rows):
            seen.append(rows)
            if rows > 500:
                raise KeyboardInterrupt  # what Ctrl-C does in the middle of a recording

        return show

    monkeypatch.setattr(cal, "progress_bar", impatient)
    out = tmp_path / "s.csv"
    code, _, err = run_cli(capsys, "calibrate", "record", "--port", board.path, "--cycles", "3", "-o", str(out))
    assert code == 130 and "interrupted" in err
    assert not out.exists()  # not a complete sweep: never under the real name
    part = (tmp_path / "s.csv.part").read_text().splitlines()
    rows = [l for l in part if l and not l.startswith("#")][1:]
    assert len(rows) >= 500 and "vent" in board.lines  # the board was told to stop the ramp


@pytest.mark.parametrize(
    "argv,msg",
    [
        (["--cycles", "0"], "--cycles must be 1..100"),
        (["--finger", "4"], "--finger must be 1, 2, 3 or all"),
    ],
)
def test_record_bad_arguments_refused_before_the_board(tmp_path, capsys, argv, msg):
    out = tmp_path / "s.csv"
    code, _, err = run_cli(capsys, "calibrate", "record", "--port", str(tmp_path / "nope"), "-o", str(out), *argv)
    assert code == 1 and msg in err and not out.exists()
