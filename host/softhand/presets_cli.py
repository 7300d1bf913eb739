# SPDX-License-Identifier: MIT
"""``softhand presets``: list, add and remove the grasp presets stored on the board (issue 16).

``softhand presets [list]``, ``softhand presets add NAME --force F1,F2,F3`` (newtons), ``softhand presets
remove NAME``; ``--json`` prints the board's list. The board validates, writes ``/presets.txt`` atomically
(like the calibration) and refuses targets above the stored presets' crush guard
(softhand_shared.presetfile.MAX_TARGET_MN); the button's long press cycles through the built-in presets,
then the stored ones.
"""

import json

from softhand.commands import EXIT_OK, UsageError, _common, _open, _run, parse_forces_n, say
from softhand_shared import presetfile, protocol


def _print(lst):
    for p in lst["presets"]:
        t = "/".join("%g" % (v / 1000.0) for v in p["targets"])
        say(
            "%s %-16s %s N%s"
            % ("*" if p["name"] == lst.get("active") else " ", p["name"], t, "   (stored)" if p["stored"] else "")
        )


@_run
def cmd_presets(args):
    if args.action == "list":
        if args.name:
            raise UsageError("list takes no name")
        line = "presets"
    elif args.action == "add":
        if not args.name or not args.force:
            raise UsageError("add needs NAME and --force F1,F2,F3")
        mN = parse_forces_n(args.force)
        why = presetfile.check(args.name, mN[0], mN[1], mN[2], protocol.PRESET_NAMES)
        if why:
            raise UsageError(why)
        line = "presets add %s %d %d %d" % (args.name, mN[0], mN[1], mN[2])
    else:
        if not args.name:
            raise UsageError("remove needs NAME")
        line = "presets rm %s" % args.name
    with _open(args) as b:
        lst = b.command(line, timeout=args.timeout)
    if args.json:
        print(json.dumps(lst))
    else:
        _print(lst)
    return EXIT_OK


def add_parser(sub):
    p = sub.add_parser(
        "presets",
        help="list, add or remove the grasp presets stored on the board",
        epilog="exit 0: done; 1: refused by the board; 2: usage; 3: board error",
    )
    _common(p)
    p.add_argument("action", nargs="?", choices=("list", "add", "remove"), default="list")
    p.add_argument("name", nargs="?", metavar="NAME")
    p.add_argument("--force", metavar="F1,F2,F3", help="add: target contact forces in newtons")
    p.add_argument("--json", action="store_true", help="print the board's preset list on stdout")
    p.set_defaults(func=cmd_presets)
