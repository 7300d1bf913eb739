# SPDX-License-Identifier: MIT
"""Issue 17: MCAP recordings with ROS 2 messages, `softhand convert`, and the Foxglove live view, on a
simulated hand (softhand.Hand.sim: the firmware .mpy on the MicroPython VM, nominal calibration, a rigid
object).

1. test_mcap_equals_csv_during_a_grasp: one stream of a grasp recorded at once to CSV and MCAP (a Tee
   of both recorders fed by the CLI's run_monitor); the MCAP read back with the mcap reader and ROS 2
   (CDR) decoding holds every record of the CSV on every channel, fields equal (angles rad <-> cdeg,
   forces N <-> mN, absolute Pa <-> gauge + ATMOSPHERE_PA, duty % <-> u16), metadata and attachments.
2. test_cli_record_mcap_and_convert: `softhand monitor --record x.mcap` (format from the name) and
   `softhand convert x.csv x.mcap` (every row a record, events kept), through the real CLI.
3. test_mcap_interrupted: SIGINT (Ctrl-C) mid-recording leaves a complete file; SIGKILL leaves the
   chunks flushed before it (no summary), and read_mcap's streaming read gets their records back.
4. test_mcap_full_disk: a disk that fills mid-recording: the file is cut back to its last whole chunk,
   rows_on_disk records read back.
5. test_foxglove_live_view: `softhand monitor --foxglove --ws-port N`; a WebSocket client (websockets)
   subscribes to the joint states and wrench channels, decodes live CDR messages, calls the release service.
"""

import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest

from fulldisk import FullDisk
from softhand import link, mcaplog
from softhand.recorder import TelemetryRecorder, read_csv

pytestmark = [pytest.mark.xdist_group("mcap_live"), pytest.mark.vm]


@pytest.fixture(scope="module")
def hand():
    import softhand

    h = softhand.Hand.sim(object="rigid", plant_seed=2, seed=3, heapsize="512k", timeout=60)
    yield h
    h.close()


def cli(dev, *args, timeout=90, **kw):
    return subprocess.run(
        [sys.executable, "-m", "softhand", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, SOFTHAND_PORT=dev),
        **kw,
    )


def _release(hand):
    hand.release(wait=True, wait_timeout=15)


def _check_record(row, raw, msgs, i):
    """Row ``row`` of the CSV (flat dict) equals the i-th message of every MCAP channel."""
    assert raw["seq"] == row["seq"] and raw["t_ms"] == row["t_ms"]
    for k in ("hand_state", "fault_code", "fault_finger", "preset"):
        assert raw[k] == row[k], k
    t_ns = int(round(row["host_time_s"] * 1e9))  # the CSV keeps microseconds
    js_t, js = msgs["/softhand/joint_states"][i]
    assert abs(js_t - t_ns) <= 1000 and js.header.stamp.sec * 10**9 + js.header.stamp.nanosec == js_t
    assert raw["host_time_s"] == pytest.approx(row["host_time_s"], abs=1e-6)
    assert js.name == ["finger1", "finger2", "finger3"]
    duty = msgs["/softhand/valves"][i][1].data
    st = msgs["/softhand/state"][i][1]
    assert st["seq"] == row["seq"] and st["hand_state"] == row["hand_state"]
    for n in (1, 2, 3):
        p = "f%d_" % n
        for k in mcaplog.TELE_FINGER:
            assert raw["fingers"][n - 1][k] == row[p + k], p + k
        assert round(math.degrees(js.position[n - 1]) * 100) == row[p + "angle_cdeg"]
        w = msgs["/softhand/finger%d/wrench" % n][i][1]
        assert round(w.wrench.force.z * 1000) == row[p + "fc_mN"] and w.header.frame_id == "finger%d_pad" % n
        pr = msgs["/softhand/finger%d/pressure" % n][i][1]
        assert pr.fluid_pressure - mcaplog.ATMOSPHERE_PA == mcaplog.gauge_pressure_pa(row[p + "press_raw"])
        assert round(duty[n - 1] * 65535 / 100.0) == row[p + "duty_u16"]
        assert st["fingers"][n - 1]["status"] == row[p + "status"]
        assert st["fingers"][n - 1]["target_n"] * 1000 == pytest.approx(row[p + "target_mN"])


