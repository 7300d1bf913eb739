# SPDX-License-Identifier: MIT
"""The live view of ``softhand monitor`` on a terminal (issue 20), drawn with the ``rich`` library.

- :class:`MonitorModel`: what the view shows, fed every telemetry record and event (``feed(kind, item,
  now)``); plain data, no I/O, so a recorded stream renders exactly as a live one.
- :func:`render` ``(model, width)``: a rich renderable, a header (hand state, fault spelled out with its
  finger and channel, calibration checksum, record rate, lost records, what to run next) and one row per
  finger (state, object status, angle, F_m, F_i, F_c, target, duty, a sparkline of F_c), never wider than
  ``width`` columns: on a narrow terminal F_m and F_i go first, then the trend, then angle/target/duty.
- :class:`MonitorView`: renders the model at the console's current width (follows a resized terminal).
- :class:`LiveView`: rich's ``Live`` display around it, redrawn in place from the caller's thread (no
  refresh thread: the model is never read while it changes) at most every ``refresh_s``.

Units on screen: degrees, newtons, percent (the wire's cdeg, mN, duty_u16).

``python -m softhand.liveview [--width N] [REC.csv]`` prints the view of a synthetic grasp (the README's
block comes from it), or of the end of a ``softhand monitor --record`` file.
"""

import collections
import sys
import time

from rich.console import Group
from rich.table import Table
from rich.text import Text

from softhand import hints
from softhand.records import finger_list as _finger_list
from softhand_shared import protocol, teledecode
from softhand_shared.version import FW_VERSION

TREND_S = 10.0  # the F_c sparkline covers the last 10 s of board time
RATE_WINDOW_S = 2.0  # record rate: arrivals over the last 2 s of host time
_SPARK = "▁▂▃▄▅▆▇█"
_NICE_N = (0.5, 1, 1.5, 2, 3, 5, 10, 20, 50, 100)
_STATE_STYLE = {
    "FAULT": "bold red",
    "FORCE": "green",
    "APPROACH": "cyan",
    "RELEASE": "cyan",
    "SWEEP": "magenta",
    "MANUAL": "magenta",
}
_STATUS_STYLE = {
    "HOLDING": "bold green",
    "CONTACT": "yellow",
    "MOVING": "cyan",
    "NO_OBJECT": "magenta",
    "LOST": "bold magenta",
    "FAULT": "bold red",
}


def _name(table, v):
    return table[v] if isinstance(v, int) and 0 <= v < len(table) else str(v)


