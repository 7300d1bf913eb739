# SPDX-License-Identifier: MIT
"""softhand.link against a scripted fake board on a real pseudo-terminal (pyserial opens the pty's slave).

The fake writes telemetry lines built here from DESIGN.md's wire format with an independent CRC, so
these tests also check the shared decoder against the spec. The end-to-end tests against the real
firmware on the virtual board are in test_host_*.py.
"""

import os
import select
import threading
import time
import tty

import pytest

from softhand import link
from softhand_shared import protocol


def crc16(data):
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def tele_line(seq, t_ms=0, hand_state=2, angle=1500, fc=480, corrupt=False):
    parts = ["T", seq % (1 << 24), t_ms, hand_state, 0, 0, 0]
    for i in range(3):
        parts += [2, 3, angle + i, 100 + i, 50, fc + i, 500, 30000 + i, 1000, 2000, -1]
    body = ",".join(str(p) for p in parts)
    crc = crc16(body.encode())
    if corrupt:
        body = body.replace(",1500,", ",1501,", 1)  # damaged in transit: CRC no longer matches
    return "%s*%04X" % (body, crc)


class FakeBoard:
    """A board on a pty: ``mode`` "fw" answers commands like the firmware, "repl" acts as a
    MicroPython friendly REPL (Ctrl-D soft-resets into "fw"), "dead" says nothing."""

    def __init__(self, mode="fw", proto=None, tele_hz=0):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        self._slave = slave
        self.mode = mode
        self.proto = protocol.PROTOCOL_VERSION if proto is None else proto
        self.tele_hz = tele_hz
        self.seq = 0
        self.received = bytearray()
        self.skip_seq = set()  # seqs to drop (gaps)
        self.corrupt_seq = set()  # seqs to send with a bad CRC
        self.lock = threading.Lock()
        self.stop_flag = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def out(self, text):
        with self.lock:
            try:
                os.write(self.master, text.encode())
            except OSError:
                pass

    def _handle(self, line):
        cmd = line.split(" ")
        name = cmd[0]
        if name == "hello":
            self.out('OK hello {"proto": %d, "fw": "9.9.9", "board": "fake", "calib": true}\n' % self.proto)
        elif name == "status":
            self.out('OK status {"state": 0, "fault": null}\n')
        elif name == "tele":
            self.tele_hz = int(cmd[1])
            self.out('OK tele {"hz": %d}\n' % self.tele_hz)
        elif name == "slow":
            time.sleep(0.5)
            self.out("OK slow {}\n")
        elif name == "silent":
            pass
        elif name == "late":
            # answers the previous command name late: a stray reply the link must skip
            self.out('OK hello {"proto": 1}\nEV {"ev": "state", "state": 1}\nOK late {"x": 1}\n')
        elif name == "grasp" and len(cmd) == 2:
            self.out("ERR grasp range unknown preset '%s'\n" % cmd[1])
        else:
            self.out("ERR %s unknown no such command\n" % name)

    def _run(self):
        buf = b""
        next_t = time.monotonic()
        while not self.stop_flag:
            r, _, _ = select.select([self.master], [], [], 0.005)
            if r:
                try:
                    data = os.read(self.master, 1024)
                except OSError:
                    return
                self.received += data
                if self.mode == "raw":
                    # a raw REPL left behind by an interrupted mpremote: silent until Ctrl-B
                    if b"\x02" in data:
                        self.mode = "repl"
                        self.out(
                            '\r\nMicroPython v1.29.0 on 2026-01-01; fake\r\nType "help()" for more information.\r\n>>> '
                        )
                    continue
                if self.mode == "crash":
                    # main.py dies at every soft reset, as a firmware that runs out of memory would
                    if b"\x04" in data:
                        self.out(
                            "MPY: soft reboot\r\nTraceback (most recent call last):\r\n"
                            '  File "main.py", line 3, in <module>\r\n'
                            "MemoryError: memory allocation failed, allocating 2048 bytes\r\n"
                            "MicroPython v1.29.0 on 2026-01-01; fake\r\n>>> "
                        )
                    elif b"\n" in data:
                        self.out(
                            '\r\nTraceback (most recent call last):\r\n  File "<stdin>", line 1\r\n'
                            "NameError: name 'hello' isn't defined\r\n>>> "
                        )
                    continue
                if self.mode == "repl":
                    if b"\x04" in data:
                        self.out("MPY: soft reboot\r\n")
                        self.mode = "fw"
                        self.out('EV {"ev": "boot", "fw": "9.9.9"}\n')
                        buf = b""
                    elif b"\r" in data or b"\n" in data:
                        self.out("\r\n>>> ")
                    continue
                if self.mode == "dead":
                    continue
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    self._handle(line.rstrip(b"\r").decode())
            if self.mode == "fw" and self.tele_hz and time.monotonic() >= next_t:
                next_t = time.monotonic() + 1.0 / self.tele_hz
                s = self.seq
                self.seq += 1
                if s in self.skip_seq:
                    continue
                self.out(tele_line(s, t_ms=s * 10, corrupt=s in self.corrupt_seq) + "\n")

    def unplug(self):
        """Close the master side: the host's reads then fail like an unplugged USB serial port."""
        self.stop_flag = True
        self.thread.join(timeout=2)
        with self.lock:  # once: a test's Timer may fire late, while the fixture's teardown closes too
            if self.master < 0:
                return
            os.close(self.master)
            self.master = -1
            os.close(self._slave)

    def close(self):
        if self.master >= 0:
            self.unplug()