@pytest.mark.timeout(240)
def test_mcap_equals_csv_during_a_grasp(hand, tmp_path):
    from softhand.monitor import recording_meta, run_monitor
    from softhand.live import Tee

    b = hand.board
    meta = recording_meta(b, b.command("status"))
    csv_p, mcap_p = tmp_path / "g.csv", tmp_path / "g.mcap"
    csv_r = TelemetryRecorder(csv_p, meta=meta)
    mc_r = mcaplog.McapRecorder(mcap_p, meta=meta, attachments=mcaplog.board_attachments(b))
    hand.grasp(forces_n=[0.5, 0.5, 1.0])
    try:
        reason, code = run_monitor(b, 12.0, 100, Tee(csv_r, mc_r))
    finally:
        csv_r.close(reason="test", stats=b.stats)
        mc_r.close(reason="test", stats=b.stats)
    _release(hand)
    assert code == 0, reason
    cmeta, rows, notes = read_csv(csv_p)
    d = mcaplog.read_mcap(mcap_p)
    print(
        "\n%d records (link: %s); MCAP %d bytes, complete=%s, channels: %s; hand states %s"
        % (
            len(rows),
            b.stats,
            mcap_p.stat().st_size,
            d["complete"],
            ", ".join(sorted(d["messages"])),
            sorted({r["hand_state"] for r in rows}),
        )
    )
    assert d["complete"] and d["error"] is None
    assert len(rows) > 200 and b.stats["gaps"] == 0
    msgs = d["messages"]
    assert d["schemas"]["/softhand/joint_states"] == "sensor_msgs/msg/JointState"
    assert d["schemas"]["/softhand/finger2/wrench"] == "geometry_msgs/msg/WrenchStamped"
    assert d["schemas"]["/softhand/finger3/pressure"] == "sensor_msgs/msg/FluidPressure"
    for topic, ms in msgs.items():
        if topic != "/softhand/events":
            assert len(ms) == len(rows), topic  # every record is a message on every channel
    raws = [m for _, m in msgs["/softhand/telemetry"]]
    for i, row in enumerate(rows):
        _check_record(row, raws[i], msgs, i)
    # the grasp is in it: approach, then FORCE (state 2) with contact force on the pads
    assert rows[0]["hand_state"] in (0, 1) and any(r["hand_state"] == 2 for r in rows)
    assert max(m.wrench.force.z for _, m in msgs["/softhand/finger3/wrench"]) > 0.3
    # events (state changes) in both; metadata and attachments
    assert len(msgs.get("/softhand/events", [])) == sum(1 for n in notes if n.startswith("event "))
    md = d["metadata"]["softhand"]
    for k in ("board", "firmware", "protocol", "calibration"):
        assert md[k] == cmeta[k], k
    assert md["atmosphere_Pa"] == str(mcaplog.ATMOSPHERE_PA)
    assert d["metadata"]["softhand.end"]["records"] == str(len(rows))
    att = d["attachments"]
    assert json.loads(att["calibration.json"])["calibration"]["checksum"] == cmeta["calibration"]
    assert "kp" in json.dumps(json.loads(att["params.json"]))
    assert json.loads(att["hello.json"])["board"] == "pico"
    # the mcap library's own indexed reader agrees (summary, statistics)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(mcap_p, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        stats = r.get_summary().statistics
        n = sum(1 for _ in r.iter_decoded_messages(topics=["/softhand/finger1/wrench"]))
    assert n == len(rows) and stats.message_count == sum(len(v) for v in msgs.values())


