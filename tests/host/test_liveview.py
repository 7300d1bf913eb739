# SPDX-License-Identifier: MIT
"""softhand monitor's live view (softhand.liveview) and the next-step hints (softhand.hints), issue 20.

The view is rendered to rich's recording console at a fixed size from a recorded telemetry stream: wire
lines from the shared encoder, some dropped and some damaged, sent over a real pseudo-terminal through
softhand.link (which decodes them and counts lost records and CRC errors), plus a fault event. The hint
table is checked against the firmware's own refusal messages (the controller on CPython, tests/fwplant).
"""

import io
import os
import re
import tty
from pathlib import Path

import pytest
from rich.cells import cell_len
from rich.console import Console

from softhand import hints, link, liveview
from softhand_shared import protocol, teledecode

pytestmark = pytest.mark.timeout(60)

ROOT = Path(__file__).resolve().parents[2]
DROP = {100, 101, 350}  # records never sent: lost
DAMAGE = {200, 500}  # records sent with a wrong CRC: counted as CRC errors and lost


def _fault_tail(line, k):
    """The k-th record of the tail: finger 2's LEAK fault latched, the hand vented."""
    rec = teledecode.decode_telemetry(line)
    rec["seq"] = k
    rec["t_ms"] += 10
    rec["hand_state"], rec["fault_code"], rec["fault_finger"] = protocol.STATE_FAULT, protocol.FAULT_LEAK, 2
    for fd in rec["fingers"]:
        fd["state"], fd["status"], fd["duty_u16"] = protocol.STATE_FAULT, protocol.STATUS_FAULT, 0
    return protocol.TelemetryEncoder().encode_bytes(teledecode.telemetry_values(rec))


def _recorded_stream(with_fault):
    """(lines to write, number of records that are lost) for a 10 s synthetic grasp at 100 Hz."""
    out = []
    last = None
    for k, (_, line) in enumerate(liveview.synthetic_stream(seconds=10.0)):
        last = line
        if k in DROP:
            continue
        if k in DAMAGE:
            line = line.replace(b",", b",9", 1)  # a digit changed in transit: CRC mismatch
        out.append(line)
    if with_fault:
        out.append(b'EV {"ev": "fault", "finger": 2, "code": "LEAK", "channel": "force"}\n')
        for j in range(20):
            last = _fault_tail(last, 1000 + j)
            out.append(last)
    return out, len(DROP) + len(DAMAGE)


def _model_over_link(with_fault=True, **kw):
    """Send the stream through a pty into softhand.link.Board and feed the view's model from it."""
    lines, lost = _recorded_stream(with_fault)
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with link.Board.open(os.ttyname(slave)) as b:
            model = liveview.MonitorModel(stats=b.stats, asked_hz=100, **kw)
            os.write(master, b"".join(lines))
            n_records = sum(1 for x in lines if x.startswith(b"T,")) - len(DAMAGE)
            got = 0
            for kind, item in b.records(timeout=5.0, events=True):
                # host time from the board's clock: a deterministic record rate
                model.feed(kind, item, item["t_ms"] / 1000.0 if kind == "T" else None)
                got += kind == "T"
                if got == n_records:
                    break
            stats = dict(b.stats)
    finally:
        os.close(master)
        os.close(slave)
    assert stats["gaps"] == lost and stats["crc_errors"] == len(DAMAGE)
    return model, lost


def _screen(model, width):
    con = Console(record=True, width=width, file=io.StringIO(), color_system=None)
    con.print(liveview.render(model, width))
    return con.export_text()


def _check_width(text, width):
    lines = text.splitlines()
    assert lines and max(cell_len(x) for x in lines) <= width, "\n".join(x for x in lines if cell_len(x) > width)
    return lines


