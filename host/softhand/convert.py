# SPDX-License-Identifier: MIT
"""``softhand convert IN.csv OUT.mcap``: a CSV recording as MCAP with ROS 2 messages (softhand.mcaplog).

Every CSV row becomes a telemetry record on every channel (joint states, wrenches, pressures, valves,
state, raw telemetry), comment events and notes go to /softhand/events, the header to metadata.
``--truth truth.jsonl`` adds the simulator's truth log (``softhand demo`` writes one; scenarios with
``record_truth``) as /sim/truth/... channels, aligned on the host clock; ``--attach FILE`` attaches files
(e.g. the calibration JSON). Exit 0 done, 2 bad arguments or unreadable input.
"""

import json
import os
import sys

EXIT_OK, EXIT_USAGE = 0, 2


def add_parser(sub):
    p = sub.add_parser(
        "convert",
        help="convert a CSV recording to MCAP (ROS 2 messages, for Foxglove/ros2 bag)",
        description="Convert a CSV recording to MCAP with ROS 2 messages (see softhand.mcaplog).",
    )
    p.add_argument("src", metavar="IN.csv", help="a recording made by `softhand monitor --record X.csv`")
    p.add_argument("dst", metavar="OUT.mcap", help="the MCAP file to write (overwritten)")
    p.add_argument("--truth", metavar="TRUTH.jsonl", help="simulator truth log to add as /sim/truth/... channels")
    p.add_argument(
        "--truth-offset",
        type=float,
        metavar="S",
        help="host time - world time in s (default: aligned where a valve first opens)",
    )
    p.add_argument("--attach", action="append", default=[], metavar="FILE", help="attach FILE (repeatable)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(func=cmd_convert)


def cmd_convert(args):
    from softhand import mcaplog

    if not args.dst.lower().endswith(".mcap"):
        print("softhand convert: OUT must end in .mcap, got %r" % args.dst, file=sys.stderr)
        return EXIT_USAGE
    if os.path.abspath(args.src) == os.path.abspath(args.dst):
        print("softhand convert: IN and OUT are the same file", file=sys.stderr)
        return EXIT_USAGE
    atts = {}
    try:
        for path in args.attach:
            with open(path, "rb") as f:
                atts[os.path.basename(path)] = f.read()
        summary = mcaplog.convert_csv(
            args.src, args.dst, truth=args.truth, truth_offset=args.truth_offset, attachments=atts
        )
    except OSError as e:
        print("softhand convert: %s: %s" % (getattr(e, "filename", None) or args.src, e.strerror or e), file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, KeyError) as e:
        print("softhand convert: %s is not a softhand CSV recording (%s)" % (args.src, e), file=sys.stderr)
        return EXIT_USAGE
    if args.json:
        print(json.dumps(summary))
    print(
        "%s: %d records%s -> %s (%d bytes)"
        % (
            args.src,
            summary["records"],
            ", %d truth samples" % summary["truth_samples"] if summary["truth_samples"] else "",
            args.dst,
            summary["bytes"],
        ),
        file=sys.stderr,
    )
    return EXIT_OK
