# SPDX-License-Identifier: MIT
"""MCAP recordings with ROS 2 message types (and the same channels for the live view), no ROS needed.

Written with the PyPI packages ``mcap`` (container) and ``mcap-ros2-support`` (CDR encoding of ROS 2
``.msg`` definitions); Foxglove Studio, Lichtblick, ``ros2 bag`` (with the mcap storage plugin) and the
``mcap`` CLI open the files. Every telemetry record becomes one message on each of these channels:

=================================  =================================  ==============================================
topic                              type                               content (units)
=================================  =================================  ==============================================
``/softhand/joint_states``         ``sensor_msgs/msg/JointState``     ``name`` finger1..3, ``position`` bend angle
                                                                      (rad, from ``angle_cdeg``)
``/softhand/fingerN/wrench``       ``geometry_msgs/msg/WrenchStamped``estimated contact force F_c (N) as
                                                                      ``wrench.force.z`` (along the pad normal,
                                                                      frame ``fingerN_pad``); torque 0
``/softhand/fingerN/pressure``     ``sensor_msgs/msg/FluidPressure``  chamber pressure, absolute Pa as the message
                                                                      defines: gauge (the board's ASDX sensor) +
                                                                      ATMOSPHERE_PA; only if the finger has a sensor
``/softhand/valves``               ``std_msgs/msg/Float32MultiArray`` valve duty per finger, percent (0..100)
``/softhand/state``                JSON schema                        hand state, fault (code, name, finger),
                                                                      preset, per-finger state/status/target
``/softhand/telemetry``            JSON schema                        the wire record as received: every field,
                                                                      integers in wire units, + ``host_time_s``
``/softhand/events``               JSON schema                        board events (``EV``) and recorder notes
                                                                      (board reset, ...)
=================================  =================================  ==============================================

The simulator's truth (``softhand demo``, scenarios with ``record_truth``) goes to ``/sim/truth/...``:
``joint_states``, ``fingerN/wrench`` (true contact force), ``fingerN/pressure`` and ``world`` (JSON: object
state, lift, rotation, duty), stamped on the same host clock so estimate and truth line up in a viewer.

Time: ``log_time`` and ``header.stamp`` are the host's wall clock when the record arrived (UNIX ns,
``host_time_s`` of the CSV); the board's own clock is ``t_ms`` in ``/softhand/telemetry``. MCAP metadata
``softhand`` holds board, firmware, protocol, calibration checksum, port, date and ATMOSPHERE_PA;
attachments ``calibration.json`` (the calibration in force), ``params.json`` (gains, thresholds, limits)
and ``hello.json`` (board profile, versions) when the board gave them; metadata ``softhand.end`` the
record/gap/CRC counts and why the recording ended.

Durability (the CSV recorder's rules): messages are collected in an MCAP chunk that is closed, compressed
and handed to the OS at least every ``flush_s`` (0.25 s, at most 0.5 s), so a Ctrl-C, an unplugged port or
a board reset loses nothing already received, and :meth:`McapRecorder.close` writes the summary and footer
(a complete file). A process killed hard (kill -9, power cut) leaves the header and every chunk flushed
before it, without summary: :func:`read_mcap` (a streaming read, what ``mcap recover`` does) gets those
records back. On a write error (disk full) the file is cut back to the end of its last complete chunk,
the recorder stops (:attr:`McapRecorder.failed`) and :attr:`~McapRecorder.rows_on_disk` tells how many
records it keeps.
"""

import datetime
import json
import math
import time

from softhand_shared import protocol as P
from softhand_shared.teledecode import TELE_FINGER, TELE_HEAD

# Standard atmosphere (ISO 2533, sea level), Pa. The board's ASDX sensors measure gauge pressure; a
# sensor_msgs/FluidPressure is absolute, so the recording adds this constant (the lab's real air
# pressure is not measured: subtract ATMOSPHERE_PA to get the board's gauge value back exactly).
ATMOSPHERE_PA = 101325

FINGERS = (1, 2, 3)
FRAME_HAND = "softhand"