@pytest.mark.timeout(240)
def test_cli_record_mcap_and_convert(hand, tmp_path):
    dev = hand.port
    hand.grasp(forces_n=[0.5, 0.5, 1.0], wait=True, wait_timeout=30)
    hand.board.close()  # the CLI needs the (exclusive) port
    try:
        p = cli(dev, "monitor", "--record", str(tmp_path / "m.mcap"), "--duration", "2", "--quiet", "--json")
        assert p.returncode == 0, p.stderr
        out = json.loads(p.stdout)
        d = mcaplog.read_mcap(tmp_path / "m.mcap")
        seqs = [m["seq"] for _, m in d["messages"]["/softhand/telemetry"]]
        print("\nmonitor --record m.mcap: %s; %d telemetry messages" % (out, len(seqs)))
        assert d["complete"] and out["records"] == out["rows_in_file"] == len(seqs) > 100
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) and out["gaps"] == 0
        assert all(m["hand_state"] == 2 for _, m in d["messages"]["/softhand/state"])  # holding
        assert d["metadata"]["softhand.end"]["reason"] == "duration"
        # CSV then convert
        p = cli(dev, "monitor", "--record", str(tmp_path / "m.csv"), "--duration", "1", "--quiet")
        assert p.returncode == 0, p.stderr
        p = cli(dev, "convert", str(tmp_path / "m.csv"), str(tmp_path / "c.mcap"), "--json")
        assert p.returncode == 0, p.stderr
        _, rows, notes = read_csv(tmp_path / "m.csv")
        d = mcaplog.read_mcap(tmp_path / "c.mcap")
        assert d["complete"] and json.loads(p.stdout)["records"] == len(rows) > 50
        msgs = d["messages"]
        for i, row in enumerate(rows):
            _check_record(row, msgs["/softhand/telemetry"][i][1], msgs, i)
        bad = cli(dev, "convert", str(tmp_path / "m.csv"), str(tmp_path / "c.txt"))
        assert bad.returncode == 2 and ".mcap" in bad.stderr
    finally:
        hand.board = link.Board.open(dev)
        hand.board.hello()
        _release(hand)


def _count_back(path):
    d = mcaplog.read_mcap(path)
    seqs = [m["seq"] for _, m in d["messages"].get("/softhand/telemetry", [])]
    return d, seqs


