# SPDX-License-Identifier: MIT
"""Live view: the recording's channels served over the Foxglove WebSocket protocol (``softhand monitor
--foxglove [--ws-port 8765]``), for Foxglove or Lichtblick ("Open connection" -> Foxglove WebSocket ->
``ws://localhost:8765``).

Needs the optional extra ``pip install 'softhand[live]'`` (the ``foxglove-sdk`` package); the base install
stays small. Channels, types and units are exactly those of an MCAP recording (softhand.mcaplog), so a
layout made on a recording works live. Services (JSON request and response, Foxglove's "Call service"
panel):

- ``/softhand/grasp``: ``{"preset": "plastic_cup"}`` or ``{"forces_n": [0.5, 0.5, 1.0]}``;
- ``/softhand/release``: ``{}``;
- ``/softhand/target``: ``{"forces_n": [f1, f2, f3]}`` (new targets while grasping).

A service answers ``{"ok": true, "reply": {...}}`` with the board's reply, or
``{"ok": false, "error": "..."}`` when the board refuses it or the request is malformed.
"""

import json
import math
import time

from softhand import mcaplog

INSTALL_HINT = "the live view needs the optional extra: pip install 'softhand[live]' (the foxglove-sdk package)"
DEFAULT_WS_PORT = 8765


class LiveUnavailable(Exception):
    """foxglove-sdk is not installed."""


def _foxglove():
    try:
        import foxglove
    except ImportError as e:
        raise LiveUnavailable(INSTALL_HINT) from e
    return foxglove


def require():
    """Raise LiveUnavailable (its message: how to install the extra) unless foxglove-sdk is importable."""
    _foxglove()


class _FoxgloveSink:
    def __init__(self, fg, context):
        self.fg = fg
        self.context = context

    def add_channel(self, topic, schema_name, schema_encoding, schema_data, message_encoding):
        schema = self.fg.Schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        return self.fg.Channel(topic, schema=schema, message_encoding=message_encoding, context=self.context)

    def send(self, channel, t_ns, data, seq):
        channel.log(data, log_time=t_ns)


def _forces_mN(req):
    f = req.get("forces_n")
    if not isinstance(f, list) or len(f) != 3:
        raise ValueError('give "forces_n": [f1, f2, f3] in newtons')
    out = []
    for v in f:
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or v > 100:
            raise ValueError("forces must be numbers 0..100 N, got %r" % (v,))
        out.append(int(round(v * 1000)))
    return out


def request_line(service, req):
    """The board command for a service call (``service`` "grasp" | "release" | "target"); ValueError for a
    malformed request."""
    if not isinstance(req, dict):
        raise ValueError("the request must be a JSON object")
    if service == "release":
        return "release"
    if service == "target":
        return "target %d %d %d" % tuple(_forces_mN(req))
    if service == "grasp":
        if "preset" in req:
            from softhand_shared import protocol as P

            if req["preset"] not in P.PRESETS:
                raise ValueError("unknown preset %r (known: %s)" % (req["preset"], ", ".join(sorted(P.PRESETS))))
            return "grasp %s" % req["preset"]
        return "grasp %d %d %d" % tuple(_forces_mN(req))
    raise ValueError("unknown service %r" % service)


class LiveServer:
    """A Foxglove WebSocket server publishing telemetry; the recorder interface (write, event, note,
    poll, close) so softhand.monitor.run_monitor can feed it like a file.

    ``board``: a link.Board; its commands are offered as services (None: no services).
    ``host`` 127.0.0.1 by default (this machine only); ``port`` 0 picks a free one (see :attr:`port`).
    """

    failed = None

    def __init__(self, board=None, port=DEFAULT_WS_PORT, host="127.0.0.1", name="softhand"):
        fg = _foxglove()
        self.board = board
        self.context = fg.Context()
        self._ch = mcaplog.Channels(_FoxgloveSink(fg, self.context))
        services = []
        if board is not None:
            ws = fg.websocket
            req_schema = ws.MessageSchema(
                encoding="json",
                schema=fg.Schema(
                    name="softhand.ServiceRequest",
                    encoding="jsonschema",
                    data=json.dumps(
                        {
                            "type": "object",
                            "properties": {
                                "preset": {"type": "string"},
                                "forces_n": {"type": "array", "items": {"type": "number"}},
                            },
                        }
                    ).encode(),
                ),
            )
            resp_schema = ws.MessageSchema(
                encoding="json",
                schema=fg.Schema(
                    name="softhand.ServiceResponse",
                    encoding="jsonschema",
                    data=json.dumps(
                        {
                            "type": "object",
                            "properties": {
                                "ok": {"type": "boolean"},
                                "error": {"type": "string"},
                                "reply": {"type": "object"},
                            },
                        }
                    ).encode(),
                ),
            )
            for svc in ("grasp", "release", "target"):
                services.append(
                    ws.Service(
                        "/softhand/" + svc,
                        handler=self._handler(svc),
                        schema=ws.ServiceSchema("softhand.%s" % svc, request=req_schema, response=resp_schema),
                    )
                )
        self.server = fg.start_server(name=name, host=host, port=port, services=services or None, context=self.context)
        self.port = self.server.port
        self.url = "ws://%s:%d" % (host, self.port)
        self.calls = []  # (service, request line, ok) for each call served

    def _handler(self, svc):
        def handle(request):
            from softhand import link

            try:
                req = json.loads(bytes(request.payload) or b"{}")
                line = request_line(svc, req)
            except ValueError as e:
                self.calls.append((svc, None, False))
                return json.dumps({"ok": False, "error": str(e)}).encode()
            try:
                reply = self.board.command(line, timeout=5.0)
            except link.LinkError as e:
                self.calls.append((svc, line, False))
                return json.dumps({"ok": False, "error": str(e)}).encode()
            self.calls.append((svc, line, True))
            return json.dumps({"ok": True, "reply": reply}).encode()

        return handle

    # -- the recorder interface ----------------------------------------------------------------------
    def write(self, rec, host_time_s=None):
        self._ch.record(rec, time.time() if host_time_s is None else host_time_s)

    def truth(self, sample, stamp_s):
        self._ch.truth(sample, stamp_s)

    def event(self, ev, host_time_s=None):
        t = ev.get("_host_time", time.time()) if host_time_s is None else host_time_s
        self._ch.event("event", t, None, {k: v for k, v in ev.items() if not k.startswith("_")})

    def note(self, text, host_time_s=None):
        self._ch.event("note", time.time() if host_time_s is None else host_time_s, str(text))

    def poll(self):
        pass

    def flush(self):
        pass

    def close(self, reason=None, stats=None):
        try:
            self.server.stop()
        except Exception:
            pass


class Tee:
    """Several recorder-like sinks fed as one (a file recorder and the live server). ``failed`` is the
    first file recorder's failure (a live view never stops the recording)."""

    def __init__(self, *sinks):
        self.sinks = [s for s in sinks if s is not None]

    @property
    def failed(self):
        for s in self.sinks:
            if getattr(s, "failed", None) is not None:
                return s.failed
        return None

    def write(self, rec, host_time_s=None):
        t = time.time() if host_time_s is None else host_time_s
        for s in self.sinks:
            s.write(rec, t)

    def event(self, ev, host_time_s=None):
        for s in self.sinks:
            s.event(ev, host_time_s)

    def note(self, text):
        for s in self.sinks:
            s.note(text)

    def poll(self):
        for s in self.sinks:
            s.poll()
