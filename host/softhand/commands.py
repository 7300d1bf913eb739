# SPDX-License-Identifier: MIT
"""User-facing board commands: deploy, status, grasp, release, clear, set, monitor, demo (the CLI layer).

Every command takes ``--port PORT`` (default: ``$SOFTHAND_PORT``) and ``--help``. Exit codes: 0 done,
1 refused or a failed outcome, 2 usage error (nothing was sent), 3 board or protocol error; what each
covers is in softhand.exitcodes.

After a refusal or an error a newcomer meets (no calibration, fault latched, board at the REPL...) the
command prints what to run next, from the one table in softhand.hints.

Forces are newtons on the command line and millinewtons on the wire; duty is shown in percent.
``--json`` output goes to stdout, messages and live views to stderr.

The library underneath (what the demo, the bench and the Python API call): softhand.status (status,
grasp outcome), softhand.monitor (telemetry streaming and recording), softhand.link, softhand.deploy.
"""

import contextlib
import json
import math
import sys
import time

from softhand import hints, link
from softhand.exitcodes import EXIT_BOARD, EXIT_FAILED, EXIT_OK, EXIT_USAGE
from softhand.monitor import recording_meta, run_monitor
from softhand.status import (
    _fault_info,
    _finger_statuses,
    calibration_info,
    fault_name,
    format_status,
    gather_status,
    state_name,
    status_hint_keys,
    wait_outcome,
)
from softhand_shared import protocol


class UsageError(Exception):
    """A bad value on the command line (exit 2)."""


def say(msg):
    print(msg, file=sys.stderr, flush=True)


# -- argument helpers ---------------------------------------------------------------------------------


def parse_forces_n(text):
    """``"0.5,0.5,1.0"`` (newtons) -> ``[500, 500, 1000]`` (mN, rounded). Raises UsageError."""
    parts = text.split(",")
    if len(parts) != 3:
        raise UsageError("--force needs three comma-separated forces in newtons, e.g. 0.5,0.5,1.0")
    out = []
    for p in parts:
        try:
            f = float(p)
        except ValueError:
            raise UsageError("--force: %r is not a number" % p)
        if not math.isfinite(f) or f < 0:
            raise UsageError("--force: %r must be a finite force >= 0 N" % p)
        if f > 100:
            raise UsageError("--force: %s N is beyond anything this hand can make" % p)
        out.append(int(round(f * 1000)))
    return out


def presets():
    p = getattr(protocol, "PRESETS", None)
    if isinstance(p, dict):
        return p
    if isinstance(p, (list, tuple)):
        d = {}
        for item in p:
            if isinstance(item, dict):
                d[item.get("name")] = item
            else:
                d[item[0]] = item[1] if len(item) == 2 else tuple(item[1:])
        return d
    return {}


def _open(args):
    port = link.default_port(getattr(args, "port", None))
    if not port:
        raise UsageError("no serial port: give --port PORT or set SOFTHAND_PORT")
    b = link.Board.open(port, timeout=getattr(args, "open_timeout", 3.0))
    try:
        if getattr(args, "soft_reset", False):
            b.ensure_running(timeout=args.timeout + 5)
        else:
            b.hello(timeout=args.timeout)
    except BaseException:
        b.close()
        raise
    return b


def _simulated(args):
    return hints.is_simulated(link.default_port(getattr(args, "port", None)))


def say_hint(args, key):
    """Print the hints table's next step for situation ``key`` (softhand.hints.HINTS) on stderr."""
    if key:
        say(hints.format_hint(key, _simulated(args), args.command))


def _hint_key(args, e):
    """The hints key for an exception a handler raised, or None."""
    if isinstance(e, link.BoardError):
        return hints.for_board_error(e)
    if isinstance(e, link.NotRunning):
        return "no_firmware" if getattr(args, "soft_reset", False) else "repl"
    if isinstance(e, link.ProtocolMismatch):
        return "mismatch"
    if isinstance(e, link.BoardTimeout):
        return "no_reply"
    if isinstance(e, link.PortError) and "exclusively lock" in str(e):
        return "port_busy"
    if isinstance(e, UsageError) and "no serial port" in str(e):
        return "no_port"
    return None