# ---- ROS 2 message definitions (rosbag2's "msgdef with dependencies" layout) --------------------------
_SEP = "\n" + "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_VECTOR3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
ROS2_MSGDEFS = {
    "sensor_msgs/msg/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
    "float64[] velocity\nfloat64[] effort\n" + _SEP + _HEADER + _SEP + _TIME,
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"
    + _SEP
    + "MSG: geometry_msgs/Wrench\ngeometry_msgs/Vector3 force\n"
    "geometry_msgs/Vector3 torque\n" + _SEP + _VECTOR3 + _SEP + _HEADER + _SEP + _TIME,
    "sensor_msgs/msg/FluidPressure": "std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance\n"
    + _SEP
    + _HEADER
    + _SEP
    + _TIME,
    "std_msgs/msg/Float32MultiArray": "std_msgs/MultiArrayLayout layout\nfloat32[] data\n"
    + _SEP
    + "MSG: std_msgs/MultiArrayLayout\nstd_msgs/MultiArrayDimension[] dim\n"
    "uint32 data_offset\n" + _SEP + "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\n"
    "uint32 stride\n",
}

_INT = {"type": "integer"}
_NUM = {"type": "number"}
_STR = {"type": "string"}
JSON_SCHEMAS = {
    "softhand.State": {
        "type": "object",
        "title": "softhand hand and finger state",
        "properties": {
            "seq": _INT,
            "t_ms": _INT,
            "hand_state": _INT,
            "hand_state_name": _STR,
            "fault_code": _INT,
            "fault_name": _STR,
            "fault_finger": _INT,
            "preset": _INT,
            "preset_name": _STR,
            "fingers": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "finger": _INT,
                        "state": _INT,
                        "state_name": _STR,
                        "status": _INT,
                        "status_name": _STR,
                        "target_n": _NUM,
                        "duty_pct": _NUM,
                    },
                },
            },
        },
    },
    "softhand.Telemetry": {
        "type": "object",
        "title": "softhand telemetry record, wire units (DESIGN.md Wire protocol)",
        "properties": dict(
            [("host_time_s", _NUM)]
            + [(k, _INT) for k in TELE_HEAD]
            + [
                (
                    "fingers",
                    {"type": "array", "items": {"type": "object", "properties": {k: _INT for k in TELE_FINGER}}},
                )
            ]
        ),
    },
    "softhand.Event": {
        "type": "object",
        "title": "board event (EV line) or recorder note",
        "properties": {"kind": _STR, "host_time_s": _NUM, "text": _STR, "event": {"type": "object"}},
    },
    "softhand.SimWorld": {
        "type": "object",
        "title": "simulator truth: object and world",
        "properties": {
            "t": _NUM,
            "object": _STR,
            "lift_m": _NUM,
            "rotation_deg": _NUM,
            "duty_u16": {"type": "array", "items": _INT},
            "led": _INT,
        },
    },
}

TOPIC_JOINTS = "/softhand/joint_states"
TOPIC_VALVES = "/softhand/valves"
TOPIC_STATE = "/softhand/state"
TOPIC_TELEMETRY = "/softhand/telemetry"
TOPIC_EVENTS = "/softhand/events"
TRUTH_PREFIX = "/sim/truth"


def wrench_topic(finger, prefix="/softhand"):
    return "%s/finger%d/wrench" % (prefix, finger)


def pressure_topic(finger, prefix="/softhand"):
    return "%s/finger%d/pressure" % (prefix, finger)


def _pmax_pa():
    # the firmware's sensing stage owns the sensor's full scale; one definition
    from softhand_fw import sensing

    return sensing._PRESSURE_PMAX_PA


def gauge_pressure_pa(press_raw):
    """The board's gauge pressure (Pa) for a telemetry ``press_raw`` count, the firmware's own integer
    conversion (softhand_shared.sensors.pressure_Pa); None for -1 (no sensor)."""
    from softhand_shared import sensors

    if press_raw is None or press_raw < 0:
        return None
    return sensors.pressure_Pa(int(press_raw), _pmax_pa())


def fingers_of(rec):
    """The three per-finger dicts of a record, whether nested (decoder: ``rec["fingers"]``) or flat
    (CSV row: ``f1_angle_cdeg`` ...)."""
    fs = rec.get("fingers")
    if fs is not None:
        return fs
    return [{f: rec["f%d_%s" % (i, f)] for f in TELE_FINGER} for i in FINGERS]


