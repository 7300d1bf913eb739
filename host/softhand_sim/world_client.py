# SPDX-License-Identifier: MIT
"""Send events to a running virtual board's world (pty mode): one JSON line per event into its control FIFO.

``send_event(fifo_path, {"do": "press_button", "hold_s": 0.2})``. Events (DESIGN.md "Simulator"):
press_button (hold_s, bounce), lift (height_m, duration_s), rotate (deg, duration_s), fault (kind, finger |
channel, duration_s), stall (s), place (object) / remove, jig (finger, angle_deg | deg; release), load
(finger, force_n | mass_g), power_cut is scenario-only, host is scenario-only (a real host uses the pty).
The world reads the FIFO every 20 ms of virtual time while the firmware runs (sleeps); in the REPL it
reads it at the next sleep/ticks call.
"""

import errno
import json
import os
import time

EVENTS = ("press_button", "lift", "rotate", "fault", "stall", "place", "remove", "jig", "load", "log")


def send_event(fifo_path, event, timeout_s=2.0):
    """Write one event (dict with "do") to the world's control FIFO; raises TimeoutError if no VM has it
    open within timeout_s, ValueError for an unknown event."""
    if not isinstance(event, dict) or event.get("do") not in EVENTS:
        raise ValueError("not a world event: %r (known: %s)" % (event, ", ".join(EVENTS)))
    line = (json.dumps(event, separators=(",", ":")) + "\n").encode()
    if len(line) > 4096:
        raise ValueError("event too long for one atomic FIFO write")
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            fd = os.open(str(fifo_path), os.O_WRONLY | os.O_NONBLOCK)
            break
        except OSError as e:
            # ENXIO: no reader yet (VM restarting); retry until the deadline
            if e.errno != errno.ENXIO or time.monotonic() > deadline:
                if e.errno == errno.ENXIO:
                    raise TimeoutError("no virtual board is reading %s" % fifo_path)
                raise
            time.sleep(0.02)
    try:
        os.write(fd, line)  # <= PIPE_BUF: atomic, so the world always reads whole lines
    finally:
        os.close(fd)