def _run(func):
    """Wrap a handler: map exceptions to exit codes and clear messages (and what to run next)."""

    def handler(args):
        try:
            return func(args)
        except UsageError as e:
            say("softhand %s: %s" % (args.command, e))
            say_hint(args, _hint_key(args, e))
            return EXIT_USAGE
        except link.CommandTextError as e:  # e.g. a non-ASCII key for `set`: nothing was sent
            say("softhand %s: %s" % (args.command, e))
            return EXIT_USAGE
        except link.BoardError as e:
            say("softhand %s: the board refused it: %s (%s)" % (args.command, e.message, e.code))
            say_hint(args, _hint_key(args, e))
            return EXIT_FAILED
        except link.ProtocolMismatch as e:
            say("softhand %s: %s" % (args.command, e))
            say_hint(args, _hint_key(args, e))
            return EXIT_BOARD
        except link.LinkError as e:
            say("softhand %s: %s" % (args.command, e))
            say_hint(args, _hint_key(args, e))
            return EXIT_BOARD
        except _deploy_error() as e:
            say("softhand %s: deploy failed: %s" % (args.command, e))
            return EXIT_BOARD

    handler.__name__ = func.__name__
    return handler


def _deploy_error():
    from softhand.deploy import DeployError

    return DeployError


def _common(p, timeout=5.0):
    p.add_argument("--port", help="serial port of the board (default: $SOFTHAND_PORT)")
    p.add_argument(
        "--timeout", type=float, default=timeout, help="seconds to wait for each reply (default %(default)s)"
    )
    p.add_argument(
        "--soft-reset",
        action="store_true",
        help="if the board sits at the MicroPython REPL, soft-reset it (Ctrl-D) so main.py runs",
    )


# -- status -------------------------------------------------------------------------------------------


@_run
def cmd_status(args):
    with _open(args) as b:
        s = gather_status(b, args.timeout)
    keys = status_hint_keys(s)
    if args.json:
        s["next"] = [c for k in keys for c in hints.commands(k, _simulated(args), args.command)]
        print(json.dumps(s, indent=1))
    else:
        print(format_status(s))
        for k in keys:
            print(hints.format_hint(k, _simulated(args), args.command))
    return EXIT_OK


# -- grasp / release ----------------------------------------------------------------------------------


def _stored_name(name):
    # a preset stored on the board (softhand presets) may have any valid name: the board says if it exists
    from softhand_shared import presetfile

    return presetfile.check(name, 1, 1, 2) is None


@_run
def cmd_grasp(args):
    if args.preset:
        known = presets()
        if known and args.preset not in known and not _stored_name(args.preset):
            raise UsageError("unknown preset %r: choose from %s" % (args.preset, ", ".join(sorted(known))))
        line = "grasp %s" % args.preset
        what = "preset %s" % args.preset
    else:
        mN = parse_forces_n(args.force)
        line = "grasp %d %d %d" % tuple(mN)
        what = "targets %s N" % "/".join("%g" % (m / 1000.0) for m in mN)
    with _open(args) as b:
        reply = b.command(line, timeout=args.timeout)
        if not args.wait:
            if args.json:
                print(json.dumps({"sent": line, "reply": reply}))
            else:
                say("grasping with %s" % what)
            return EXIT_OK
        say("grasping with %s; waiting up to %.0f s for the outcome" % (what, args.wait_timeout))
        outcome, st, secs = wait_outcome(b, args.wait_timeout)
    result = {
        "sent": line,
        "outcome": outcome,
        "seconds": round(secs, 2),
        "fingers": _finger_statuses(st),
        "fault": _fault_info(st),
    }
    if args.json:
        print(json.dumps(result))
    msg = {
        "holding": "holding the object after %.1f s" % secs,
        "no_object": "no object: the fingers closed fully without contact (%.1f s)" % secs,
        "lost": "contact lost (the object slipped or was taken away) after %.1f s" % secs,
        "fault": "fault: %s" % (result["fault"] or {}).get("name", "?"),
        "timeout": "no outcome within %.0f s (finger status: %s)" % (args.wait_timeout, result["fingers"]),
    }[outcome]
    say(msg)
    if outcome == "fault":
        say_hint(args, "fault")
    return EXIT_OK if outcome == "holding" else EXIT_FAILED


