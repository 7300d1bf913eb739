# SPDX-License-Identifier: MIT
"""Telemetry recorder: every decoded record to a CSV file, safely (MCAP: softhand.mcaplog; softhand.recording.open_recorder picks by file name).

File format (one **wide row per record**, all three fingers on it, so a row is exactly one control-step
snapshot and a row count is a record count)::

    # softhand telemetry
    # board: <board name from hello>
    # firmware: <fw version>
    # protocol: <protocol version>
    # calibration: <checksum or "none (<reason>)">
    # date: <ISO 8601 UTC start time>
    # columns: host_time_s,seq,t_ms,hand_state,...
    host_time_s,seq,t_ms,hand_state,fault_code,fault_finger,preset,f1_state,f1_status,f1_angle_cdeg,...
    1765620000.123456,0,1234,0,0,0,0,...
    # event 1765620001.000000 {"ev": "state", ...}
    # end 1765620010.000000 records=... gaps=... crc_errors=... bad_lines=... resets=... reason=...

Lines starting with ``#`` are comments (``numpy.genfromtxt(..., comments="#")`` and
``pandas.read_csv(..., comment="#")`` skip them); events and notes (a board reset, the reason the
recording ended) are comment lines in arrival order. Units are those of the wire protocol and are in the
column names (``*_cdeg``, ``*_mN``, ``*_u16``; ``*_raw`` are ADC counts, ``press_raw`` -1 = no sensor);
``host_time_s`` is the host's wall clock (UNIX seconds) when the record was received; the other columns
are the wire record's fields in wire order (``softhand_shared.teledecode.TELE_HEAD``, then
``TELE_FINGER`` per finger prefixed ``f1_`` .. ``f3_``; ``preset`` -1 = targets given as numbers).

Durability: rows are buffered in memory and written to the OS at least every ``flush_s`` (0.5 s at most)
and at :meth:`close`, so a Ctrl-C, an unplugged port or a board reset loses nothing already received.
On a write error (e.g. ``ENOSPC``, disk full) the file is cut back to its last complete line, the
recorder stops (:attr:`failed` holds the OSError) and :attr:`rows_on_disk` tells how many records the
file keeps; further records raise :class:`RecorderError`.
"""

import datetime
import errno
import json
import time

from softhand_shared.teledecode import TELE_FINGER as FINGER_FIELDS, TELE_HEAD as HAND_FIELDS

COLUMNS = ("host_time_s",) + HAND_FIELDS + tuple("f%d_%s" % (i, f) for i in (1, 2, 3) for f in FINGER_FIELDS)


class RecorderError(Exception):
    """The recording cannot continue (write failed); ``.cause`` is the OSError."""


def record_row(rec, host_time_s):
    """The CSV values of one decoded telemetry record, in COLUMNS order (list of str).

    Accepts the decoder's record dict: hand fields at the top level and per-finger fields either in a
    list ``rec["fingers"]`` of 3 dicts or flat as ``f1_angle_cdeg`` etc.
    """
    out = ["%.6f" % host_time_s]
    for k in HAND_FIELDS:
        out.append(str(rec[k]))
    fingers = rec.get("fingers")
    for i in (1, 2, 3):
        fd = fingers[i - 1] if fingers is not None else None
        for f in FINGER_FIELDS:
            v = fd[f] if fd is not None else rec["f%d_%s" % (i, f)]
            out.append(str(v))
    return out