@pytest.mark.timeout(240)
def test_mcap_interrupted(hand, tmp_path):
    dev = hand.port
    hand.board.close()
    try:
        for sig in (signal.SIGINT, signal.SIGKILL):
            path = tmp_path / ("%s.mcap" % sig.name)
            proc = subprocess.Popen(
                [sys.executable, "-m", "softhand", "monitor", "--port", dev, "--record", str(path), "--quiet"],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            try:
                t0 = time.monotonic()  # until a few chunks are on disk (start-up is slow under load)
                while not (path.exists() and path.stat().st_size > 30000) and time.monotonic() - t0 < 60:
                    assert proc.poll() is None, proc.communicate()[1]
                    time.sleep(0.2)
                time.sleep(1.0)
                proc.send_signal(sig)
                _, err = proc.communicate(timeout=30)
            finally:
                if proc.poll() is None:
                    proc.kill()
            d, seqs = _count_back(path)
            print(
                "\n%s mid-recording: exit %s, file %d bytes, complete=%s, %d records read back (stopped: %s)"
                % (sig.name, proc.returncode, path.stat().st_size, d["complete"], len(seqs), d["error"])
            )
            assert len(seqs) > 50 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
            if sig == signal.SIGINT:
                assert proc.returncode == 0, err
                assert d["complete"] and d["metadata"]["softhand.end"]["reason"] == "ctrl-c"
                assert "%d records" % len(seqs) in err
            else:
                assert proc.returncode == -9 and not d["complete"]
                assert "softhand" in d["metadata"]  # header metadata survives
    finally:
        hand.board = link.Board.open(dev)
        hand.board.hello()


def _fake_record(i):
    f = {
        "state": 2,
        "status": 3,
        "angle_cdeg": 4000 + i,
        "fm_mN": 800,
        "fi_mN": 300,
        "fc_mN": 500 + i % 7,
        "target_mN": 500,
        "duty_u16": 20000 + i,
        "bend_raw": 30000,
        "force_raw": 20000,
        "press_raw": 9000,
    }
    return {
        "seq": i,
        "t_ms": 10 * i,
        "hand_state": 2,
        "fault_code": 0,
        "fault_finger": 0,
        "preset": 0,
        "fingers": [dict(f), dict(f), dict(f)],
    }


@pytest.mark.timeout(60)
def test_mcap_full_disk(tmp_path):
    from softhand.recorder import RecorderError

    p = tmp_path / "full.mcap"
    r = mcaplog.McapRecorder(p, meta={"board": "x"}, flush_s=0.0, opener=lambda path: FullDisk(path, 20000))
    n = 0
    with pytest.raises(RecorderError) as ei:
        for i in range(100000):
            r.write(_fake_record(i), host_time_s=1000.0 + i / 100)
            n += 1
    r.close(reason="disk")
    d, seqs = _count_back(p)
    print(
        "\nfull disk after %d records: %s; file keeps %d (rows_on_disk %d)" % (n, ei.value, len(seqs), r.rows_on_disk)
    )
    assert r.failed is not None and "No space" in str(ei.value)
    assert seqs == list(range(len(seqs))) and len(seqs) == r.rows_on_disk > 0
    assert p.stat().st_size <= 20000 and not d["complete"]


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.timeout(240)
def test_foxglove_live_view(hand):
    from mcap_ros2.decoder import DecoderFactory
    from mcap.records import Schema
    from websockets.sync.client import connect

    dev = hand.port
    hand.board.close()
    port = _free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "softhand",
            "monitor",
            "--port",
            dev,
            "--foxglove",
            "--ws-port",
            str(port),
            "--quiet",
            "--duration",
            "60",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = "ws://127.0.0.1:%d" % port
        deadline = time.monotonic() + 60
        ws = None
        while ws is None:
            try:
                ws = connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5)
            except OSError:
                assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
                time.sleep(0.5)
        with ws:
            chans, services = {}, {}
            while not ("/softhand/joint_states" in chans and "/softhand/finger1/wrench" in chans and services):
                assert time.monotonic() < deadline
                m = ws.recv(timeout=10)
                if isinstance(m, str):
                    o = json.loads(m)
                    if o["op"] == "advertise":
                        chans.update({c["topic"]: c for c in o["channels"]})
                    elif o["op"] == "advertiseServices":
                        services.update({s["name"]: s for s in o["services"]})
            js, wr = chans["/softhand/joint_states"], chans["/softhand/finger1/wrench"]
            assert js["schemaName"] == "sensor_msgs/msg/JointState" and js["encoding"] == "cdr"
            ws.send(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [{"id": 1, "channelId": js["id"]}, {"id": 2, "channelId": wr["id"]}],
                    }
                )
            )
            fac = DecoderFactory()
            dec = {
                n: fac.decoder_for(
                    "cdr", Schema(id=n, name=c["schemaName"], encoding=c["schemaEncoding"], data=c["schema"].encode())
                )
                for n, c in ((1, js), (2, wr))
            }
            got = {1: [], 2: []}
            while len(got[1]) < 20 or len(got[2]) < 20:
                assert time.monotonic() < deadline
                m = ws.recv(timeout=10)
                if isinstance(m, bytes) and m[0] == 0x01:  # message data
                    sub, t_ns = struct.unpack_from("<IQ", m, 1)
                    got[sub].append((t_ns, dec[sub](m[13:])))
            angles = [msg.position for _, msg in got[1]]
            times = [t for t, _ in got[1]]
            print(
                "\nlive: %d joint states, %d wrenches; last angles %s rad, force z %.3f N; services %s"
                % (
                    len(got[1]),
                    len(got[2]),
                    [round(a, 3) for a in angles[-1]],
                    got[2][-1][1].wrench.force.z,
                    sorted(services),
                )
            )
            assert times == sorted(times) and abs(times[-1] / 1e9 - time.time()) < 30
            assert all(len(a) == 3 for a in angles)
            assert {"/softhand/grasp", "/softhand/release", "/softhand/target"} <= set(services)
            # call a service: release (JSON request, JSON answer)
            sid = services["/softhand/release"]["id"]
            ws.send(struct.pack("<BIII", 0x02, sid, 7, 4) + b"json" + b"{}")
            while True:
                assert time.monotonic() < deadline
                m = ws.recv(timeout=10)
                if isinstance(m, bytes) and m[0] == 0x03:  # service call response
                    _, call, elen = struct.unpack_from("<III", m, 1)
                    ans = json.loads(m[13 + elen :])
                    break
                if isinstance(m, str) and json.loads(m).get("op") == "serviceCallFailure":
                    raise AssertionError(m)
            assert call == 7 and ans["ok"], ans
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "live view (Foxglove WebSocket) on ws://127.0.0.1:%d" % port in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
        hand.board = link.Board.open(dev)
        hand.board.hello()