@_run
def cmd_release(args):
    with _open(args) as b:
        reply = b.command("release", timeout=args.timeout)
        if args.wait:
            t0 = time.monotonic()
            while time.monotonic() - t0 < args.wait_timeout:
                st = b.command("status", timeout=args.timeout)
                hs = state_name(st.get("state", st.get("hand_state")))
                if hs == "IDLE":
                    break
                if hs == "FAULT":  # vented, but a latched fault keeps the hand in FAULT
                    say("released (valves vented), but fault %s is latched" % fault_name(st.get("fault")))
                    say_hint(args, "fault")
                    return EXIT_FAILED
                time.sleep(0.1)
            else:
                say("released, but the hand is not IDLE after %.0f s" % args.wait_timeout)
                return EXIT_FAILED
    if args.json:
        print(json.dumps({"reply": reply}))
    else:
        say("released (valves venting)")
    return EXIT_OK


@_run
def cmd_clear(args):
    """Clear a latched fault (the firmware's ``clear``); CALIB stays until the board is calibrated."""
    with _open(args) as b:
        reply = b.command("clear", timeout=args.timeout)
        s = gather_status(b, args.timeout)
    was = reply.get("cleared")
    if args.json:
        print(json.dumps({"cleared": was, "fault": s["fault"], "calibration": s["calibration"]}))
    else:
        say("cleared fault %s" % was if was not in (None, "NONE") else "no fault was latched")
    if s["calibration"]["valid"] is False:
        say(
            "the board still has no valid calibration (%s): it shows fault CALIB until it has one"
            % (s["calibration"]["reason"] or "no calibration")
        )
        say_hint(args, "calib")
    return EXIT_OK


# -- set ----------------------------------------------------------------------------------------------


@_run
def cmd_set(args):
    with _open(args) as b:
        if args.list:
            params = b.command("params", timeout=args.timeout)
            if args.json:
                print(json.dumps(params, indent=1))
            else:
                items = params.get("params", params)
                for k in sorted(items):
                    v = items[k]
                    if isinstance(v, list) and len(v) == 3:  # [value, lo, hi]
                        print("%-16s %-8s (%s..%s)" % (k, v[0], v[1], v[2]))
                    elif isinstance(v, dict):
                        extra = "  (%s..%s)" % (v.get("min"), v.get("max")) if "min" in v else ""
                        print("%-24s %s%s" % (k, v.get("value"), extra))
                    else:
                        print("%-24s %s" % (k, v))
            return EXIT_OK
        if args.key is None or args.value is None:
            raise UsageError("give KEY VALUE, or --list to see the keys")
        try:
            val = int(args.value, 0)
        except ValueError:
            raise UsageError(
                "VALUE must be an integer in the key's unit (see `softhand set --list`), got %r" % args.value
            )
        reply = b.command("set %s %d" % (args.key, val), timeout=args.timeout)
    if args.json:
        print(json.dumps(reply))
    else:
        say("%s = %s" % (args.key, reply.get("value", reply.get(args.key, val))))
    return EXIT_OK


# -- monitor ------------------------------------------------------------------------------------------


def _live_view(args, b, start):
    """The redrawn-in-place view (softhand.liveview) when its stream is a terminal and not --plain, else
    None. ``start``: {"calibration", "fault"} as the board reported them when the monitor started."""
    stream = sys.stderr if args.json else sys.stdout
    if args.plain or not stream.isatty():
        return None
    from softhand import liveview

    info = b.info or {}
    f = start["fault"]
    model = liveview.MonitorModel(
        port=b.port,
        board=info.get("board"),
        firmware=info.get("fw"),
        asked_hz=args.rate,
        calib=start["calibration"],
        stats=b.stats,
        simulated=_simulated(args),
        fault_event={"code": f["name"], "finger": f.get("finger") or 0, "channel": f.get("channel")} if f else None,
    )
    return liveview.LiveView(model, file=stream)


