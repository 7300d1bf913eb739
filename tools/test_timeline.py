#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Where a test run spent its wall time, from the timeline tests/conftest.py writes.

    SOFTHAND_TEST_TIMELINE=/tmp/tl.jsonl make test     # (remove the file first: rows are appended)
    python tools/test_timeline.py /tmp/tl.jsonl [--top 15] [--json]

Prints the span (first test start to last test end), per xdist worker the time spent in tests, its idle
time and when it finished (a worker that runs out of work early is the tail), the xdist groups and
ungrouped tests by total duration (a group runs on one worker: the longest bounds the wall time from
below), and the longest tests. Durations include fixture set-up and tear-down, as pytest --durations.
"""

import argparse
import json
import sys
from collections import defaultdict


def load(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def summarise(rows, top=15):
    t0 = min(r["start"] for r in rows)
    t1 = max(r["end"] for r in rows)
    workers = defaultdict(lambda: {"busy_s": 0.0, "tests": 0, "first_s": None, "last_s": 0.0})
    units = defaultdict(float)
    for r in rows:
        d = r["end"] - r["start"]
        w = workers[r["worker"]]
        w["busy_s"] += d
        w["tests"] += 1
        s = r["start"] - t0
        w["first_s"] = s if w["first_s"] is None else min(w["first_s"], s)
        w["last_s"] = max(w["last_s"], r["end"] - t0)
        units["group " + r["group"] if r.get("group") else r["id"]] += d
    span = t1 - t0
    for w in workers.values():
        w["idle_s"] = span - w["busy_s"]
    longest = sorted(rows, key=lambda r: r["start"] - r["end"])[:top]
    return {
        "span_s": span,
        "tests": len(rows),
        "test_s": sum(r["end"] - r["start"] for r in rows),
        "workers": dict(sorted(workers.items())),
        "units": sorted(units.items(), key=lambda kv: -kv[1])[:top],
        "longest": [(r["id"], r["end"] - r["start"], r["worker"], r["start"] - t0) for r in longest],
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("timeline")
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = load(a.timeline)
    if not rows:
        print("no tests in %s" % a.timeline, file=sys.stderr)
        return 1
    s = summarise(rows, a.top)
    if a.json:
        print(json.dumps(s, indent=1))
        return 0
    print("%d tests, span %.0f s, %.0f s in tests" % (s["tests"], s["span_s"], s["test_s"]))
    for name, w in s["workers"].items():
        print(
            "  %-5s %4d tests  busy %5.0f s  idle %4.0f s  first start %4.0f s  last end %5.0f s"
            % (name, w["tests"], w["busy_s"], w["idle_s"], w["first_s"], w["last_s"])
        )
    print("xdist groups / ungrouped tests by total time:")
    for name, d in s["units"]:
        print("  %6.1f s  %s" % (d, name))
    print("longest tests (duration, worker, start):")
    for nid, d, w, st in s["longest"]:
        print("  %6.1f s  %-4s at %4.0f s  %s" % (d, w, st, nid))
    return 0


if __name__ == "__main__":
    sys.exit(main())