@pytest.mark.timeout(60)
def test_foxglove_without_the_extra_says_how_to_install(tmp_path):
    # an interpreter where `import foxglove` fails: a sitecustomize that blocks it
    block = tmp_path / "block"
    block.mkdir()
    (block / "foxglove.py").write_text("raise ImportError('blocked for the test')\n")
    env = dict(os.environ, PYTHONPATH=str(block) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run(
        [sys.executable, "-m", "softhand", "monitor", "--port", "/dev/null-not-used", "--foxglove"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    print("\n" + p.stderr.strip())
    assert p.returncode == 2 and "pip install 'softhand[live]'" in p.stderr


@pytest.mark.timeout(60)
def test_convert_with_truth_lines_up(tmp_path):
    """`softhand convert --truth`: the world's truth lands on the host clock where the board's estimate is,
    for a virtual board at speed 0.5 (board/world ms run at half the host's rate) with a clock offset."""
    csv_p = tmp_path / "g.csv"
    r = TelemetryRecorder(csv_p, meta={"board": "x"})
    host0, board0 = 5000.0, 12345  # host s, board ms at the first record
    for i in range(300):
        rec = _fake_record(i)
        rec["t_ms"] = board0 + 10 * i
        for f in rec["fingers"]:
            f["duty_u16"] = 0 if i < 100 else 30000  # valves open at record 100
        r.write(rec, host_time_s=host0 + 2 * (10 * i) / 1000.0)
    r.close()
    off_ms = 777.0  # board - world
    truth = []
    for k in range(600):
        t_w = (board0 - off_ms) / 1000.0 + k * 0.005
        on = (board0 + 10 * 100 - off_ms) / 1000.0 <= t_w + 1e-9
        truth.append(
            {
                "t": t_w,
                "force_n": [0.1 * k] * 3,
                "angle_deg": [1.0] * 3,
                "pressure_kpa": [2.0] * 3,
                "duty_u16": [30000 if on else 0] * 3,
                "object": "free",
            }
        )
    tp = tmp_path / "truth.jsonl"
    tp.write_text("".join(json.dumps(s) + "\n" for s in truth))
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "softhand",
            "convert",
            str(csv_p),
            str(tmp_path / "g.mcap"),
            "--truth",
            str(tp),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 0, p.stderr
    d = mcaplog.read_mcap(tmp_path / "g.mcap")
    tru = d["messages"]["/sim/truth/finger1/wrench"]
    assert len(tru) == len(truth) and d["messages"]["/sim/truth/world"][0][1]["object"] == "free"
    # world sample at board time board0 + 1000 ms (the valve opening) -> host time of record 100
    k = next(i for i, s in enumerate(truth) if s["duty_u16"][0])
    t_host = tru[k][0] / 1e9
    print("\ntruth sample %d (valves open) at host %.4f s; record 100 at %.4f s" % (k, t_host, host0 + 2.0))
    assert t_host == pytest.approx(host0 + 2.0, abs=0.011)  # one truth period (5 ms world = 10 ms host)
    pr = d["messages"]["/sim/truth/finger1/pressure"][0][1].fluid_pressure
    assert pr == pytest.approx(2000.0 + mcaplog.ATMOSPHERE_PA)