@_run
def cmd_monitor(args):
    from softhand.recording import open_recorder

    if args.rate is not None and not 1 <= args.rate <= 1000:
        raise UsageError("--rate must be 1..1000 Hz")
    if args.duration is not None and args.duration <= 0:
        raise UsageError("--duration must be > 0 s")
    live = None
    if args.foxglove:  # issue 17: the optional extra softhand[live]
        from softhand import live as livemod

        if not 0 <= args.ws_port <= 65535:
            raise UsageError("--ws-port must be 0..65535 (0: any free port)")
        try:
            livemod.require()
        except livemod.LiveUnavailable as e:
            raise UsageError("--foxglove: %s" % e)
    rec = None
    with _open(args) as b:
        try:
            st = b.command("status", timeout=args.timeout)
        except link.BoardError:
            st = {}
        if args.record:
            try:
                rec = open_recorder(args.record, meta=recording_meta(b, st), board=b)  # CSV or .mcap
            except OSError as e:
                raise UsageError("cannot create %s: %s" % (args.record, e.strerror or e))
        if args.foxglove:
            try:
                live = livemod.LiveServer(board=b, port=args.ws_port)
            except Exception as e:  # the port is taken, ...
                if rec is not None:
                    rec.close(reason="live view failed")
                raise UsageError("--foxglove: cannot serve on port %d (%s): try another --ws-port" % (args.ws_port, e))
            say("live view (Foxglove WebSocket) on %s: open it in Foxglove or Lichtblick" % live.url)
        start = {"calibration": calibration_info(b, b.info or {}, st, args.timeout), "fault": _fault_info(st)}
        view = None if args.quiet else _live_view(args, b, start)
        show = (
            None
            if args.quiet or view
            else (lambda line: print(line, file=sys.stderr if args.json else sys.stdout, flush=True))
        )
        say(
            "monitoring %s at %d Hz%s; Ctrl-C to stop"
            % (b.port, args.rate, " for %g s" % args.duration if args.duration else "")
        )
        for key in status_hint_keys(start) if st else ():
            say_hint(args, key)
        reason, code = "error", EXIT_BOARD
        try:
            with view or contextlib.nullcontext():
                reason, code = run_monitor(
                    b,
                    args.duration,
                    args.rate,
                    livemod.Tee(rec, live) if live else rec,
                    show,
                    watch=view.feed if view else None,
                )
        finally:
            if live is not None:
                live.close()
            if rec is not None:
                rec.close(reason=reason, stats=b.stats)
        stats = dict(b.stats)
    out = {
        "reason": reason,
        "records": stats["records"],
        "gaps": stats["gaps"],
        "crc_errors": stats["crc_errors"],
        "bad_lines": stats["bad_lines"],
        "resets": stats["resets"],
    }
    if rec is not None:
        out.update(
            file=args.record, rows_in_file=rec.rows_on_disk, file_error=None if rec.failed is None else str(rec.failed)
        )
    if args.json:
        print(json.dumps(out))
    say(
        "%s: %d records, %d gaps, %d crc errors, %d bad lines, %d board resets%s"
        % (
            {"duration": "done", "ctrl-c": "stopped by Ctrl-C"}.get(reason, "stopped (%s)" % reason),
            stats["records"],
            stats["gaps"],
            stats["crc_errors"],
            stats["bad_lines"],
            stats["resets"],
            "; %s keeps %d records" % (args.record, rec.rows_on_disk) if rec is not None else "",
        )
    )
    return code


# -- deploy / demo ------------------------------------------------------------------------------------


@_run
def cmd_deploy(args):
    from softhand import deploy

    if getattr(args, "circuitpy", None):  # CircuitPython: copy onto the CIRCUITPY drive (issue 8)
        from softhand import circuitpy

        return circuitpy.cli_deploy(args)
    port = link.default_port(args.port)
    if not port:
        raise UsageError("no serial port: give --port PORT or set SOFTHAND_PORT")
    return deploy.run_cli(args, port)


def cmd_demo(args):
    from softhand import demo

    return demo.run_cli(args)


# -- registration -------------------------------------------------------------------------------------