class TelemetryRecorder:
    """Write telemetry records to ``path`` as CSV (see the module doc for the format).

    ``meta``: dict with optional ``board``, ``firmware``, ``protocol``, ``calibration`` (header values).
    ``flush_s``: longest time (s, <= 0.5) a received record stays only in memory.
    ``opener``: ``opener(path) -> binary unbuffered file``; tests pass one that simulates a full disk.
    """

    def __init__(self, path, meta=None, flush_s=0.25, opener=None):
        self.path = str(path)
        self.flush_s = min(float(flush_s), 0.5)
        self.rows = 0  # records accepted
        self.rows_on_disk = 0  # records handed to the OS (survive a crash of this process)
        self.failed = None  # the OSError that stopped the recording
        self.closed = False
        self._pending = []  # (bytes, is_record)
        self._last_flush = time.monotonic()
        self._f = (opener or _open_raw)(self.path)
        self._size = 0
        meta = dict(meta or {})
        head = ["# softhand telemetry"]
        for key in ("board", "firmware", "protocol", "calibration"):
            head.append("# %s: %s" % (key, _one_line(meta.pop(key, "unknown"))))
        head.append("# date: %s" % datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
        for key, val in sorted(meta.items()):
            head.append("# %s: %s" % (key, _one_line(val)))
        head.append("# columns: " + ",".join(COLUMNS))
        head.append(",".join(COLUMNS))
        for line in head:
            self._pending.append(((line + "\n").encode(), False))
        self.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def write(self, rec, host_time_s=None):
        """Append one decoded record. Raises RecorderError once a write has failed."""
        if self.failed is not None:
            raise RecorderError("recording to %s stopped: %s" % (self.path, self.failed))
        row = record_row(rec, time.time() if host_time_s is None else host_time_s)
        self._pending.append(((",".join(row) + "\n").encode(), True))
        self.rows += 1
        self._maybe_flush()

    def event(self, ev, host_time_s=None):
        """Append an event (dict) as a comment line."""
        t = ev.get("_host_time", time.time()) if host_time_s is None else host_time_s
        body = {k: v for k, v in ev.items() if not k.startswith("_")}
        self.note("event %.6f %s" % (t, json.dumps(body, sort_keys=True)))

    def note(self, text):
        """Append a free-text comment line (e.g. "board reset at seq 1234")."""
        if self.failed is not None:
            return
        self._pending.append((("# " + _one_line(text) + "\n").encode(), False))
        self._maybe_flush()

    def _maybe_flush(self):
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def poll(self):
        """Call when idle: flushes if the last flush is ``flush_s`` old (so a quiet stream still lands)."""
        if self._pending and self.failed is None:
            self._maybe_flush()

    def flush(self):
        """Hand every pending line to the OS. On OSError: cut the file to its last complete line,
        remember the error in :attr:`failed` and raise RecorderError."""
        self._last_flush = time.monotonic()
        if self.failed is not None or not self._pending:
            return
        pending, self._pending = self._pending, []
        for i, (data, is_rec) in enumerate(pending):
            try:
                write_all(self._f, data)
            except OSError as e:
                self.failed = e
                self._cut_back()
                raise RecorderError(
                    "cannot write %s (%s): the file keeps the %d records before it"
                    % (self.path, e.strerror or e, self.rows_on_disk)
                ) from e
            self._size += len(data)
            if is_rec:
                self.rows_on_disk += 1

    def _cut_back(self):
        # a partial write may have left half a line; drop it so every row in the file is whole
        try:
            self._f.truncate(self._size)
        except (OSError, ValueError, AttributeError):
            pass

    def close(self, reason=None, stats=None):
        """Write the end line (reason, stats), flush and close. Safe to call twice; never raises for a
        disk that is already full (the error stays in :attr:`failed`)."""
        if self.closed:
            return
        # closed before the end line: a close cut short (a second Ctrl-C) and called again from a finally
        # must not write a second end line
        self.closed = True
        try:
            if self.failed is None:
                parts = ["end %.6f" % time.time(), "records=%d" % self.rows]
                for k, v in (stats or {}).items():
                    if k != "records":
                        parts.append("%s=%s" % (k, v))
                if reason:
                    parts.append("reason=" + _one_line(reason))
                self._pending.append((("# " + " ".join(parts) + "\n").encode(), False))
                try:
                    self.flush()
                except RecorderError:
                    pass
        finally:
            close_file(self)


def close_file(rec):
    """Close a recorder's file ``rec._f``; an OSError on close becomes ``rec.failed`` unless one is there."""
    try:
        rec._f.close()
    except OSError as e:
        if rec.failed is None:
            rec.failed = e


def write_all(f, data):
    """Write every byte of ``data`` to the unbuffered file ``f`` (a short write is retried; 0 written is
    EIO); raises the OSError of a failed write. Returns len(data)."""
    data = memoryview(data)
    done = 0
    while done < len(data):
        n = f.write(data[done:])
        if not n:
            raise OSError(errno.EIO, "write returned %r" % n)
        done += n
    return done


def _open_raw(path):
    # unbuffered: each flush() is one write() to the OS, so rows_on_disk is exact
    return open(path, "wb", buffering=0)


def _one_line(val):
    return " ".join(str(val).split())


def read_csv(path):
    """Read a recording back: (meta dict from the ``# key: value`` header, list of row dicts with int
    values, list of comment lines after the header). For tests and analysis."""
    meta, rows, notes = {}, [], []
    cols = None
    with open(path) as f:
        for line in f:
            line = line.rstrip("\n")
            if line.startswith("#"):
                text = line[1:].strip()
                if cols is None and ": " in text:
                    k, v = text.split(": ", 1)
                    meta[k] = v
                elif cols is not None:
                    notes.append(text)
                continue
            if cols is None:
                cols = line.split(",")
                continue
            vals = line.split(",")
            row = {}
            for k, v in zip(cols, vals):
                row[k] = float(v) if k == "host_time_s" else int(v)
            rows.append(row)
    return meta, rows, notes
