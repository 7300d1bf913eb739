# SPDX-License-Identifier: MIT
"""Streaming a board's telemetry: ``run_monitor`` (what ``softhand monitor`` and ``Hand.record`` run),
``recording_meta`` (the header of a recording), ``format_record`` (one readable line per record).

run_monitor records every record (CSV or MCAP recorder, softhand.recording) without loss until a duration,
Ctrl-C, a port or disk error; it returns (reason, exit code as softhand.exitcodes).
"""

import time

from softhand import link
from softhand.exitcodes import EXIT_BOARD, EXIT_FAILED, EXIT_OK
from softhand.records import finger_list as _finger_list
from softhand.status import calibration_info, fault_name, state_name, status_name


def format_record(rec):
    """One readable line for a telemetry record (angles in degrees, forces in N, duty in %)."""
    parts = ["#%-7d %-8s" % (rec["seq"], state_name(rec["hand_state"]))]
    if rec.get("fault_code"):
        parts.append("FAULT %s f%s" % (fault_name(rec["fault_code"]), rec.get("fault_finger")))
    for i, fd in enumerate(_finger_list(rec), 1):
        parts.append(
            "| f%d %6.1fdeg Fm%5.2f Fi%5.2f Fc%5.2f duty%5.1f%% %s/%s"
            % (
                i,
                fd["angle_cdeg"] / 100.0,
                fd["fm_mN"] / 1000.0,
                fd["fi_mN"] / 1000.0,
                fd["fc_mN"] / 1000.0,
                fd["duty_u16"] * 100.0 / 65535,
                state_name(fd["state"]),
                status_name(fd["status"]),
            )
        )
    return " ".join(parts)


def run_monitor(
    b, duration=None, rate_hz=100, recorder=None, show=None, show_every_s=0.25, idle_timeout=3.0, watch=None
):
    """Stream telemetry from ``b`` until ``duration`` s (None: until Ctrl-C), recording every record.

    ``show(text)`` gets a readable line at most every ``show_every_s``; ``watch(kind, item)`` gets every
    record ("T") and event ("EV") as it arrives (the live view). Returns (reason, exit code):
    reasons "duration", "ctrl-c", "port: ...", "disk: ...", "no telemetry: ...". A board reset (boot
    event or seq restart) is noted in the recording and telemetry re-enabled; it makes the exit code 1.
    """
    from softhand.recorder import RecorderError

    b.drain()
    b.reset_stats()
    b.telemetry(rate_hz)
    last_show = 0.0
    resets_seen = 0
    retried = False
    reason, code = "duration", EXIT_OK
    t_end = None if duration is None else time.monotonic() + duration
    try:
        while True:
            left = None if t_end is None else t_end - time.monotonic()
            if left is not None and left <= 0:
                break
            try:
                for kind, item in b.records(timeout=idle_timeout, duration=left, events=True):
                    retried = False
                    if watch:
                        watch(kind, item)
                    if kind == "EV":
                        if recorder:
                            recorder.event(item)
                        if link._is_boot_event(item):
                            if recorder:
                                recorder.note("board reset (boot event) after %d records" % b.stats["records"])
                            # a restarted board has telemetry off again
                            b.telemetry(rate_hz)
                        continue
                    if b.stats["resets"] != resets_seen:
                        resets_seen = b.stats["resets"]
                        if recorder:
                            recorder.note("board reset: seq restarted at %d" % item["seq"])
                    if recorder:
                        recorder.write(item)
                    now = time.monotonic()
                    if show and now - last_show >= show_every_s:
                        last_show = now
                        show(format_record(item))
                break  # duration reached
            except link.NotRunning:
                raise
            except link.BoardTimeout as e:
                if retried:
                    reason, code = "no telemetry: %s" % e, EXIT_BOARD
                    break
                # maybe the board restarted and its boot event was lost: ask again once
                retried = True
                try:
                    b.telemetry(rate_hz, timeout=3.0)
                except link.LinkError:
                    pass
    except KeyboardInterrupt:
        reason, code = "ctrl-c", EXIT_OK
    except link.PortError as e:
        reason, code = "port: %s" % e, EXIT_BOARD
    except RecorderError as e:
        reason, code = "disk: %s" % e, EXIT_FAILED
    if b.error is None:
        try:
            b.telemetry(0, timeout=2.0)
        except (link.LinkError, ValueError):
            pass
    # records already received (queued in the link) belong in the recording too: drain them, for at most
    # 1 s: if `tele 0` went unanswered (a loaded machine) the board streams on and the drain would never end
    try:
        for kind, item in b.records(timeout=0.2, duration=1.0, events=True):
            if recorder and recorder.failed is None:
                if kind == "EV":
                    recorder.event(item)
                else:
                    recorder.write(item)
    except (link.LinkError, RecorderError):
        pass
    if b.stats["resets"] and code == EXIT_OK:
        code = EXIT_FAILED
    return reason, code


def recording_meta(b, st=None):
    hello = b.info or {}
    cal = calibration_info(b, hello, st or {})
    return {
        "board": hello.get("board", "unknown"),
        "firmware": hello.get("fw", "unknown"),
        "protocol": hello.get("proto", "unknown"),
        "calibration": cal["checksum"] if cal["valid"] else "none (%s)" % (cal["reason"] or "not valid"),
        "port": b.port,
    }
