# SPDX-License-Identifier: MIT
"""The host's serial link to a softhand board (real or virtual), speaking DESIGN.md "Wire protocol".

One background thread reads the port all the time, so the board's USB/pty buffer never fills (a board
that blocks on a full output buffer would miss its 5 ms control deadline) and nothing the board says is
lost while the caller is busy. It sorts every line:

- ``OK <cmd> {json}`` / ``ERR <cmd> <code> <message>``: replies, consumed by :meth:`Board.command`;
- ``T,...*CRC``: telemetry, decoded by ``softhand_shared.teledecode.decode_telemetry`` into a record dict
  and queued for :meth:`Board.records` (unbounded queue: a recording must not drop records);
- ``EV {json}``: events, appended to :attr:`Board.events` (and queued in order with the records);
- anything else (REPL banner, prompts, tracebacks): kept in :attr:`Board.other_lines`, and used to tell
  that the board sits at a MicroPython REPL instead of running ``main.py``.

Byte 0x03 (Ctrl-C) is never written except by :meth:`Board.interrupt`: it is the REPL's interrupt key
and mpremote's way in, so the firmware leaves it alone and so do we.

Usage::

    with Board.open("/dev/ttyACM0") as b:
        info = b.hello()                 # raises ProtocolMismatch on a version mismatch
        st = b.command("status")
        b.telemetry(100)
        for rec in b.records(timeout=2.0, duration=5.0):
            ...
        print(b.stats)                   # records, gaps, crc_errors, bad_lines, resets
"""

import collections
import json
import os
import queue
import re
import threading
import time

import serial

from softhand_shared import protocol, teledecode

SEQ_MOD = 1 << 24  # telemetry seq counts modulo 2**24 (DESIGN.md)
MAX_LINE = 160  # host -> board line limit in bytes, without the newline (DESIGN.md)
DEFAULT_BAUD = 115200
_READ_CHUNK = 4096
_KEEP_OTHER = 200  # how many non-protocol lines to keep for diagnostics


class LinkError(Exception):
    """Base of every error this module raises; the CLI maps all of them to exit code 3."""


class BoardError(LinkError):
    """The board refused a command: ``ERR <cmd> <code> <message>``.

    ``code`` is one of the protocol's codes (parse, unknown, arity, range, state, calib, busy, io).
    """

    def __init__(self, cmd, code, message):
        self.cmd, self.code, self.message = cmd, code, message
        super().__init__("board refused %r: %s: %s" % (cmd, code, message))


class BoardTimeout(LinkError):
    """Nothing (or no matching reply) arrived in time."""


class NotRunning(BoardTimeout):
    """The board answers as a MicroPython REPL: ``main.py`` (the firmware) is not running."""


class ProtocolMismatch(LinkError):
    """Host and board speak different protocol versions (or the board has no softhand firmware)."""


class PortError(LinkError):
    """The serial port failed (unplugged, closed, permission): wraps the serial/OS exception."""


class LineNoise(LinkError):
    """The board answered, but with a line this host cannot parse, or it refused a line the host never
    sent (``ERR ? parse ...``): the serial line is noisy or another program wrote to the port."""


