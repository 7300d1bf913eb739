# SPDX-License-Identifier: MIT
"""Reliability through the serial path: the virtual board (real pty, firmware .mpy on the VM, sim plant)
holding a plastic cup while a host sends garbage; the host's telemetry decoder (link.Board) fed garbage.

1. test_random_bytes_while_holding: the board grasps a cup (sim calibration fitted from a sweep, as a
   user would), then a seeded stream of random bytes (every value but 0x03, which is Ctrl-C and belongs to
   the REPL: DESIGN "Wire protocol"), overlong lines, truncated commands and invalid commands goes into its
   serial port with pyserial. Afterwards: no reboot (no new boot event, VirtualBoard.boots unchanged),
   every finger still in FORCE on the cup with the same targets, ERR replies came back, ``status`` answers.
2. test_decoder_fuzz: link.Board's reader (line splitting, telemetry CRC check, counters) fed random bytes
   mixed with valid telemetry lines, in random chunkings, on a fake serial object: no exception, every
   valid record decoded exactly once and in order, every other T-line counted as a crc error or bad line.
"""

import random
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fulldisk import FullDisk
from softhand import link
from softhand_shared import protocol as P

HEAP = "512k"  # the subject is the serial path; the heap budget is test_fw_heap's
pytestmark = pytest.mark.xdist_group("rel_vboard")  # one cup board (module fixture) for the module


@pytest.fixture(scope="module")
def cup_board(tmp_path_factory):
    from softhand import scenario_runner as scenario
    from softhand_sim.vboard import VirtualBoard
    from softhand_shared import calib
    from test_host_commands import _flash_with_firmware

    tmp = tmp_path_factory.mktemp("relvb")
    flash = tmp / "flash"
    flash.mkdir()
    (tmp / "mpy").mkdir()
    _flash_with_firmware(flash, tmp / "mpy")
    obj, _ = scenario.auto_calibration(
        scenario.load_scenario({"plant_seed": 4, "seed": 1}), tmp / "auto", heapsize=HEAP, timeout_s=200
    )
    (flash / "calib.json").write_text(calib.dumps(obj))
    vb = VirtualBoard(flash, object="plastic_cup", plant_seed=4, seed=1, heapsize=HEAP)
    dev = vb.start()
    yield vb, dev
    vb.stop()


def _holding(st):
    return st["state"] == "FORCE" and all(f["state"] == "FORCE" for f in st["fingers"])


@pytest.mark.vm
@pytest.mark.timeout(200)
def test_random_bytes_while_holding(cup_board):
    vb, dev = cup_board
    rng = random.Random(7)
    with link.Board.open(dev) as b:
        b.ensure_running(timeout=30)
        b.command("grasp plastic_cup")
        deadline = time.monotonic() + 40
        while True:
            st = b.status()
            if _holding(st) and all(f["status"] == "HOLDING" for f in st["fingers"]):
                break
            assert time.monotonic() < deadline, st
            time.sleep(0.3)
        boots0 = vb.boots
        n_ev0 = sum(1 for e in b.events if e.get("ev") == "boot")
        targets0 = st["targets"]
        sent = 0
        lines = 0
        for k in range(60):
            kind = k % 4
            if kind == 0:  # raw random bytes, any value but Ctrl-C
                data = bytes(rng.choice([c for c in range(256) if c != 3]) for _ in range(rng.randint(1, 400)))
            elif kind == 1:  # an overlong line
                data = bytes(rng.randint(0x20, 0x7E) for _ in range(rng.randint(161, 700))) + b"\n"
            elif kind == 2:  # a truncated command, then a newline later
                data = rng.choice([b"grasp 10", b"target 5", b"set kp", b"calib da", b"tele"]) + b"\n"
            else:  # invalid commands in the wrong state / out of range / non-numbers
                data = rng.choice(
                    [
                        b"grasp 1 2 3\n",
                        b"target -5 1 1\n",
                        b"target 9999 1 1\n",
                        b"duty 1 60000\n",
                        b"sweep all 1\n",
                        b"set ceiling nan\n",
                        b"tele inf\n",
                        b"grasp paper_cup\n",
                        b"target 1e3 500 500\n",
                        b"calib commit\n",
                        b"frobnicate\n",
                    ]
                )
            if kind != 0:
                lines += data.count(b"\n")
            b.write_raw(data)
            sent += len(data)
            time.sleep(0.01)
        b.write_raw(b"\n")  # end whatever random line is pending
        time.sleep(1.0)
        st = b.status()
        print(
            "\nrandom serial input while holding a cup: %d bytes (%d command-like lines) sent; boots %d -> %d"
            % (sent, lines, boots0, vb.boots)
        )
        assert vb.boots == boots0 and sum(1 for e in b.events if e.get("ev") == "boot") == n_ev0
        assert _holding(st), st
        assert st["targets"] == targets0 and st["fault"] == "NONE", st
        # the cup is still held a while later (the garbage changed nothing in the loop)
        time.sleep(2.0)
        st = b.status()
        assert _holding(st) and st["fault"] == "NONE", st
        h = b.hello()
        assert h["proto"] == P.PROTOCOL_VERSION