class MonitorModel:
    """The latest telemetry and what the host knows about the board, for :func:`render`.

    ``calib``: {"valid", "reason", "checksum"} (status.calibration_info); ``stats``: the link's counters
    (records, gaps = lost records, crc_errors, bad_lines, resets), read at render time; ``fault_event``:
    {"code": name, "finger", "channel"} of the fault `status` reported at the start (later faults: their
    EV), the only source of the channel (telemetry carries code and finger).
    """

    def __init__(
        self,
        port=None,
        board=None,
        firmware=None,
        asked_hz=None,
        calib=None,
        stats=None,
        simulated=False,
        fault_event=None,
        trend_s=TREND_S,
        rate_window_s=RATE_WINDOW_S,
    ):
        self.port, self.board, self.firmware, self.asked_hz = port, board, firmware, asked_hz
        self.calib = calib or {"valid": None, "reason": None, "checksum": None}
        self.stats = stats if stats is not None else {}
        self.simulated = simulated
        self.trend_ms = int(trend_s * 1000)
        self.rate_window_s = rate_window_s
        self.last = None
        self.fingers = None
        self.records = 0
        self.fault_event = fault_event
        self.hist = [collections.deque() for _ in range(3)]  # (t_ms, fc_mN) over trend_s
        self.arrivals = collections.deque()  # host times (s) over rate_window_s

    def feed(self, kind, item, now=None):
        """One stream item: ``("T", record)`` (teledecode.decode_telemetry's dict, or a recorder CSV row)
        or ``("EV", event)``. ``now``: host time in s (default time.monotonic())."""
        if kind == "EV":
            if item.get("ev") == "fault":
                self.fault_event = item
            return
        if kind != "T":
            return
        now = time.monotonic() if now is None else now
        fingers = _finger_list(item)
        t = item["t_ms"]
        if self.last is not None and t < self.last["t_ms"]:  # board restarted: its clock too
            for h in self.hist:
                h.clear()
        self.last, self.fingers = item, fingers
        self.records += 1
        for h, fd in zip(self.hist, fingers):
            h.append((t, fd["fc_mN"]))
            while h and h[0][0] < t - self.trend_ms:
                h.popleft()
        self.arrivals.append(now)
        while self.arrivals and self.arrivals[0] < now - self.rate_window_s:
            self.arrivals.popleft()

    def rate_hz(self):
        """Records per second received over the last rate_window_s, or None before two arrived."""
        a = self.arrivals
        if len(a) < 2 or a[-1] <= a[0]:
            return None
        return (len(a) - 1) / (a[-1] - a[0])

    def fault(self):
        """(name, finger, channel) of the fault in the latest record, or None."""
        if not self.last or not self.last.get("fault_code"):
            return None
        name = _name(protocol.FAULT_NAMES, self.last["fault_code"])
        finger = self.last.get("fault_finger")
        ev = self.fault_event or {}
        channel = None
        if ev.get("code") in (None, name) and (ev.get("finger") in (None, finger)):
            channel = ev.get("channel")
        return name, finger, channel

    def hint_key(self):
        """The hints.HINTS key the header shows, or None: a latched fault first (the board shows it over
        CALIB), then a missing calibration."""
        f = self.fault()
        if f and f[0] != "CALIB":
            return "fault"
        if self.calib.get("valid") is False:
            return "calib"
        return None


# -- rendering ----------------------------------------------------------------------------------------

# (key, header, width, priority): columns of lower priority are dropped first when the terminal is narrow
_COLUMNS = (
    ("finger", "#", 1, 0),
    ("state", "state", 8, 0),
    ("object", "object", 9, 0),
    ("angle", "angle°", 6, 1),
    ("fm", "F_m N", 6, 3),
    ("fi", "F_i N", 6, 3),
    ("fc", "F_c N", 6, 0),
    ("target", "target", 6, 1),
    ("duty", "duty %", 6, 1),
)
_TREND_MIN, _TREND_MAX, _TREND_PRIORITY = 12, 60, 2


def _layout(width):
    """(columns kept, trend width or 0) for a terminal ``width`` columns wide (cells padded 1 each side,
    no edge padding): F_m/F_i go first, then the trend, then angle/target/duty."""
    cols = list(_COLUMNS)
    trend = True
    steps = [3, _TREND_PRIORITY, 1]
    while True:
        n = len(cols) + (1 if trend else 0)
        room = width - sum(c[2] for c in cols) - 2 * (n - 1)
        if trend and room >= _TREND_MIN:
            return cols, min(room, _TREND_MAX)
        if not trend and room >= 0 or not steps:
            return cols, 0
        drop = steps.pop(0)
        if drop == _TREND_PRIORITY:
            trend = False
        else:
            cols = [c for c in cols if c[3] != drop]


def _nice_top(mN):
    n = mN / 1000.0
    for v in _NICE_N:
        if n <= v:
            return v
    return _NICE_N[-1]