@pytest.fixture
def fake():
    boards = []

    def make(**kw):
        b = FakeBoard(**kw)
        boards.append(b)
        return b

    yield make
    for b in boards:
        b.close()


pytestmark = pytest.mark.timeout(30)


def test_crc_matches_spec_check_value():
    # CRC-16/CCITT-FALSE check value of "123456789" is 0x29B1
    assert link.crc16_ccitt_false(b"123456789") == 0x29B1


def test_command_reply_and_error(fake):
    fb = fake()
    with link.Board.open(fb.path) as b:
        info = b.hello()
        assert info["proto"] == protocol.PROTOCOL_VERSION and info["fw"] == "9.9.9"
        assert b.command("status") == {"state": 0, "fault": None}
        with pytest.raises(link.BoardError) as ei:
            b.command("grasp mug")
        assert ei.value.code == "range" and "mug" in ei.value.message
        assert b.command("slow", timeout=3) == {}


def test_stray_replies_and_events_are_skipped_but_kept(fake):
    fb = fake()
    with link.Board.open(fb.path) as b:
        assert b.command("late") == {"x": 1}
        assert b.events and b.events[-1]["state"] == 1


def test_timeout_never_hangs(fake):
    fb = fake()
    with link.Board.open(fb.path) as b:
        t0 = time.monotonic()
        with pytest.raises(link.BoardTimeout) as ei:
            b.command("silent", timeout=0.5)
        assert not isinstance(ei.value, link.NotRunning)
        # it waited its timeout and came back (a hang is pytest-timeout's to catch; no speed judged here)
        assert time.monotonic() - t0 > 0.45
        assert b.command("status")["state"] == 0  # still usable afterwards


def test_protocol_mismatch_names_both_versions(fake):
    fb = fake(proto=protocol.PROTOCOL_VERSION + 1)
    with link.Board.open(fb.path) as b:
        with pytest.raises(link.ProtocolMismatch) as ei:
            b.hello()
    msg = str(ei.value)
    assert "version %d" % (protocol.PROTOCOL_VERSION + 1) in msg
    assert "version %d" % protocol.PROTOCOL_VERSION in msg


def test_repl_detected_and_soft_reset_without_ctrl_c(fake):
    fb = fake(mode="repl")
    with link.Board.open(fb.path) as b:
        with pytest.raises(link.NotRunning) as ei:
            b.command("status", timeout=2)
        assert "REPL" in str(ei.value) and "softhand deploy" in str(ei.value)
        info = b.ensure_running(timeout=5)
        assert info["fw"] == "9.9.9"
        assert any(ev.get("ev") == "boot" for ev in b.events)
    assert b"\x03" not in fb.received
    assert b"\x04" in fb.received


def test_silent_raw_repl_is_left_and_soft_reset(fake):
    fb = fake(mode="raw")
    with link.Board.open(fb.path) as b:
        info = b.ensure_running(timeout=5)
        assert info["fw"] == "9.9.9"
    assert b"\x02" in fb.received and b"\x04" in fb.received and b"\x03" not in fb.received