@pytest.mark.parametrize("width", [80, 160])
def test_view_fits_the_terminal_and_shows_every_finger_fault_rate_and_lost(width):
    model, lost = _model_over_link(
        port="/dev/ttyACM0",
        board="pico",
        firmware="0.1.0",
        calib={"valid": True, "checksum": "df1e0fb0", "reason": None},
    )
    text = _screen(model, width)
    print(text)
    lines = _check_width(text, width)
    assert "fault: LEAK (" in text and "on finger 2, force channel" in text  # spelled out, with where
    assert "calibration: df1e0fb0" in text
    assert "rate 100.0/s (asked 100)" in text and "lost %d " % lost in text and "crc errors 2" in text
    assert "next: softhand clear" in text  # the fault's next step
    rows = [x for x in lines if re.match(r"^[123]  ", x)]
    assert [r[0] for r in rows] == ["1", "2", "3"]
    for r in rows:
        assert "FAULT" in r and re.search(r"[▁▂▃▄▅▆▇█]{8,}", r), r  # state, object, F_c trend
    head = next(x for x in lines if x.startswith("#  state"))
    for col in ("object", "angle°", "F_c N", "target", "duty %", "F_c last 10 s"):
        assert col in head
    if width >= 100:
        assert "F_m N" in head and "F_i N" in head
    else:
        assert "F_m N" not in head  # fewer fields when narrow


@pytest.mark.parametrize("width", [30, 40, 60, 100, 120, 200])
def test_view_never_wider_than_the_terminal(width):
    model, _ = _model_over_link(with_fault=False, calib={"valid": False, "reason": "/calib.json missing"})
    _check_width(_screen(model, width), width)


def test_view_without_calibration_names_the_next_command():
    m = liveview.MonitorModel(
        port="/dev/pts/7", calib={"valid": False, "reason": "/calib.json missing", "checksum": None}, simulated=True
    )
    for now, line in liveview.synthetic_stream(seconds=0.5):
        rec = teledecode.decode_telemetry(line)
        rec["fault_code"], rec["fault_finger"] = protocol.FAULT_CALIB, 0  # how the board shows it
        m.feed("T", rec, now)
    text = _screen(m, 120)
    assert "fault: CALIB (no valid calibration: /calib.json missing)" in text
    assert "calibration: NOT valid: /calib.json missing" in text
    assert "next: softhand demo" in text
    m.simulated = False
    assert "next: softhand calibrate bend, force, record, fit, flash" in _screen(m, 120)
    empty = liveview.MonitorModel()
    assert "(no record yet)" in _screen(empty, 80)


def test_live_view_redraws_in_place():
    """LiveView on a terminal: every frame after the first moves the cursor back up over the last one."""
    buf = io.StringIO()
    con = Console(file=buf, force_terminal=True, width=100, height=40, color_system=None)
    m = liveview.MonitorModel(asked_hz=100)
    with liveview.LiveView(m, console=con, refresh_s=0.0) as v:
        for now, line in liveview.synthetic_stream(seconds=0.2):
            v.feed("T", teledecode.decode_telemetry(line))
    out = buf.getvalue()
    assert out.count("softhand monitor") >= 10 and "\x1b[1A" in out and "\x1b[2K" in out
    plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", out)
    assert plain.rstrip().splitlines()[-1].startswith("3  ")  # the last frame stays: finger 3's row


def test_a_view_that_fails_to_draw_never_stops_the_stream(capsys):
    con = Console(file=io.StringIO(), force_terminal=True, width=100, color_system=None)
    v = liveview.LiveView(liveview.MonitorModel(), console=con, refresh_s=0.0)
    with v:
        v.feed("T", {"seq": 1})  # not a record: the model cannot take it
        v.feed("T", {"seq": 2})
    assert isinstance(v.failed, KeyError) and "monitoring goes on" in capsys.readouterr().err


def test_sparkline_levels_and_gaps():
    s = liveview.sparkline([(t, t) for t in range(0, 1000, 10)], 1000, 1000, 8, 1.0)
    assert len(s) == 8 and list(s) == sorted(s) and s[0] == "▁" and s[-1] in "▇█"
    assert liveview.sparkline([(900, 500)], 1000, 1000, 10, 1.0) == " " * 9 + "▅"
    assert liveview.sparkline([], 1000, 1000, 5, 1.0) == "     "


def test_layout_drops_fm_fi_first_then_trend():
    full, tw = liveview._layout(160)
    assert {c[0] for c in full} >= {"fm", "fi"} and tw > 0
    mid, tw = liveview._layout(80)
    assert "fm" not in {c[0] for c in mid} and tw >= liveview._TREND_MIN
    small, tw = liveview._layout(56)
    assert tw == 0 and "angle" in {c[0] for c in small}
    tiny, tw = liveview._layout(32)
    assert [c[0] for c in tiny] == ["finger", "state", "object", "fc"]


