# SPDX-License-Identifier: MIT
"""The simulated world's truth log and its clock against the board's (used by the demo and by MCAP).

Pure functions on files and lists; no simulator import, so recorders and the demo can both use them.
"""

import json


def load_truth(path):
    """The sim's truth log (JSON lines: t in s, force_n / angle_deg lists per finger, object state)."""
    out = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except ValueError:
                continue  # a line cut by the VM's exit
    return out


def clock_offset_ms(records, truth):
    """Board t_ms minus world t*1000, from the moment the valves open for the grasp: the first record
    (of ``records``, the grasp phase) with any duty > 0, and the world's LAST switch from every valve
    closed to one open (the sweep's activity comes earlier; after the release no valve opens again).
    None if either log never shows it. Accurate to one truth period."""
    t_rec = next((r["t_ms"] for r in records if any(fd["duty_u16"] > 0 for fd in r["fingers"])), None)
    t_tru = None
    prev_on = True
    for s in truth:
        on = any(d > 0 for d in s.get("duty_u16", (0, 0, 0)))
        if on and not prev_on:
            t_tru = s["t"] * 1000.0
        prev_on = on
    if t_rec is None or t_tru is None:
        return None
    return t_rec - t_tru