def _stamp(t_s):
    ns = int(round(t_s * 1e9))
    return {"sec": ns // 1000000000, "nanosec": ns % 1000000000}


def _name(table, v):
    return table[v] if isinstance(v, int) and 0 <= v < len(table) else str(v)


def _preset_name(v):
    if v == P.PRESET_CUSTOM:
        return "custom"
    return _name(P.PRESET_NAMES, v)


def _wrench(stamp, frame, fz_n):
    return {
        "header": {"stamp": stamp, "frame_id": frame},
        "wrench": {"force": {"x": 0.0, "y": 0.0, "z": float(fz_n)}, "torque": {"x": 0.0, "y": 0.0, "z": 0.0}},
    }


def _pressure(stamp, frame, abs_pa):
    return {"header": {"stamp": stamp, "frame_id": frame}, "fluid_pressure": float(abs_pa), "variance": 0.0}


def _joints(stamp, angles_rad):
    return {
        "header": {"stamp": stamp, "frame_id": FRAME_HAND},
        "name": ["finger%d" % i for i in FINGERS],
        "position": [float(a) for a in angles_rad],
        "velocity": [],
        "effort": [],
    }


def record_messages(rec, host_time_s):
    """[(topic, schema name, message dict)] for one telemetry record (see the module doc's table)."""
    st = _stamp(host_time_s)
    fs = fingers_of(rec)
    out = [
        (TOPIC_JOINTS, "sensor_msgs/msg/JointState", _joints(st, [math.radians(f["angle_cdeg"] / 100.0) for f in fs]))
    ]
    for i, f in zip(FINGERS, fs):
        out.append(
            (wrench_topic(i), "geometry_msgs/msg/WrenchStamped", _wrench(st, "finger%d_pad" % i, f["fc_mN"] / 1000.0))
        )
    for i, f in zip(FINGERS, fs):
        g = gauge_pressure_pa(f["press_raw"])
        if g is not None:
            out.append(
                (
                    pressure_topic(i),
                    "sensor_msgs/msg/FluidPressure",
                    _pressure(st, "finger%d_chamber" % i, g + ATMOSPHERE_PA),
                )
            )
    out.append(
        (
            TOPIC_VALVES,
            "std_msgs/msg/Float32MultiArray",
            {
                "layout": {"dim": [{"label": "finger", "size": 3, "stride": 3}], "data_offset": 0},
                "data": [f["duty_u16"] * 100.0 / 65535 for f in fs],
            },
        )
    )
    out.append(
        (
            TOPIC_STATE,
            "softhand.State",
            {
                "seq": rec["seq"],
                "t_ms": rec["t_ms"],
                "hand_state": rec["hand_state"],
                "hand_state_name": _name(P.STATE_NAMES, rec["hand_state"]),
                "fault_code": rec["fault_code"],
                "fault_name": _name(P.FAULT_NAMES, rec["fault_code"]),
                "fault_finger": rec["fault_finger"],
                "preset": rec["preset"],
                "preset_name": _preset_name(rec["preset"]),
                "fingers": [
                    {
                        "finger": i,
                        "state": f["state"],
                        "state_name": _name(P.STATE_NAMES, f["state"]),
                        "status": f["status"],
                        "status_name": _name(P.STATUS_NAMES, f["status"]),
                        "target_n": f["target_mN"] / 1000.0,
                        "duty_pct": f["duty_u16"] * 100.0 / 65535,
                    }
                    for i, f in zip(FINGERS, fs)
                ],
            },
        )
    )
    raw = {"host_time_s": host_time_s}
    for k in TELE_HEAD:
        raw[k] = rec[k]
    raw["fingers"] = [{k: f[k] for k in TELE_FINGER} for f in fs]
    out.append((TOPIC_TELEMETRY, "softhand.Telemetry", raw))
    return out


def truth_messages(sample, stamp_s):
    """[(topic, schema, message)] for one simulator truth sample (softhand.truth.load_truth's dicts:
    ``force_n``, ``angle_deg``, ``pressure_kpa`` per finger (gauge), ``object``, ``lift_m``...)."""
    st = _stamp(stamp_s)
    out = []
    if "angle_deg" in sample:
        out.append(
            (
                TRUTH_PREFIX + "/joint_states",
                "sensor_msgs/msg/JointState",
                _joints(st, [math.radians(a) for a in sample["angle_deg"]]),
            )
        )
    for i, fn in zip(FINGERS, sample.get("force_n") or ()):
        out.append(
            (wrench_topic(i, TRUTH_PREFIX), "geometry_msgs/msg/WrenchStamped", _wrench(st, "finger%d_pad" % i, fn))
        )
    for i, kpa in zip(FINGERS, sample.get("pressure_kpa") or ()):
        out.append(
            (
                pressure_topic(i, TRUTH_PREFIX),
                "sensor_msgs/msg/FluidPressure",
                _pressure(st, "finger%d_chamber" % i, kpa * 1000.0 + ATMOSPHERE_PA),
            )
        )
    world = {k: sample[k] for k in ("t", "object", "lift_m", "rotation_deg", "duty_u16", "led") if k in sample}
    out.append((TRUTH_PREFIX + "/world", "softhand.SimWorld", world))
    return out


# ---- channel registry over a sink (MCAP file or live server) ---------------------------------------------


class Channels:
    """Encodes messages and registers each topic once on ``sink``.

    ``sink`` has ``add_channel(topic, schema_name, schema_encoding, schema_bytes, message_encoding) -> handle``
    and ``send(handle, log_time_ns, data_bytes, sequence)``.
    """

    def __init__(self, sink):
        self.sink = sink
        self._chan = {}
        self._encoders = {}
        self._seq = {}

    def _encoder(self, schema):
        enc = self._encoders.get(schema)
        if enc is None:
            if schema in ROS2_MSGDEFS:
                from mcap_ros2._dynamic import serialize_dynamic

                enc = serialize_dynamic(schema, ROS2_MSGDEFS[schema])[schema]
            else:

                def enc(msg):
                    return json.dumps(msg, sort_keys=True, separators=(",", ":")).encode()

            self._encoders[schema] = enc
        return enc

    def _handle(self, topic, schema):
        h = self._chan.get(topic)
        if h is None:
            if schema in ROS2_MSGDEFS:
                h = self.sink.add_channel(topic, schema, "ros2msg", ROS2_MSGDEFS[schema].encode(), "cdr")
            else:
                h = self.sink.add_channel(
                    topic, schema, "jsonschema", json.dumps(JSON_SCHEMAS[schema], sort_keys=True).encode(), "json"
                )
            self._chan[topic] = h
            self._seq[topic] = 0
        return h

    def publish(self, messages, t_s):
        t_ns = int(round(t_s * 1e9))
        for topic, schema, msg in messages:
            h = self._handle(topic, schema)
            self._seq[topic] += 1
            self.sink.send(h, t_ns, self._encoder(schema)(msg), self._seq[topic])

    def record(self, rec, host_time_s):
        self.publish(record_messages(rec, host_time_s), host_time_s)

    def event(self, kind, t_s, text=None, event=None):
        msg = {"kind": kind, "host_time_s": t_s}
        if text is not None:
            msg["text"] = text
        if event is not None:
            msg["event"] = event
        self.publish([(TOPIC_EVENTS, "softhand.Event", msg)], t_s)

    def truth(self, sample, stamp_s):
        self.publish(truth_messages(sample, stamp_s), stamp_s)


class _McapSink:
    def __init__(self, writer):
        self.w = writer
        self._schemas = {}

    def add_channel(self, topic, schema_name, schema_encoding, schema_data, message_encoding):
        sid = self._schemas.get(schema_name)
        if sid is None:
            sid = self.w.register_schema(schema_name, schema_encoding, schema_data)
            self._schemas[schema_name] = sid
        return self.w.register_channel(topic, message_encoding, sid)

    def send(self, handle, t_ns, data, seq):
        self.w.add_message(handle, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)


# ---- the recorder --------------------------------------------------------------------------------------


class _Out:
    """The stream handed to mcap's Writer: unbuffered writes to the raw file, counting bytes (tell())."""

    def __init__(self, raw):
        self.raw = raw
        self.size = 0

    def write(self, data):
        from softhand.recorder import write_all

        data = bytes(data)
        write_all(self.raw, data)  # OSError: the recorder truncates the file to its last flush
        self.size += len(data)
        return len(data)

    def tell(self):
        return self.size

    def flush(self):
        pass


def _open_raw(path):
    return open(path, "wb", buffering=0)


class McapRecorder:
    """Write telemetry records to ``path`` as MCAP (see the module doc); the TelemetryRecorder interface.

    ``meta``: dict (``board``, ``firmware``, ``protocol``, ``calibration`` ... as the CSV header), stored as
    MCAP metadata ``softhand``. ``attachments``: {name: bytes or JSON-able object} (e.g. calibration.json).
    ``flush_s``: longest time (s, <= 0.5) a received record stays only in memory (one chunk per flush).
    ``opener(path) -> binary unbuffered file``: tests pass one that simulates a full disk.
    """

    def __init__(self, path, meta=None, flush_s=0.25, opener=None, attachments=None, compression="zstd"):
        from mcap.writer import CompressionType, Writer

        self.path = str(path)
        self.flush_s = min(float(flush_s), 0.5)
        self.rows = 0
        self.rows_on_disk = 0
        self.failed = None
        self.closed = False
        self._f = (opener or _open_raw)(self.path)
        self._out = _Out(self._f)
        self._good = 0  # file size after the last complete flush
        self._last_flush = time.monotonic()
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        meta = {k: _meta_str(v) for k, v in dict(meta or {}).items()}
        meta.setdefault("date", datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
        meta["atmosphere_Pa"] = str(ATMOSPHERE_PA)
        meta["pressure_note"] = "FluidPressure is gauge (board) + atmosphere_Pa"
        from softhand import __version__

        meta["host"] = "softhand " + __version__
        self._guard(self._start, comp, Writer, meta, attachments or {})

    def _start(self, comp, Writer, meta, attachments):
        # chunk_size only bounds a chunk between two flushes (a flush closes the chunk in progress)
        self._w = Writer(self._out, chunk_size=4 << 20, compression=comp)
        self._w.start(profile="ros2", library="softhand (mcap, mcap-ros2-support)")
        self._ch = Channels(_McapSink(self._w))
        self._w.add_metadata("softhand", meta)
        now = time.time_ns()
        for name, data in attachments.items():
            if not isinstance(data, (bytes, bytearray)):
                data = json.dumps(data, indent=1, sort_keys=True).encode()
            media = "application/json" if name.endswith(".json") else "application/octet-stream"
            self._w.add_attachment(now, now, name, media, bytes(data))
        self._w.flush()
        self._good = self._out.size

    def _guard(self, fn, *args):
        try:
            fn(*args)
        except OSError as e:
            from softhand.recorder import RecorderError

            self.failed = e
            try:
                self._f.truncate(self._good)  # drop a half-written chunk: every chunk left is whole
            except (OSError, ValueError, AttributeError):
                pass
            raise RecorderError(
                "cannot write %s (%s): the file keeps the %d records before it"
                % (self.path, e.strerror or e, self.rows_on_disk)
            ) from e

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _check(self):
        if self.failed is not None:
            from softhand.recorder import RecorderError

            raise RecorderError("recording to %s stopped: %s" % (self.path, self.failed))

    def write(self, rec, host_time_s=None):
        """Append one decoded record (every channel). Raises RecorderError once a write has failed."""
        self._check()
        t = time.time() if host_time_s is None else host_time_s
        self._guard(self._ch.record, rec, t)
        self.rows += 1
        self._maybe_flush()

    def truth(self, sample, stamp_s):
        """Append one simulator truth sample on /sim/truth/... at host time ``stamp_s``."""
        self._check()
        self._guard(self._ch.truth, sample, stamp_s)
        self._maybe_flush()

    def event(self, ev, host_time_s=None):
        """Append a board event (dict) to /softhand/events."""
        if self.failed is not None:
            return
        t = ev.get("_host_time", time.time()) if host_time_s is None else host_time_s
        body = {k: v for k, v in ev.items() if not k.startswith("_")}
        self._guard(self._ch.event, "event", t, None, body)
        self._maybe_flush()

    def note(self, text, host_time_s=None):
        """Append a free-text note (e.g. "board reset at seq 1234") to /softhand/events."""
        if self.failed is not None:
            return
        self._guard(self._ch.event, "note", time.time() if host_time_s is None else host_time_s, str(text))
        self._maybe_flush()

    def _maybe_flush(self):
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def poll(self):
        """Call when idle: flushes if the last flush is ``flush_s`` old."""
        if self.failed is None:
            self._maybe_flush()

    def flush(self):
        """Close the chunk in progress and hand it to the OS (RecorderError on a write error)."""
        self._last_flush = time.monotonic()
        if self.failed is not None:
            return
        self._guard(self._w.flush)
        self._good = self._out.size
        self.rows_on_disk = self.rows

    def close(self, reason=None, stats=None):
        """Write metadata ``softhand.end`` (reason, stats), the summary and the footer; close. Safe to call
        twice; never raises for a disk that is already full (the error stays in :attr:`failed`)."""
        if self.closed:
            return
        # closed before the tail: a close cut short (a second Ctrl-C) and called again from a finally must
        # not write a second softhand.end and summary
        self.closed = True
        try:
            if self.failed is None:
                end = {"records": str(self.rows), "end": "%.6f" % time.time()}
                for k, v in (stats or {}).items():
                    if k != "records":
                        end[k] = str(v)
                if reason:
                    end["reason"] = _meta_str(reason)
                try:
                    self.flush()
                    self._guard(self._w.add_metadata, "softhand.end", end)
                    self._guard(self._w.finish)
                except Exception:  # RecorderError: failed is set, the file keeps rows_on_disk records
                    pass
                else:
                    self.rows_on_disk = self.rows
        finally:
            from softhand.recorder import close_file

            close_file(self)


def _meta_str(v):
    from softhand.recorder import _one_line

    return _one_line(v)


# ---- reading -------------------------------------------------------------------------------------------


def read_mcap(path):
    """Read a recording back, complete or cut short (no summary after kill -9): a streaming read of every
    record up to the first damaged one. Returns a dict: ``metadata`` {name: dict}, ``attachments``
    {name: bytes}, ``messages`` {topic: [(log_time_ns, decoded message)]} (ROS 2 messages decoded by
    mcap_ros2, JSON ones by json), ``schemas`` {topic: schema name}, ``complete`` (footer seen),
    ``error`` (why the read stopped early, or None)."""
    from mcap import records as R
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    out = {"metadata": {}, "attachments": {}, "messages": {}, "schemas": {}, "complete": False, "error": None}
    schemas, channels, decoders = {}, {}, {}
    factory = DecoderFactory()
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            for r in reader.records:
                if isinstance(r, R.Schema):
                    schemas[r.id] = r
                elif isinstance(r, R.Channel):
                    channels[r.id] = r
                    if r.schema_id in schemas:
                        out["schemas"][r.topic] = schemas[r.schema_id].name
                elif isinstance(r, R.Message):
                    ch = channels[r.channel_id]
                    sc = schemas.get(ch.schema_id)
                    if ch.message_encoding == "json":
                        msg = json.loads(r.data)
                    else:
                        dec = decoders.get(ch.id)
                        if dec is None:
                            dec = decoders[ch.id] = factory.decoder_for(ch.message_encoding, sc)
                        msg = dec(r.data)
                    out["messages"].setdefault(ch.topic, []).append((r.log_time, msg))
                elif isinstance(r, R.Metadata):
                    out["metadata"][r.name] = dict(r.metadata)
                elif isinstance(r, R.Attachment):
                    out["attachments"][r.name] = bytes(r.data)
                elif isinstance(r, R.Footer):
                    out["complete"] = True
        except (McapError, EOFError, ValueError, KeyError, OSError) as e:
            out["error"] = "%s: %s" % (type(e).__name__, e)
    return out


# ---- conversion ----------------------------------------------------------------------------------------


def truth_clock(records, truth, board_offset_ms=None):
    """A function world time (s) -> host time (s) for the simulator's truth samples, or None when the logs
    never show it. The world's clock and the board's ``t_ms`` share a rate (both virtual time) and are
    aligned where a valve first opens (``board_offset_ms`` = board - world, default
    softhand.truth.clock_offset_ms); board ``t_ms`` -> host clock is a least-squares line through every
    record's (``t_ms``, ``host_time_s``), so a virtual board running at ``speed`` != 1 lines up too."""
    recs = [r if "fingers" in r else dict(r, fingers=fingers_of(r)) for r in records]
    if len(recs) < 2:
        return None
    if board_offset_ms is None:
        from softhand.truth import clock_offset_ms

        board_offset_ms = clock_offset_ms(recs, truth)
        if board_offset_ms is None:
            return None
    xs = [r["t_ms"] / 1000.0 for r in recs]
    ys = [r["host_time_s"] for r in recs]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx <= 0:
        return None
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
    off_s = board_offset_ms / 1000.0
    return lambda world_s: my + slope * (world_s + off_s - mx)


def convert_csv(csv_path, mcap_path, truth=None, truth_offset=None, board_offset_ms=None, attachments=None):
    """Convert a CSV recording (softhand.recorder format) to MCAP; returns a summary dict.

    Every row becomes a record on every channel at its ``host_time_s``; ``# event`` comment lines go
    to /softhand/events, other notes as notes, the ``# end`` line's counts to metadata ``softhand.end``.
    ``truth``: a list of simulator truth samples (or a path to the JSON-lines truth log), written to
    /sim/truth/...; ``truth_offset`` (s, host - world, a constant) defaults to :func:`truth_clock`'s
    alignment (``board_offset_ms`` passed on to it).
    """
    from softhand.recorder import read_csv

    meta, rows, notes = read_csv(csv_path)
    if isinstance(truth, (str, bytes)) or hasattr(truth, "__fspath__"):
        from softhand.truth import load_truth

        truth = load_truth(truth)
    summary = {"records": len(rows), "truth_samples": 0, "events": 0, "file": str(mcap_path)}
    end, events = {}, []
    for text in notes:
        if text.startswith("event "):
            parts = text.split(" ", 2)
            try:
                events.append((float(parts[1]), "event", json.loads(parts[2])))
                continue
            except (IndexError, ValueError):
                pass
        elif text.startswith("end "):
            for tok in text.split(" ")[2:]:
                if "=" in tok:
                    k, v = tok.split("=", 1)
                    end[k] = v
            if " reason=" in text:
                end["reason"] = text.split(" reason=", 1)[1]
            continue
        events.append((None, "note", text))
    meta = dict(meta, converted_from=str(csv_path))
    rec = McapRecorder(mcap_path, meta=meta, attachments=attachments, flush_s=0.5)
    try:
        t_last = rows[0]["host_time_s"] if rows else time.time()
        ev_i = 0
        timed = sorted((e for e in events if e[0] is not None), key=lambda e: e[0])
        for row in rows:
            while ev_i < len(timed) and timed[ev_i][0] <= row["host_time_s"]:
                rec.event(timed[ev_i][2], host_time_s=timed[ev_i][0])
                ev_i += 1
            rec.write(row, host_time_s=row["host_time_s"])
            t_last = row["host_time_s"]
        for t, _, body in timed[ev_i:]:
            rec.event(body, host_time_s=t)
        for _, _, text in (e for e in events if e[0] is None):
            rec.note(text, host_time_s=t_last)
        summary["events"] = len(events)
        if truth:
            if truth_offset is not None:
                clock = lambda world_s: world_s + truth_offset  # noqa: E731
                summary["truth_alignment"] = "given offset"
            else:
                clock = truth_clock(rows, truth, board_offset_ms)
                summary["truth_alignment"] = "first valve opening"
            if clock is None:
                t0 = rows[0]["host_time_s"] if rows else time.time()
                clock = lambda world_s: t0 + world_s - truth[0]["t"]  # noqa: E731
                summary["truth_alignment"] = "first sample (no valve opening in both logs)"
            for sample in truth:
                rec.truth(sample, clock(sample["t"]))
            summary["truth_samples"] = len(truth)
    finally:
        rec.close(reason=end.pop("reason", "converted"), stats=end)
    summary["bytes"] = rec._out.size
    return summary


def board_attachments(b, timeout=5.0):
    """Attachments for a recording from board ``b`` (a link.Board): ``hello.json`` (versions, board
    profile), ``calibration.json`` (``calib show``) and ``params.json`` (gains, thresholds: ``params``).
    What the board refuses or does not answer is left out (the recording must start anyway)."""
    from softhand import link

    out = {}
    if b.info:
        out["hello.json"] = b.info
    for name, cmd in (("calibration.json", "calib show"), ("params.json", "params")):
        try:
            out[name] = b.command(cmd, timeout=timeout)
        except link.LinkError:
            pass
    return out