# -- hints ----------------------------------------------------------------------------------------------


def test_every_hint_names_a_softhand_command():
    for key in hints.HINTS:
        for sim in (False, True):
            cmds = [c for c in hints.commands(key, sim, "grasp") if not c.startswith("#")]
            assert cmds and all(c.startswith("softhand ") or c.startswith("export ") for c in cmds), key
            assert "softhand " in hints.format_hint(key, sim, "grasp") and "{cmd}" not in hints.format_hint(key, sim)
            assert hints.short_hint(key, sim).startswith("next: ")
    assert "softhand demo" in hints.format_hint("calib", simulated=True)
    assert "softhand calibrate flash calib.json" in hints.format_hint("calib", simulated=False)
    assert "softhand grasp --soft-reset" in hints.format_hint("repl", cmd="grasp")
    assert set(hints.FAULT_MEANINGS) == set(protocol.FAULT_NAMES)


def test_simulated_board_is_told_by_its_pty(tmp_path):
    master, slave = os.openpty()
    try:
        pts = os.ttyname(slave)
        (tmp_path / "ttySIM").symlink_to(pts)
        assert hints.is_simulated(pts) and hints.is_simulated(str(tmp_path / "ttySIM"))
    finally:
        os.close(master)
        os.close(slave)
    assert not hints.is_simulated("/dev/ttyACM0") and not hints.is_simulated(None)


def test_the_firmwares_refusals_map_to_their_next_command(tmp_path):
    """The real controller's ERR lines (CPython, tests/fwplant): no calibration, fault latched, busy."""
    import fwplant
    from softhand_shared import calib

    def err(reply):
        parts = reply.rstrip("\n").split(" ", 3)
        assert parts[0] == "ERR", reply
        return link.BoardError(parts[1], parts[2], parts[3])

    r = fwplant.Rig(str(tmp_path / "calib.json"))  # no calibration file at all
    assert hints.for_board_error(err(r.cmd("grasp plastic_cup"))) == "calib"
    p = tmp_path / "good.json"
    p.write_text(calib.dumps(fwplant.test_calibration()))
    r = fwplant.Rig(str(p))
    assert r.cmd("grasp plastic_cup").startswith("OK ")
    r.run_ms(50)
    assert hints.for_board_error(err(r.cmd("grasp plastic_cup"))) == "busy"
    r.ctl.hand.fault_all(protocol.FAULT_LEAK, 2, 2)
    e = err(r.cmd("grasp plastic_cup"))
    assert hints.for_board_error(e) == "fault" and "softhand clear" in hints.format_hint("fault")
    assert hints.for_board_error(link.BoardError("set", "range", "kp 9 out of range")) is None


def test_readme_has_the_generated_tables():
    readme = (ROOT / "README.md").read_text()
    assert hints.markdown_table() in readme, "README hints table: paste hints.markdown_table()"
    assert hints.led_table() in readme, "README LED table: paste hints.led_table()"
    buf = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(buf):
        liveview.main(["--width", "110"])
    block = "\n".join(x.rstrip() for x in buf.getvalue().rstrip("\n").splitlines())
    assert "```\n%s\n```" % block in readme, "README view block: paste `python -m softhand.liveview --width 110`"


def test_liveview_module_prints_a_view(capsys):
    assert liveview.main(["--width", "100"]) == 0
    out = capsys.readouterr().out
    _check_width(out, 100)
    assert "HOLDING" in out and "calibration: df1e0fb0" in out


def test_liveview_renders_a_recording(tmp_path):
    from softhand.recorder import TelemetryRecorder

    path = tmp_path / "rec.csv"
    rec = TelemetryRecorder(
        str(path),
        meta={
            "board": "pico",
            "firmware": "0.1.0",
            "protocol": 1,
            "calibration": "none (/calib.json missing)",
            "port": "/dev/x",
        },
    )
    for now, line in liveview.synthetic_stream(seconds=1.0):
        rec.write(teledecode.decode_telemetry(line))
    rec.close(reason="test", stats={})
    buf = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(buf):
        assert liveview.main([str(path), "--width", "90"]) == 0
    out = buf.getvalue()
    _check_width(out, 90)
    assert "NOT valid: /calib.json missing" in out and "records 100" in out