def test_crashing_main_py_is_reported_with_its_exception(fake):
    fb = fake(mode="crash")
    with link.Board.open(fb.path) as b:
        with pytest.raises(link.NotRunning) as ei:
            b.ensure_running(timeout=3)
    msg = str(ei.value)
    assert "MemoryError: memory allocation failed" in msg and "NameError" not in msg
    assert b"\x03" not in fb.received


def test_illegal_command_text_is_refused_before_sending(fake):
    fb = fake()
    with link.Board.open(fb.path) as b:
        for bad in ("grasp\x03", "x" * 161, "", "two  spaces", "caf\u00e9"):
            with pytest.raises(ValueError):
                b.send(bad)
    assert fb.received == b"\n"  # only the session-start newline (link.Board.resync)


def test_records_stats_gaps_and_crc(fake):
    fb = fake()
    fb.skip_seq = {5, 6, 7, 40}
    fb.corrupt_seq = {20, 21}
    with link.Board.open(fb.path) as b:
        b.telemetry(200)
        got = []
        for rec in b.records(timeout=2):
            got.append(rec)
            if rec["seq"] >= 60:
                break
        b.telemetry(0)
    seqs = [r["seq"] for r in got]
    assert seqs == sorted(seqs) and 5 not in seqs and 20 not in seqs
    # 4 skipped + 2 corrupt = 6 missing seqs in 0..60; the corrupt ones count as crc errors too
    assert b.stats["crc_errors"] == 2
    assert b.stats["gaps"] == 6
    assert b.stats["records"] >= len(got) == 61 - 6
    assert got[0]["fingers"][0]["angle_cdeg"] == 1500 and got[0]["fingers"][2]["duty_u16"] == 30002


def test_unplug_raises_port_error_after_yielding_everything(fake):
    fb = fake(tele_hz=200)
    got = []
    with link.Board.open(fb.path) as b:
        with pytest.raises(link.PortError):
            for rec in b.records(timeout=3):
                got.append(rec)
                if len(got) == 30:
                    fb.unplug()
        assert b.error is not None
    assert len(got) >= 30
    seqs = [r["seq"] for r in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_reset_mid_stream_is_counted_not_a_gap(fake):
    fb = fake(tele_hz=200)
    with link.Board.open(fb.path) as b:
        n = 0
        for rec in b.records(timeout=2):
            n += 1
            if n == 20:
                fb.seq = 0  # restart without a boot event
            if n == 40:
                break
    assert b.stats["resets"] == 1
    assert b.stats["gaps"] < 5


def test_open_missing_port_is_a_port_error():
    with pytest.raises(link.PortError):
        link.Board.open("/dev/does-not-exist-softhand", timeout=0.2)
    with pytest.raises(link.PortError):
        link.Board.open(None)


class _NullSerial:
    """No port at all: bytes are fed to the link's line handling directly."""

    in_waiting = 0

    def read(self, n):
        time.sleep(0.001)
        return b""

    def write(self, data):
        return len(data)

    def flush(self):
        pass

    def close(self):
        pass


from hypothesis import given, settings, strategies as st  # noqa: E402


@pytest.mark.timeout(120)
@settings(max_examples=2000, deadline=None)
@given(chunks=st.lists(st.binary(max_size=300), max_size=8), good=st.lists(st.integers(0, (1 << 24) - 1), max_size=4))
def test_link_line_handling_survives_any_bytes(chunks, good):
    """Random bytes mixed with valid records, cut anywhere (2000 cases): no exception, every valid record decoded,
    every damaged telemetry line counted, nothing else mistaken for a record."""
    b = link.Board(_NullSerial(), "null")
    try:
        stream = b"".join(chunks)
        for s in good:
            stream += b"\n" + tele_line(s).encode() + b"\r\n"
        # feed in pieces of varying size, as serial reads arrive
        i = 0
        k = 1
        while i < len(stream):
            b._feed(stream[i : i + k])
            i += k
            k = k % 97 + 1
        b._feed(b"\n")
        got = []
        while not b._stream.empty():
            kind, item = b._stream.get_nowait()
            if kind == "T":
                got.append(item["seq"])
        assert got == good  # random bytes never pass for a record (CRC-16)
        assert b.stats["records"] == len(good)
    finally:
        b.close()
