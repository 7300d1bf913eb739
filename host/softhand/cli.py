# SPDX-License-Identifier: MIT
"""The ``softhand`` command line.

Each command group lives in its own module and registers itself through ``add_parser(subparsers)``;
its handler gets the parsed ``args`` and returns the process exit code (0 ok, 1 failure, 2 usage,
3 board/protocol error). ``--json`` output goes to stdout, progress and messages to stderr.
"""

import argparse
import importlib
import sys

from softhand import __version__

# module name -> its add_parser(subparsers) registers one or more subcommands
COMMAND_MODULES = (
    "softhand.commands",  # deploy, status, grasp, release, clear, set, monitor, demo
    "softhand.calibrate_cli",  # calibrate bend|force|record|fit|predict|flash (library: softhand.calibrate)
    "softhand.sim_cli",  # sim, sim run (the simulator: softhand_sim)
    "softhand.convert",  # convert CSV -> MCAP (issue 17)
    "softhand.presets_cli",  # presets list|add|remove (issue 16)
    "softhand.learn",  # learn NAME (issue 16)
)


def build_parser():
    p = argparse.ArgumentParser(prog="softhand", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version="softhand " + __version__)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
            continue  # a command group not written yet
        mod.add_parser(sub)
    return p


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