def add_parser(sub):
    """Register deploy, status, grasp, release, clear, set, monitor, demo on the ``softhand`` CLI."""
    from softhand import deploy

    p = sub.add_parser(
        "deploy",
        help="put the firmware on the board (mpremote), verify, restart",
        description=deploy.__doc__.split("\n\n")[0],
    )
    p.add_argument("--port", help="serial port of the board (default: $SOFTHAND_PORT)")
    deploy.add_arguments(p)
    from softhand.circuitpy import CIRCUITPY_HELP

    p.add_argument("--circuitpy", metavar="PATH", help=CIRCUITPY_HELP)
    p.set_defaults(func=cmd_deploy)

    p = sub.add_parser("status", help="state, fault, calibration, versions, per-finger duty and force")
    _common(p)
    p.add_argument("--json", action="store_true", help="print the status object on stdout")
    p.set_defaults(func=cmd_status)

    p = sub.add_parser(
        "grasp",
        help="grasp with a preset or explicit target forces",
        epilog="exit 0: sent (with --wait: holding); 1: refused or not holding; 3: board error",
    )
    _common(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--preset", help="preset name (%s)" % ", ".join(sorted(presets())) if presets() else "preset name")
    g.add_argument("--force", metavar="F1,F2,F3", help="target contact forces in newtons, e.g. 0.5,0.5,1.0")
    p.add_argument("--wait", action="store_true", help="block until holding, no object or fault")
    p.add_argument("--wait-timeout", type=float, default=20.0, help="seconds --wait waits (default %(default)s)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_grasp)

    p = sub.add_parser("clear", help="clear a latched fault (after fixing its cause)")
    _common(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_clear)

    p = sub.add_parser("release", help="release: vent every finger")
    _common(p)
    p.add_argument("--wait", action="store_true", help="block until the hand is IDLE")
    p.add_argument("--wait-timeout", type=float, default=10.0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_release)

    p = sub.add_parser(
        "set",
        help="set a parameter (gains, thresholds, limits); --list shows them",
        description="Set KEY to the integer VALUE in the firmware's units (e.g. kp 6554: "
        "duty_u16 per N = thesis Kp 10 %%/N; th1 400: contact threshold in mN). "
        "--list shows every key with its value and range.",
    )
    _common(p)
    p.add_argument("key", nargs="?", metavar="KEY")
    p.add_argument("value", nargs="?", metavar="VALUE")
    p.add_argument("--list", action="store_true", help="list the keys with their values")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_set)

    p = sub.add_parser(
        "monitor",
        help="live telemetry per finger, optionally recorded (CSV or MCAP) without loss",
        epilog="exit 0: duration reached or Ctrl-C; 1: recording stopped by a write error "
        "(disk full) or the board reset during it; 3: port failed or telemetry stopped",
    )
    _common(p)
    p.add_argument(
        "--record",
        metavar="FILE",
        help="record every telemetry record to FILE: MCAP with ROS 2 "
        "messages if it ends .mcap (Foxglove, Lichtblick, ros2 bag), else CSV",
    )
    p.add_argument(
        "--foxglove",
        action="store_true",
        help="serve the live channels over the Foxglove WebSocket "
        "protocol, grasp/release/target as services (needs: pip install 'softhand[live]')",
    )
    p.add_argument(
        "--ws-port",
        type=int,
        default=8765,
        metavar="N",
        help="WebSocket port for --foxglove (default %(default)s; --port is the serial port)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--rate", type=int, default=100, metavar="HZ", help="telemetry rate 1..1000 Hz (default 100)")
    p.add_argument("--quiet", action="store_true", help="no live view")
    p.add_argument(
        "--plain",
        action="store_true",
        help="one line per record (every 0.25 s) instead of the view redrawn in place; the default "
        "when the output is not a terminal",
    )
    p.add_argument("--json", action="store_true", help="print the final stats as JSON on stdout (live view on stderr)")
    p.set_defaults(func=cmd_monitor)

    from softhand import demo

    p = sub.add_parser("demo", help="the whole job on a virtual board: deploy, calibrate, grasp, lift, release")
    demo.add_arguments(p)
    p.set_defaults(func=cmd_demo)