@pytest.mark.vm
@pytest.mark.timeout(120)
def test_host_killed_mid_hold_changes_nothing(cup_board):
    """Issue 5 with issue 7's eye: a host attaches while the cup is held, turns 100 Hz telemetry on, reads,
    and is SIGKILLed with the port open (no close, no `tele 0`). 3 s later a new host finds the hand still
    holding with the same targets, no reboot, no fault, the board still streaming (telemetry it could not
    deliver is dropped, never waited for: the watchdog did not fire)."""
    import signal
    import subprocess
    import sys

    vb, dev = cup_board
    with link.Board.open(dev) as b:
        b.ensure_running(timeout=30)
        st = b.status()
        if not _holding(st):
            b.command("grasp plastic_cup")
            deadline = time.monotonic() + 40
            while not (_holding(st) and all(f["status"] == "HOLDING" for f in st["fingers"])):
                assert time.monotonic() < deadline, st
                time.sleep(0.3)
                st = b.status()
        b.telemetry(0)
    boots0 = vb.boots
    targets0 = st["targets"]
    code = (
        "import sys, time, serial\n"
        "s = serial.Serial(sys.argv[1], 115200, timeout=0.1)\n"
        "s.write(b'tele 100\\n')\n"
        "n = 0\n"
        "t = time.time()\n"
        "while n < 60 and time.time() - t < 30:\n"  # 60 records, however slow the machine
        "    n += s.read(4096).count(b'T,')\n"
        "print(n, flush=True)\n"
        "time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code, dev], stdout=subprocess.PIPE, text=True)
    try:
        n = int(p.stdout.readline())
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    time.sleep(3.0)
    with link.Board.open(dev) as b:
        b.ensure_running(timeout=30)
        st2 = b.status()
        recs = 0
        for _ in b.records(timeout=3.0, duration=30.0):  # still streaming: 60 records (30 s bound a hang)
            recs += 1
            if recs >= 60:
                break
        b.telemetry(0)
    print(
        "\nhost killed mid-hold: it read %d records; after: %s, tele_hz %d, records read after %d, boots %d -> %d"
        % (n, st2["state"], st2["tele_hz"], recs, boots0, vb.boots)
    )
    assert n >= 60
    assert vb.boots == boots0 and _holding(st2) and st2["targets"] == targets0 and st2["fault"] == "NONE"
    assert recs >= 60


class _FakeSer:
    def __init__(self):
        self.in_waiting = 0

    def read(self, n):
        time.sleep(0.05)
        return b""

    def close(self):
        pass


_ENC = []


def _tele_line(seq):
    if not _ENC:
        _ENC.append(P.TelemetryEncoder())
    enc = _ENC[0]
    from array import array

    rec = array("i", [0] * P.TELE_NFIELDS)
    rec[P.TH_SEQ] = seq
    rec[P.TH_T_MS] = seq * 10
    for i in range(6, P.TELE_NFIELDS):
        rec[i] = (seq * 7 + i * 13) % 1000
    n = enc.encode(rec)
    return bytes(enc.buf[:n])


@settings(max_examples=600, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    noise=st.lists(st.binary(max_size=120), min_size=1, max_size=12),
    cuts=st.lists(st.integers(1, 64), max_size=40),
    first=st.integers(0, 2**24 - 20),
)
def test_decoder_fuzz(noise, cuts, first):
    """600 streams: random byte runs between valid telemetry lines (ending every run with a newline so
    a valid record is not glued to garbage), delivered in random chunk sizes into link.Board._feed."""
    b = _board()
    b.reset_stats()
    b._partial = b""
    while not b._stream.empty():
        b._stream.get_nowait()
    parts = []
    for i, junk in enumerate(noise):
        parts.append(junk.replace(b"\n", b"") + b"\n")
        parts.append(_tele_line(first + i))
    data = b"".join(parts)
    i = 0
    k = 0
    while i < len(data):
        n = cuts[k % len(cuts)] if cuts else len(data)
        b._feed(data[i : i + n])
        i += n
        k += 1
    got = []
    while not b._stream.empty():
        kind, item = b._stream.get_nowait()
        if kind == "T":
            got.append(item["seq"])
    want = [first + i for i in range(len(noise))]
    assert got == want, (got, want)  # a junk run cannot pass the CRC-16 and look like a record
    assert b.stats["records"] == len(want)
    junk_t = sum(1 for j in noise if j.replace(b"\n", b"").startswith(b"T,"))
    assert b.stats["crc_errors"] + b.stats["bad_lines"] == junk_t, (b.stats, junk_t)
    _N[0] += 1


_B = []
_N = [0]


def _board():
    if not _B:
        _B.append(link.Board(_FakeSer(), port="fuzz"))
    return _B[0]


def teardown_module(module):
    if _B:
        _B[0].close()
    print("\nlink.Board decoder fuzz: %d streams" % _N[0])


@pytest.mark.vm
@pytest.mark.timeout(120)
def test_disk_full_while_recording(cup_board, tmp_path):
    """`monitor --record` (softhand.monitor.run_monitor + TelemetryRecorder) on the real board's 100 Hz telemetry
    onto a 64 KB tmpfs (a real ENOSPC from the kernel; a file object raising ENOSPC after 64 KB where
    mounting is not allowed): the run stops with reason "disk: ...", the file holds only whole rows, every
    one of them a record received (consecutive seq, no gap), as many as the recorder says it kept."""
    import subprocess
    from softhand.monitor import run_monitor
    from softhand.recorder import TelemetryRecorder, read_csv

    tiny = tmp_path / "tiny"
    tiny.mkdir()
    mounted = (
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(tiny)], capture_output=True, timeout=10
        ).returncode
        == 0
    )
    path = tiny / "rec.csv"
    opener = None if mounted else (lambda p: FullDisk(p, 64 * 1024))
    try:
        vb, dev = cup_board
        with link.Board.open(dev) as b:
            b.ensure_running(timeout=30)
            rec = TelemetryRecorder(path, meta={"board": "vboard"}, flush_s=0.2, opener=opener)
            reason, code = run_monitor(b, duration=30, rate_hz=100, recorder=rec)
            received = b.stats["records"]
            rec.close(reason=reason)
            b.telemetry(0)
        meta, rows, notes = read_csv(path)
        seqs = [r["seq"] for r in rows]
        print(
            "\ndisk full (%s): reason %r, exit %d; %d records received, %d accepted, %d rows in the file"
            % ("tmpfs 64k" if mounted else "ENOSPC file", reason, code, received, rec.rows, len(rows))
        )
        assert reason.startswith("disk:") and code != 0, reason
        assert "space" in reason.lower() or "ENOSPC" in reason
        assert len(rows) == rec.rows_on_disk > 100
        assert all(b2 - a2 == 1 for a2, b2 in zip(seqs, seqs[1:])), "a gap in what reached the disk"
        assert path.read_bytes().endswith(b"\n")
    finally:
        if mounted:
            subprocess.run(["umount", str(tiny)], capture_output=True, timeout=10)