def crc16_ccitt_false(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE of all of ``data`` (bytes): the wire protocol's one implementation,
    ``protocol.crc16``, for callers holding bytes rather than a buffer and a length. Used to tell a CRC
    failure from a malformed line when ``teledecode.decode_telemetry`` rejects one (both are a ValueError)."""
    return protocol.crc16(data, len(data), crc)


def classify_bad_telemetry(line):
    """For a ``T,`` line the decoder rejected: ``"crc"`` if its CRC field is well formed but wrong
    (the body arrived damaged), else ``"bad"`` (truncated or malformed)."""
    star = line.rfind("*")
    if star < 0 or len(line) - star - 1 != 4:
        return "bad"
    try:
        want = int(line[star + 1 :], 16)
    except ValueError:
        return "bad"
    body = line[:star].encode("ascii", "replace")
    return "crc" if crc16_ccitt_false(body) != want else "bad"


class CommandTextError(ValueError):
    """A line the protocol does not allow (non-printable byte, too long, double spaces): never sent."""


def check_command_text(text):
    """Raise CommandTextError (a ValueError) unless ``text`` is a legal host -> board line (DESIGN.md): printable ASCII
    0x20..0x7e only (so never 0x03), at most MAX_LINE bytes, no leading/trailing/double spaces."""
    if not text or len(text) > MAX_LINE:
        raise CommandTextError("command must be 1..%d characters, got %d" % (MAX_LINE, len(text)))
    for ch in text:
        if not " " <= ch <= "~":
            raise CommandTextError("command contains a byte outside printable ASCII: %r" % ch)
    if "  " in text or text.strip(" ") != text:
        raise CommandTextError("command tokens must be separated by single spaces: %r" % text)


class Board:
    """A softhand board on a serial port. Create with :meth:`open`; use as a context manager.

    Attributes:
        events: list of event dicts (``EV`` lines) received so far, oldest first.
        other_lines: deque of recent non-protocol lines (REPL output, tracebacks).
        stats: dict ``records`` (decoded telemetry records), ``gaps`` (records missing by seq, modulo
            2**24), ``crc_errors`` (telemetry lines with a wrong CRC), ``bad_lines`` (malformed
            telemetry or unparseable replies/events), ``resets`` (board restarts seen: a boot event
            or seq running backwards).
        info: the last ``hello`` reply (dict) or None.
    """

    def __init__(self, ser, port=None):
        self._ser = ser
        self.port = port
        self.events = []
        self.other_lines = collections.deque(maxlen=_KEEP_OTHER)
        self.stats = {"records": 0, "gaps": 0, "crc_errors": 0, "bad_lines": 0, "resets": 0, "stray_replies": 0}
        self.info = None
        self.boot_error = None  # last exception line the board printed (e.g. main.py's crash)
        self._replies = queue.Queue()
        self._stream = queue.Queue()  # ("T", record) / ("EV", event) / ("X", exception) in arrival order
        self._last_seq = None
        self._partial = b""
        self._repl_seen = 0.0  # monotonic time a REPL prompt/banner was last seen
        self._raw_repl = False
        self._error = None
        self._closing = False
        self._wlock = threading.Lock()
        self._cmd_lock = threading.RLock()  # one command at a time (API users, live-view services)
        self._last_rx = 0.0  # monotonic time bytes last arrived
        self._thread = threading.Thread(target=self._reader, name="softhand-link", daemon=True)
        self._thread.start()

    # -- opening and closing ---------------------------------------------------------------------
    @classmethod
    def open(cls, port, baud=DEFAULT_BAUD, timeout=2.0, resync=True):
        """Open ``port`` (a device path, or any pyserial URL) at ``baud``.

        ``timeout`` (s) bounds the open itself; raises PortError when the port cannot be opened.
        ``resync`` (default): start the session with a lone ``\\n`` (see :meth:`resync`).
        """
        if not port:
            raise PortError("no serial port given: use --port PORT or set SOFTHAND_PORT")
        deadline = time.monotonic() + timeout
        while True:
            try:
                # short read timeout: the reader thread polls so close() and errors are noticed fast
                ser = serial.serial_for_url(
                    port,
                    baudrate=baud,
                    timeout=0.05,
                    write_timeout=timeout,
                    exclusive=True if os.name == "posix" else None,
                )
                break
            except (serial.SerialException, OSError, ValueError) as e:
                if time.monotonic() >= deadline:
                    raise PortError("cannot open %s: %s" % (port, e)) from e
                time.sleep(0.1)  # a board that just reset re-enumerates its USB port after a moment
        b = cls(ser, port)
        if resync:
            try:
                b.resync()
            except BaseException:
                b.close()
                raise
        return b

    def resync(self):
        """Start a session on a clean line: send a lone ``\\n``.

        Noise on the line (bytes without a newline) leaves a partial line in the firmware's line reader;
        without this, our first command would be glued to it and refused (``ERR ? parse ...``), and
        its own reply would never come. The firmware ignores an empty line, and answers a completed
        garbage line with one ``ERR ? parse|unknown ...``, which :meth:`command` recognises as stray
        and drops (counted in ``stats["stray_replies"]``). At a MicroPython REPL the newline just
        prints another prompt. Never 0x03.
        """
        self.write_raw(b"\n")

    def close(self):
        """Stop the reader and close the port (idempotent)."""
        self._closing = True
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)
        try:
            self._ser.close()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the reader thread -----------------------------------------------------------------------
    def _reader(self):
        try:
            while not self._closing:
                n = self._ser.in_waiting if hasattr(self._ser, "in_waiting") else 0
                data = self._ser.read(min(max(n, 1), _READ_CHUNK))
                if data:
                    self._feed(data)
        except Exception as e:  # serial.SerialException, OSError (unplugged), TypeError on close
            if not self._closing:
                self._error = PortError("serial port %s failed: %s" % (self.port, e))
                self._error.__cause__ = e
                self._stream.put(("X", self._error))
                self._replies.put(("X", self._error))

    def _feed(self, data):
        self._last_rx = time.monotonic()
        buf = self._partial + data
        lines = buf.split(b"\n")
        self._partial = lines.pop()
        if len(self._partial) > 4096:  # a stream with no newlines (garbage): do not grow forever
            self._note_other(self._partial.decode("ascii", "replace"))
            self._partial = b""
        for raw in lines:
            self._line(raw.rstrip(b"\r").decode("ascii", "replace"))
        if self._partial:
            self._check_prompt(self._partial)

    def _check_prompt(self, partial):
        # the prompts ">>> " (friendly REPL) and ">" after "raw REPL; CTRL-B to exit" end no line
        if partial.endswith(b">>> ") or partial.endswith(b"... "):
            self._repl_seen = time.monotonic()
            self._raw_repl = False
        elif partial == b">" and self._raw_repl:
            self._repl_seen = time.monotonic()

    def _note_other(self, line):
        self.other_lines.append(line)
        bare = line
        while bare.startswith(">>> "):
            bare = bare[4:]  # a prompt that ended no line (e.g. after our resync newline), completed by what followed
        if bare.startswith("MPY: soft reboot"):
            self.boot_error = None
            self._repl_seen = 0.0  # the REPL is being left: main.py runs next (a crash shows the banner again)
            self._raw_repl = False
            return
        if _EXC_RE.match(line) and not _OWN_NAME_ERROR_RE.match(line):
            # the exception that ended main.py (not the NameError our own command typed at a REPL makes)
            self.boot_error = line
        if line.startswith("MicroPython v") or line.startswith('Type "help()"'):
            self._repl_seen = time.monotonic()
            self._raw_repl = False
        elif line.startswith("raw REPL; CTRL-B to exit"):
            self._repl_seen = time.monotonic()
            self._raw_repl = True
        elif line.startswith(">>> "):
            self._repl_seen = time.monotonic()

    def _line(self, line):
        if line.startswith("T,"):
            try:
                rec = teledecode.decode_telemetry(line)
            except ValueError:
                key = "crc_errors" if classify_bad_telemetry(line) == "crc" else "bad_lines"
                self.stats[key] += 1
                return
            self._count_seq(rec["seq"])
            self.stats["records"] += 1
            self._stream.put(("T", rec))
        elif line.startswith("OK ") or line.startswith("ERR "):
            self._repl_seen = 0.0  # the firmware is answering
            self._replies.put(("R", line))
        elif line.startswith("EV "):
            try:
                ev = json.loads(line[3:])
                if not isinstance(ev, dict):
                    raise ValueError("not an object")
            except ValueError:
                self.stats["bad_lines"] += 1
                return
            ev.setdefault("_host_time", time.time())
            if _is_boot_event(ev):
                self._repl_seen = 0.0
                if self._last_seq is not None:
                    self.stats["resets"] += 1
                self._last_seq = None  # seq restarts after a reset: not a gap
            self.events.append(ev)
            self._stream.put(("EV", ev))
        elif line:
            self._note_other(line)

    def _count_seq(self, seq):
        last = self._last_seq
        self._last_seq = seq
        if last is None:
            return
        missing = (seq - last - 1) % SEQ_MOD
        if missing > SEQ_MOD // 2:
            # seq ran backwards by more than a duplicate: the board restarted without a boot event
            # reaching us (e.g. its first lines were lost); a restart is not a gap of 16 million.
            self.stats["resets"] += 1
        else:
            self.stats["gaps"] += missing

    # -- state -----------------------------------------------------------------------------------
    @property
    def error(self):
        """The PortError that stopped the reader, or None."""
        return self._error

    def at_repl(self, within_s=30.0):
        """True if a MicroPython REPL prompt or banner was seen in the last ``within_s`` seconds and
        the firmware has not answered since: main.py is not running."""
        return bool(self._repl_seen) and time.monotonic() - self._repl_seen < within_s

    # -- writing ---------------------------------------------------------------------------------
    def write_raw(self, data):
        """Write bytes as they are (for REPL control keys). Raises PortError."""
        if self._error:
            raise self._error
        with self._wlock:
            try:
                self._ser.write(data)
                self._ser.flush()
            except (serial.SerialException, OSError) as e:
                raise PortError("serial port %s failed: %s" % (self.port, e)) from e

    def send(self, text):
        """Send one command line (no reply awaited). Raises ValueError for an illegal line."""
        check_command_text(text)
        self.write_raw(text.encode("ascii") + b"\n")

    def interrupt(self):
        """Deliberately send Ctrl-C (0x03): stops whatever program runs on the board."""
        self.write_raw(b"\r\x03")

    # -- commands --------------------------------------------------------------------------------
    def command(self, text, timeout=5.0):
        """Send ``text`` and return the JSON object of its ``OK <cmd> {...}`` reply as a dict.

        Telemetry and events that arrive meanwhile are kept (records queue, :attr:`events`).
        Raises BoardError for ``ERR``, NotRunning if the board shows a REPL prompt instead of
        answering, BoardTimeout if nothing answers within ``timeout`` seconds, PortError.
        """
        with self._cmd_lock:
            return self._command(text, timeout)

    def _command(self, text, timeout):
        name = text.split(" ", 1)[0]
        self._drain_replies()  # a late reply to an earlier, timed-out command is not ours
        self.send(text)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                if self.at_repl():
                    raise NotRunning(self._not_running_msg())
                raise BoardTimeout("no reply to %r within %.1f s from %s" % (text, timeout, self.port))
            try:
                kind, line = self._replies.get(timeout=min(left, 0.1))
            except queue.Empty:
                if self.at_repl() and time.monotonic() - self._repl_seen > 0.3:
                    # the REPL prompt came back instead of a reply: main.py is not running
                    raise NotRunning(self._not_running_msg())
                continue
            if kind == "X":
                self._replies.put((kind, line))  # keep the port error visible to later calls
                raise line
            result = self._parse_reply(line, name)
            if result is not None:
                return result

    def _not_running_msg(self):
        msg = _NOT_RUNNING_MSG % (self.port or "the board")
        if self.boot_error:
            msg += "; the board last printed: %s" % self.boot_error
        return msg

    def _drain_replies(self):
        while True:
            try:
                kind, item = self._replies.get_nowait()
            except queue.Empty:
                return
            if kind == "X":
                self._replies.put((kind, item))
                raise item

    def _parse_reply(self, line, name):
        """Return the reply dict if ``line`` answers command ``name``, raise BoardError for its ERR,
        None for a reply to something else."""
        if line.startswith("OK "):
            parts = line.split(" ", 2)
            if parts[1] != name:
                return None
            try:
                obj = json.loads(parts[2]) if len(parts) > 2 else {}
            except ValueError:
                self.stats["bad_lines"] += 1
                raise BoardError(name, "io", "unparseable reply: %r" % line[:100])
            return obj if isinstance(obj, dict) else {"value": obj}
        parts = line.split(" ", 3)
        if len(parts) < 3:
            self.stats["bad_lines"] += 1
            return None
        cmd = parts[1]
        if cmd != name and cmd != "?":
            return None
        msg = parts[3] if len(parts) > 3 else ""
        if cmd == "?" and _stray_error(parts[2], msg, name):
            # the board refused a line we never sent (noise completed by our resync newline, or by a
            # command of ours that followed garbage): not the answer to `name`
            self.stats["stray_replies"] += 1
            self._note_other(line)
            return None
        raise BoardError(name, parts[2], msg)

    def hello(self, timeout=5.0):
        """Ask ``hello``; return its dict (``proto``, ``fw``, ``board``, calibration validity).

        Raises ProtocolMismatch naming both versions when the board's protocol differs from
        ``softhand_shared.protocol.PROTOCOL_VERSION``, or when the board does not know ``hello``.
        """
        try:
            info = self.command("hello", timeout=timeout)
        except BoardError as e:
            if e.code == "io" and e.message.startswith("unparseable reply"):
                raise LineNoise(
                    "the board on %s answered 'hello' with a garbled line (%s): the serial line is "
                    "noisy or another program uses the port; try again" % (self.port, e.message)
                )
            if e.code != protocol.ERR_UNKNOWN:
                raise LineNoise(
                    "the board on %s refused 'hello' (%s: %s): it runs softhand firmware but got a "
                    "damaged line; the serial line is noisy or another program writes to the port"
                    % (self.port, e.code, e.message)
                )
            raise ProtocolMismatch(
                "the board on %s does not answer 'hello' like softhand firmware (%s: %s); host protocol is "
                "version %d: run `softhand deploy`" % (self.port, e.code, e.message, protocol.PROTOCOL_VERSION)
            )
        theirs = info.get("proto")
        if theirs != protocol.PROTOCOL_VERSION:
            raise ProtocolMismatch(
                "protocol mismatch: board on %s speaks protocol version %s (firmware %s), this host speaks "
                "version %d: update the host package or run `softhand deploy`"
                % (self.port, theirs, info.get("fw", "?"), protocol.PROTOCOL_VERSION)
            )
        self.info = info
        return info

    def ensure_running(self, timeout=15.0, soft_reset=True, force_reset=False):
        """Make sure main.py is running and answers ``hello``; return the hello dict.

        If the board sits at the friendly REPL, send Ctrl-D (soft reset, which runs main.py); from the
        raw REPL first leave it with Ctrl-B. ``force_reset``: soft-reset without asking first (after a
        deploy, when the board is known to be at the REPL). Never sends Ctrl-C. Raises NotRunning if it
        stays at the REPL (no working main.py: run ``softhand deploy``), BoardTimeout if nothing answers
        within ``timeout`` seconds.
        """
        first_deadline = time.monotonic() + timeout
        probed = False
        while not force_reset:
            try:
                return self.hello(timeout=max(0.2, min(2.0, first_deadline - time.monotonic())))
            except NotRunning:
                if not soft_reset:
                    raise
                break
            except BoardTimeout:
                if not soft_reset:
                    raise
                if not probed:
                    # maybe silent at a prompt printed before we opened the port, or in the raw REPL (which
                    # echoes nothing): Ctrl-B leaves the raw REPL and makes a friendly REPL print its banner
                    probed = True
                    self.write_raw(b"\r\x02")
                    time.sleep(0.5)
                    if self.at_repl():
                        break
                if time.monotonic() >= first_deadline:
                    raise
                # no REPL either: the firmware may be restarting (e.g. a watchdog reset); ask again
        if self._raw_repl:
            self.write_raw(b"\x02")  # Ctrl-B: leave the raw REPL for the friendly one
            time.sleep(0.2)
        # let the REPL finish answering what we sent (the resync newline, our hello): a prompt arriving
        # after the soft reset would read as "back at the REPL" (a slow VM took > 0.3 s for it)
        quiet_by = time.monotonic() + 3.0
        while time.monotonic() - self._last_rx < 0.4 and time.monotonic() < quiet_by:
            time.sleep(0.05)
        self._repl_seen = 0.0
        n_ev = len(self.events)
        self.write_raw(b"\x04")  # Ctrl-D at the friendly REPL: soft reset, runs main.py
        deadline = time.monotonic() + timeout
        # bytes sent while the board reboots are lost: wait for main.py's boot event (or a prompt again,
        # i.e. it crashed) before asking hello; a firmware without boot event is asked every 2 s
        next_hello = time.monotonic() + 3.0
        while time.monotonic() < deadline and not self.at_repl():
            if self._error is not None:
                raise self._error
            if any(_is_boot_event(e) for e in self.events[n_ev:]):
                break
            if time.monotonic() >= next_hello:
                try:
                    return self.hello(timeout=1.0)
                except NotRunning:
                    break
                except BoardTimeout:
                    next_hello = time.monotonic() + 2.0
            time.sleep(0.02)
        last = None
        while time.monotonic() < deadline:
            try:
                return self.hello(timeout=min(1.5, max(0.2, deadline - time.monotonic())))
            except NotRunning as e:  # main.py ended (crashed) after the reboot: the REPL is back
                last = e
                break
            except BoardTimeout as e:
                last = e
        if self.at_repl():
            why = (
                ("main.py stopped with: %s" % self.boot_error)
                if self.boot_error
                else "last output: %s" % " | ".join(list(self.other_lines)[-3:])
            )
            raise NotRunning(
                "the board on %s went back to the REPL after a soft reset: there is no working "
                "main.py on it (run `softhand deploy`); %s" % (self.port, why)
            )
        raise BoardTimeout("the board on %s did not answer 'hello' after a soft reset: %s" % (self.port, last))

    def status(self, timeout=5.0):
        return self.command("status", timeout=timeout)

    def telemetry(self, rate_hz, timeout=5.0):
        """Set the telemetry rate (0 = off, 1..1000 Hz). Returns the reply dict."""
        return self.command("tele %d" % int(rate_hz), timeout=timeout)

    # -- telemetry stream ------------------------------------------------------------------------
    def records(self, timeout=2.0, duration=None, events=False):
        """Iterate over decoded telemetry records (dicts from ``teledecode.decode_telemetry``) in
        arrival order, including those queued while commands ran.

        With ``events=True`` yields ``("T", record)`` and ``("EV", event)`` tuples instead.
        Stops after ``duration`` seconds if given. Raises BoardTimeout if nothing arrives for
        ``timeout`` seconds, PortError when the port fails (after yielding everything received).
        """
        end = None if duration is None else time.monotonic() + duration
        idle_since = time.monotonic()
        while True:
            now = time.monotonic()
            if end is not None and now >= end:
                return
            wait = timeout - (now - idle_since)
            if end is not None:
                wait = min(wait, end - now)
            if wait <= 0:
                raise BoardTimeout("no telemetry for %.1f s from %s" % (timeout, self.port))
            try:
                kind, item = self._stream.get(timeout=min(wait, 0.2))
            except queue.Empty:
                continue
            if kind == "X":
                self._stream.put((kind, item))
                raise item
            idle_since = time.monotonic()
            if events:
                yield kind, item
            elif kind == "T":
                yield item

    def drain(self):
        """Drop every queued record and event (their counts stay in :attr:`stats`)."""
        while True:
            try:
                kind, item = self._stream.get_nowait()
            except queue.Empty:
                return
            if kind == "X":
                self._stream.put((kind, item))
                return

    def reset_stats(self):
        """Zero :attr:`stats` and forget the last seq (start of a new recording)."""
        for k in self.stats:
            self.stats[k] = 0
        self._last_seq = None


_NOT_RUNNING_MSG = (
    "%s is at the MicroPython REPL prompt: the softhand firmware (main.py) is not running. "
    "Run `softhand deploy` to install it, or soft-reset the board (Ctrl-D at the REPL; "
    "the softhand commands do this with --soft-reset)"
)


_EXC_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*(Error|Exception|Interrupt|Exit)\b")
_OWN_NAME_ERROR_RE = re.compile(r"^NameError: name '(%s)' isn't defined" % "|".join(sorted(protocol.COMMANDS)))


def _stray_error(code, message, name):
    """True if ``ERR ? <code> <message>`` cannot be the answer to our command ``name``: a line that passed
    check_command_text never draws a parse error, and an unknown-command error names the command it got
    (as ``'<name>'``, at most 16 characters)."""
    if code == protocol.ERR_PARSE:
        return True
    if code == protocol.ERR_UNKNOWN:
        return ("%r" % name[:16]) not in message
    return False


def _is_boot_event(ev):
    kind = ev.get("ev", ev.get("event", ev.get("type")))
    return kind == "boot"


def default_port(args_port=None):
    """The port to use: ``--port`` if given, else $SOFTHAND_PORT, else None."""
    return args_port or os.environ.get("SOFTHAND_PORT") or None