def sparkline(samples, t_end_ms, span_ms, width, top_n):
    """``samples`` [(t_ms, fc_mN)] -> ``width`` characters, oldest left: one bucket per span_ms/width of
    board time ending at t_end_ms, its mean scaled 0..top_n N onto 8 levels; a bucket with no record is a
    space (the stream had not started or a gap)."""
    sums = [0] * width
    counts = [0] * width
    t0 = t_end_ms - span_ms
    for t, v in samples:
        k = int((t - t0) * width // span_ms) if span_ms > 0 else width - 1
        if 0 <= k < width or k == width:
            k = min(k, width - 1)
            sums[k] += v
            counts[k] += 1
    out = []
    top = top_n * 1000.0
    for s, c in zip(sums, counts):
        if not c:
            out.append(" ")
            continue
        lvl = int(s / c / top * (len(_SPARK) - 1) + 0.5)
        out.append(_SPARK[max(0, min(len(_SPARK) - 1, lvl))])
    return "".join(out)


def _n(mN):
    return "%.3f" % (mN / 1000.0)


def _pack(pieces, width, sep="   "):
    """Join Text ``pieces`` into lines no wider than ``width``, breaking only between pieces (a piece
    wider than the terminal alone still wraps inside rich)."""
    lines, cur = [], None
    for p in pieces:
        if cur is not None and cur.cell_len + len(sep) + p.cell_len <= width:
            cur.append(sep)
            cur.append_text(p)
        else:
            if cur is not None:
                lines.append(cur)
            cur = p.copy()
    if cur is not None:
        lines.append(cur)
    return lines


def header(model, width=10**6):
    """The header lines (rich Text each), packed to ``width`` columns."""
    rec = model.last or {}
    where = Text.assemble(("softhand monitor", "bold"), " %s" % model.port if model.port else "")
    board = Text(
        "%s, firmware %s%s" % (model.board or "?", model.firmware or "?", ", simulated" if model.simulated else "")
    )
    hs = _name(protocol.STATE_NAMES, rec.get("hand_state")) if rec else "-"
    pre = rec.get("preset")
    preset = (
        "custom" if pre == protocol.PRESET_CUSTOM else (_name(protocol.PRESET_NAMES, pre) if pre is not None else "-")
    )
    first = [
        where,
        board,
        Text.assemble("hand ", (hs, _STATE_STYLE.get(hs, "bold"))),
        Text("preset %s" % preset),
        Text("t %.2f s  #%d" % (rec["t_ms"] / 1000.0, rec["seq"]) if rec else "(no record yet)"),
    ]
    f = model.fault()
    cal = model.calib
    if f:
        fault = Text.assemble("fault: ", (hints.fault_text(*f, calib_reason=cal.get("reason")), "bold red"))
    else:
        fault = Text.assemble("fault: ", ("none", "green"))
    if cal.get("valid"):
        c = Text.assemble("calibration: ", ("%s" % (cal.get("checksum") or "valid"), "green"))
        if cal.get("reason"):
            c.append("  WARNING: %s" % cal["reason"], "yellow")
    elif cal.get("valid") is None:
        c = Text("calibration: unknown (%s)" % (cal.get("reason") or "the board did not say"))
    else:
        c = Text.assemble("calibration: ", ("NOT valid: %s" % (cal.get("reason") or "no calibration"), "bold red"))
    st = model.stats
    rate = model.rate_hz()
    counts = [
        Text("records %d" % st.get("records", model.records)),
        Text(
            "rate %s/s%s"
            % ("-" if rate is None else "%.1f" % rate, " (asked %d)" % model.asked_hz if model.asked_hz else "")
        ),
        Text("lost %d" % st.get("gaps", 0)),
        Text("crc errors %d" % st.get("crc_errors", 0)),
        Text("bad lines %d" % st.get("bad_lines", 0)),
        Text("board resets %d" % st.get("resets", 0)),
    ]
    lines = _pack(first, width) + [fault, c] + _pack(counts, width)
    key = model.hint_key()
    if key:
        lines.append(Text(hints.short_hint(key, model.simulated), style="bold yellow"))
    return lines


def finger_table(model, width):
    cols, trend_w = _layout(width)
    table = Table(
        box=None,
        padding=(0, 1),
        pad_edge=False,
        show_edge=False,
        expand=False,
        header_style="bold",
        collapse_padding=False,
    )
    for key, head, w, _ in cols:
        table.add_column(
            head,
            width=w,
            min_width=w,
            max_width=w,
            no_wrap=True,
            overflow="ellipsis",
            justify="left" if key in ("state", "object") else "right",
        )
    top = 0.5
    if trend_w:
        peak = 0
        for h in model.hist:
            for _, v in h:
                peak = max(peak, v)
        for fd in model.fingers or ():
            peak = max(peak, fd["target_mN"])
        top = _nice_top(peak)
        label = "F_c last %g s, 0-%g N" % (model.trend_ms / 1000.0, top)
        if len(label) > trend_w:
            label = "F_c 0-%g N" % top
        table.add_column(
            label, width=trend_w, min_width=trend_w, max_width=trend_w, no_wrap=True, overflow="crop", justify="left"
        )
    t_end = model.last["t_ms"] if model.last else 0
    for i in range(3):
        fd = model.fingers[i] if model.fingers else None
        row = []
        for key, _, _, _ in cols:
            if key == "finger":
                row.append(str(i + 1))
            elif fd is None:
                row.append("-")
            elif key == "state":
                s = _name(protocol.STATE_NAMES, fd["state"])
                row.append(Text(s, style=_STATE_STYLE.get(s, "")))
            elif key == "object":
                s = _name(protocol.STATUS_NAMES, fd["status"])
                row.append(Text(s, style=_STATUS_STYLE.get(s, "")))
            elif key == "angle":
                row.append("%.1f" % (fd["angle_cdeg"] / 100.0))
            elif key == "duty":
                row.append("%.1f" % (fd["duty_u16"] * 100.0 / 65535))
            else:
                row.append(_n(fd[{"fm": "fm_mN", "fi": "fi_mN", "fc": "fc_mN", "target": "target_mN"}[key]]))
        if trend_w:
            row.append(Text(sparkline(model.hist[i], t_end, model.trend_ms, trend_w, top), style="cyan"))
        table.add_row(*row)
    return table


def render(model, width):
    """The whole view for a terminal ``width`` columns wide (a rich Group)."""
    return Group(*header(model, width), Text(""), finger_table(model, width))


class MonitorView:
    """A rich renderable: :func:`render` at the width rich offers (the terminal's, when it is resized)."""

    def __init__(self, model):
        self.model = model

    def __rich_console__(self, console, options):
        # 2 columns spare: the terminal echoes Ctrl-C as "^C" after the last row; on a full-width row it
        # would wrap, and the final redraw would then start one line low (the top line left twice)
        yield render(self.model, max(20, options.max_width - 2))


class LiveView:
    """``with LiveView(model, file=sys.stdout) as v: ... v.feed(kind, item)``: the view redrawn in place.

    The last frame stays on the screen when it ends (Ctrl-C, duration), so the summary prints below it.
    """

    def __init__(self, model, file=None, refresh_s=0.25, console=None):
        from rich.console import Console
        from rich.live import Live

        self.model = model
        self.refresh_s = refresh_s
        self.console = console or Console(file=file or sys.stdout)
        self._live = Live(MonitorView(model), console=self.console, auto_refresh=False, transient=False)
        self._last = 0.0
        self.failed = None

    def __enter__(self):
        self._live.start(refresh=True)
        return self

    def __exit__(self, *exc):
        if self.failed:
            return
        try:
            self._live.refresh()
        finally:
            self._live.stop()

    def feed(self, kind, item):
        """Take one stream item; redraw if refresh_s has passed. A view that fails to draw stops drawing
        (said once on stderr) and never stops the monitor: the recording matters more than the view."""
        now = time.monotonic()
        if self.failed:
            return
        try:
            self.model.feed(kind, item, now)
            if now - self._last >= self.refresh_s:
                self._last = now
                self._live.refresh()
        except Exception as e:
            self.failed = e
            try:
                self._live.stop()
            except Exception:
                pass
            print(
                "softhand monitor: the live view stopped (%s: %s); monitoring goes on" % (type(e).__name__, e),
                file=sys.stderr,
            )


# -- a view without a board: synthetic grasp, or a recording ------------------------------------------


def synthetic_stream(seconds=10.0, rate_hz=100, lose_every=0):
    """A plausible plastic-cup grasp as wire records ("T" lines, protocol's encoder): fingers close in
    APPROACH, touch, hold 0.5/0.5/1.0 N in FORCE. ``lose_every`` > 0 drops every n-th record (a gap).
    Yields (host_time_s, line bytes). For the README's block and the tests; not a plant model."""
    enc = protocol.TelemetryEncoder()
    targets = protocol.PRESETS["plastic_cup"]
    touch_ms = (1800, 2000, 2300)
    n = int(seconds * rate_hz)
    for k in range(n):
        if lose_every and k % lose_every == lose_every - 1:
            continue
        t = 5000 + k * 1000 // rate_hz
        rel = t - 5000
        vals = [k, t, protocol.STATE_FORCE if rel > min(touch_ms) else protocol.STATE_APPROACH, 0, 0, 0]
        for i in range(3):
            touched = rel >= touch_ms[i]
            ang = min(rel, touch_ms[i]) * 14 // 10 + 500 * i  # cdeg: 1.4 deg per 100 ms
            fi = ang * ang // 20000  # internal force grows with bend
            ramp = min(1.0, (rel - touch_ms[i]) / 600.0) if touched else 0.0
            wobble = ((k * 37 + i * 11) % 23 - 11) * 3  # a few mN of noise
            fc = int(targets[i] * ramp * (1.15 - 0.15 * ramp)) + (wobble if touched else 0)
            status = (
                (protocol.STATUS_HOLDING if ramp >= 1 else protocol.STATUS_CONTACT)
                if touched
                else protocol.STATUS_MOVING
            )
            state = protocol.STATE_FORCE if touched else protocol.STATE_APPROACH
            duty = min(60000, 9000 + rel * 8) if not touched else 22000 + fc * 6
            vals += [state, status, ang, fi + fc, fi, fc, targets[i], duty, 30000 + ang, 20000 + fc, -1]
        yield 1000.0 + k / rate_hz, enc.encode_bytes(vals)


def model_from_lines(lines, **kw):
    """A MonitorModel fed from (host_time_s, telemetry line) pairs, e.g. synthetic_stream()'s (no link
    in between: ``stats`` counts the records only; a stream read through softhand.link has the link's)."""
    m = MonitorModel(**kw)
    for now, line in lines:
        m.stats["records"] = m.stats.get("records", 0) + 1
        m.feed("T", teledecode.decode_telemetry(line), now)
    return m


def main(argv=None):
    import argparse
    from rich.console import Console

    p = argparse.ArgumentParser(
        prog="python -m softhand.liveview",
        description="Print softhand monitor's live view once: of a synthetic grasp, or of the end of a recording.",
    )
    p.add_argument("recording", nargs="?", help="CSV from `softhand monitor --record`")
    p.add_argument("--width", type=int, default=110)
    args = p.parse_args(argv)
    if args.recording:
        from softhand.recorder import read_csv

        meta, rows, _ = read_csv(args.recording)
        cal = meta.get("calibration", "")
        m = MonitorModel(
            board=meta.get("board"),
            firmware=meta.get("firmware"),
            port=meta.get("port"),
            calib={
                "valid": not cal.startswith("none"),
                "checksum": cal,
                "reason": cal[6:-1] if cal.startswith("none (") else None,
            },
        )
        for r in rows:
            m.feed("T", r, r["host_time_s"])
    else:
        m = model_from_lines(
            synthetic_stream(),
            port="/dev/ttyACM0",
            board="pico",
            firmware=FW_VERSION,
            asked_hz=100,
            calib={"valid": True, "checksum": "df1e0fb0", "reason": None},
        )
    console = Console(width=args.width, file=sys.stdout, color_system=None, force_terminal=False)
    console.print(render(m, args.width))
    return 0


if __name__ == "__main__":
    sys.exit(main())
