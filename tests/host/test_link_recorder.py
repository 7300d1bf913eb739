# SPDX-License-Identifier: MIT
"""TelemetryRecorder and the monitor loop: nothing received is lost on Ctrl-C, unplug, board reset or a
full disk (issue 7, host side). Uses the fake board of test_link_fake on a real pty."""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fulldisk import FullDisk
from softhand import link, monitor
from softhand.recorder import RecorderError, TelemetryRecorder, read_csv, COLUMNS
from test_link_fake import FakeBoard, fake  # noqa: F401  (fixture)

pytestmark = pytest.mark.timeout(60)
ROOT = Path(__file__).resolve().parents[2]


def _rec(seq):
    return {
        "seq": seq,
        "t_ms": seq * 10,
        "hand_state": 2,
        "fault_code": 0,
        "fault_finger": 0,
        "preset": 0,
        "fingers": [
            {
                "state": 2,
                "status": 3,
                "angle_cdeg": 1000 + i,
                "fm_mN": 1,
                "fi_mN": 2,
                "fc_mN": 3,
                "target_mN": 500,
                "duty_u16": 30000,
                "bend_raw": 5,
                "force_raw": 6,
                "press_raw": -1,
            }
            for i in range(3)
        ],
    }


def test_format_header_rows_and_end_line(tmp_path):
    p = tmp_path / "r.csv"
    r = TelemetryRecorder(p, meta={"board": "b1", "firmware": "0.1.0", "protocol": 1, "calibration": "deadbeef"})
    for s in range(5):
        r.write(_rec(s), host_time_s=100.0 + s)
    r.event({"ev": "state", "state": 3, "_host_time": 104.5})
    r.close(reason="duration", stats={"records": 5, "gaps": 0})
    meta, rows, notes = read_csv(p)
    assert meta["board"] == "b1" and meta["firmware"] == "0.1.0" and meta["calibration"] == "deadbeef"
    assert meta["columns"] == ",".join(COLUMNS) and "date" in meta
    assert [r["seq"] for r in rows] == [0, 1, 2, 3, 4]
    assert rows[2]["f3_angle_cdeg"] == 1002 and rows[0]["host_time_s"] == 100.0
    assert notes[0].startswith("event 104.500000") and '"state": 3' in notes[0]
    assert notes[-1].startswith("end ") and "records=5" in notes[-1] and "reason=duration" in notes[-1]


def test_flushes_within_half_a_second_without_close(tmp_path):
    p = tmp_path / "r.csv"
    r = TelemetryRecorder(p, flush_s=0.2)
    r.write(_rec(0))
    time.sleep(0.25)
    r.write(_rec(1))  # the write after flush_s flushes both
    assert len(read_csv(p)[1]) == 2
    r.write(_rec(2))
    time.sleep(0.25)
    r.poll()  # a quiet stream still lands
    assert len(read_csv(p)[1]) == 3
    r.close()


def test_disk_full_keeps_whole_rows_and_says_so(tmp_path):
    p = tmp_path / "r.csv"
    r = TelemetryRecorder(p, flush_s=0.0, opener=lambda path: FullDisk(path, 3000))
    with pytest.raises(RecorderError) as ei:
        for s in range(1000):
            r.write(_rec(s))
    assert "No space" in str(ei.value) or "ENOSPC" in str(ei.value) or "space" in str(ei.value)
    assert isinstance(r.failed, OSError) and r.failed.errno == errno.ENOSPC
    r.close()
    meta, rows, _ = read_csv(p)  # parses: no half row left at the end
    assert 0 < len(rows) == r.rows_on_disk < 1000
    assert [x["seq"] for x in rows] == list(range(len(rows)))
    assert p.read_bytes().endswith(b"\n")


class _CtrlC(BaseException):
    """Stands in for KeyboardInterrupt (also not an Exception) without stopping pytest."""


def test_close_cut_short_then_called_again_writes_one_end_line(tmp_path, monkeypatch):
    """A Ctrl-C while close() writes the end line, then close() again (a finally): one end line, not two."""
    from softhand import recorder as recmod

    p = tmp_path / "r.csv"
    r = TelemetryRecorder(p, flush_s=0.0)
    for s in range(3):
        r.write(_rec(s))
    real = recmod.write_all

    def interrupted_after_the_end_line(f, data):
        n = real(f, data)
        if b"# end " in bytes(data):
            raise _CtrlC
        return n

    monkeypatch.setattr(recmod, "write_all", interrupted_after_the_end_line)
    with pytest.raises(_CtrlC):
        r.close(reason="ctrl-c")
    monkeypatch.setattr(recmod, "write_all", real)
    r.close(reason="again")
    _, rows, notes = read_csv(p)
    assert len(rows) == 3 and [n for n in notes if n.startswith("end ")] == [notes[-1]]
    assert "reason=ctrl-c" in notes[-1]


def test_monitor_board_reset_is_noted_and_recording_continues(fake, tmp_path):
    fb = fake(tele_hz=200)
    p = tmp_path / "m.csv"
    with link.Board.open(fb.path) as b:
        b.hello()
        rec = TelemetryRecorder(p, meta={"board": "fake"})

        def reset_later():
            time.sleep(0.4)
            fb.out('EV {"ev": "boot", "fw": "9.9.9"}\n')
            fb.seq = 0

        import threading

        threading.Thread(target=reset_later, daemon=True).start()
        reason, code = monitor.run_monitor(b, duration=1.0, rate_hz=200, recorder=rec)
        rec.close(reason=reason, stats=b.stats)
        stats = dict(b.stats)
    assert reason == "duration" and code == monitor.EXIT_FAILED  # a reset makes the recording exit 1
    assert stats["resets"] == 1
    meta, rows, notes = read_csv(p)
    assert len(rows) == stats["records"] > 50
    assert any("board reset" in n for n in notes)
    # telemetry was asked for again after the reset ("tele 200" sent twice), then switched off
    assert fb.received.count(b"tele 200\n") == 2 and fb.received.endswith(b"tele 0\n")


def test_monitor_unplug_keeps_everything(fake, tmp_path):
    fb = fake(tele_hz=200)
    p = tmp_path / "m.csv"
    with link.Board.open(fb.path) as b:
        b.hello()
        rec = TelemetryRecorder(p)
        import threading

        threading.Timer(0.5, fb.unplug).start()
        reason, code = monitor.run_monitor(b, duration=5.0, rate_hz=200, recorder=rec)
        rec.close(reason=reason, stats=b.stats)
        n = b.stats["records"]
    assert reason.startswith("port:") and code == monitor.EXIT_BOARD
    rows = read_csv(p)[1]
    assert len(rows) == n > 20
    assert [r["seq"] for r in rows] == list(range(rows[0]["seq"], rows[0]["seq"] + n))


def test_monitor_cli_ctrl_c_keeps_every_record(fake, tmp_path):
    """The real CLI in a subprocess, stopped with SIGINT mid-recording: exit 0, all records in the file."""
    fb = fake()
    p = tmp_path / "c.csv"
    env = dict(os.environ, SOFTHAND_PORT=fb.path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "softhand", "monitor", "--record", str(p), "--rate", "200", "--json", "--quiet"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 10
    while fb.seq < 200 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    import json

    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["reason"] == "ctrl-c" and "stopped by Ctrl-C" in err
    meta, rows, notes = read_csv(p)
    assert summary["records"] == len(rows) == summary["rows_in_file"] >= 150
    assert summary["gaps"] == 0 and summary["crc_errors"] == 0
    assert "reason=ctrl-c" in notes[-1]
