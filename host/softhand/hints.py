# SPDX-License-Identifier: MIT
"""What to run next: the one table of hints every ``softhand`` command prints after a refusal (issue 20).

A newcomer meets a few situations again and again: the board has no (or an invalid) calibration, a fault
is latched, the hand is busy, the board sits at the MicroPython REPL, host and firmware speak different
protocol versions, no port was given. Each has one entry in :data:`HINTS`: why it happens, and the
commands that get past it, for a real board and for the simulated hand (``softhand sim``).

Which one a board is: ``hello`` cannot tell (the simulator runs the unchanged firmware with the ``pico``
profile, and reports ``"board": "pico"`` like a real Pico), so :func:`is_simulated` looks at the port:
``softhand sim`` serves a pseudo-terminal (``/dev/pts/N``, or a ``--link`` symlink to one), a USB board is a
``/dev/ttyACM*``, ``/dev/ttyUSB*`` or ``/dev/cu.*`` device.

Usage::

    print(hints.format_hint("calib", simulated=hints.is_simulated(port)))
    hints.for_board_error(err)        # -> "calib" / "fault" / "busy" / None for a link.BoardError
"""

import os

from softhand_shared import protocol

# Fault code name (protocol.FAULT_NAMES) -> what it means, in a few words (DESIGN.md "Reliability").
FAULT_MEANINGS = {
    "NONE": "no fault",
    "MAX_DUTY": "a valve duty above max_duty was about to be written",
    "INFLATION_TIME": "a valve stayed open too long in an open-loop inflation",
    "FORCE_CEILING": "contact force above the force ceiling",
    "PRESSURE": "chamber pressure above the limit",
    "ADC_RAIL": "a sensor input at an ADC rail: open or shorted wiring",
    "CALIB": "no valid calibration",
    "WATCHDOG": "the control loop stalled",
    "LEAK": "the force target was not reached with the valve open: leak, object gone or FSR low",
    "STUCK_VALVE": "a valve does not follow its command",
    "SENSOR_STUCK": "a sensor input did not move while the finger did",
    "NOISE": "a sensor input jumps back and forth: loose wire or interference",
    "OVERRUN": "control steps ran past their period",
}
assert set(FAULT_MEANINGS) == set(protocol.FAULT_NAMES)

_CAL_BOARD = (
    "softhand calibrate bend -o calib.json --flash",
    "softhand calibrate force --base calib.json -o calib.json --flash",
    "softhand calibrate record --finger all --cycles 3 -o sweep.csv",
    "softhand calibrate fit sweep.csv --sensors calib.json -o calib.json",
    "softhand calibrate flash calib.json",
)
# the simulated hand: the same steps, its jig and known loads moved through its control FIFO (--world)
_CAL_SIM = (
    "softhand demo                 # the whole job on its own simulated hand",
    "# or calibrate this one: start it as `softhand sim --control FIFO`, then",
) + tuple(
    c.replace("bend ", "bend --world FIFO ")
    .replace("force ", "force --world FIFO ")
    .replace("--cycles 3", "--cycles 2")
    for c in _CAL_BOARD
)

# key -> (situation, why, commands on a real board, commands on the simulated hand (None: the same)).
# In the commands, {cmd} is the softhand command that was refused (e.g. "status").
HINTS = {
    "calib": ("no or invalid calibration", "grasps need a valid calibration (thesis 4.3)", _CAL_BOARD, _CAL_SIM),
    "fault": (
        "a fault is latched",
        "the hand vented and stays in FAULT until cleared",
        ("softhand clear                # after fixing the cause",),
        None,
    ),
    "busy": (
        "the hand is grasping",
        "a new grasp needs the hand idle (or change the targets of this one)",
        ("softhand release --wait",),
        None,
    ),
    "repl": (
        "the board is at the MicroPython REPL",
        "main.py (the firmware) is not running: stopped by Ctrl-C or not installed",
        (
            "softhand {cmd} --soft-reset     # Ctrl-D at the REPL runs main.py",
            "softhand deploy               # if the board has no firmware yet",
        ),
        None,
    ),
    "no_firmware": (
        "no working firmware on the board",
        "a soft reset brought the REPL back: no main.py, or it crashes",
        ("softhand deploy",),
        None,
    ),
    "mismatch": (
        "host and firmware speak different protocols",
        "the firmware on the board is older or newer than this host package",
        ("softhand deploy               # the firmware of this host package",),
        None,
    ),
    "no_reply": (
        "the board does not answer",
        "wrong port, a board restarting, or no firmware running",
        ("softhand {cmd} --soft-reset", "softhand deploy               # if the board has no firmware yet"),
        None,
    ),
    "port_busy": (
        "the port is in use",
        "another program has the port open (a `softhand monitor`, mpremote)",
        ("# stop the other program (Ctrl-C in its terminal), then again:", "softhand {cmd}"),
        None,
    ),
    "no_port": (
        "no serial port",
        "every board command needs the board's port",
        (
            "softhand {cmd} --port /dev/ttyACM0   # the board's port (macOS: /dev/cu.usbmodem*)",
            "export SOFTHAND_PORT=/dev/ttyACM0    # then no --port is needed",
            "softhand sim                  # no board? a simulated hand: it prints its port",
        ),
        None,
    ),
}


def is_simulated(port):
    """True if ``port`` looks like ``softhand sim``'s pseudo-terminal (see the module doc)."""
    if not port:
        return False
    try:
        real = os.path.realpath(port)
    except (OSError, ValueError):
        return False
    return real.startswith("/dev/pts/")


def commands(key, simulated=False, cmd="status"):
    """The next commands (list of str) for situation ``key`` of :data:`HINTS`."""
    _, _, board, sim = HINTS[key]
    lines = sim if simulated and sim is not None else board
    return [line.replace("{cmd}", cmd or "status") for line in lines]


def format_hint(key, simulated=False, cmd="status"):
    """Several lines: ``next (simulated hand): <why>; run:`` then the commands, indented."""
    _, why, _, _ = HINTS[key]
    head = "next%s: %s; run:" % (" (simulated hand)" if simulated and HINTS[key][3] else "", why)
    return "\n".join([head] + ["  " + c for c in commands(key, simulated, cmd)])


def short_hint(key, simulated=False, cmd="status"):
    """One line for a live view's header: the first command (and, for a calibration, where the rest are)."""
    if key == "calib":
        if simulated:
            return "next: softhand demo to see it work, or calibrate this hand (the steps: softhand status)"
        return "next: softhand calibrate bend, force, record, fit, flash (the steps: softhand status)"
    first = [c for c in commands(key, simulated, cmd) if not c.startswith("#")]
    return "next: %s" % first[0].split("  #")[0].strip()


def for_board_error(err):
    """The HINTS key for a ``link.BoardError`` (an ``ERR`` reply), or None when none applies."""
    code, msg = getattr(err, "code", ""), getattr(err, "message", "") or ""
    if code == protocol.ERR_CALIB:
        return "calib"
    if code == protocol.ERR_STATE and "latched" in msg:
        return "fault"
    if code == protocol.ERR_STATE and "release first" in msg:
        return "busy"
    return None


def fault_text(name, finger=None, channel=None, calib_reason=None):
    """``"CALIB (no valid calibration: /calib.json missing)"``, ``"LEAK (...) on finger 2, force channel"``."""
    if name is None or name == "NONE":
        return "none"
    meaning = FAULT_MEANINGS.get(name, "fault code %s" % name)
    if name == "CALIB" and calib_reason:
        meaning += ": " + calib_reason
    where = ""
    if isinstance(finger, int) and finger >= 1:
        where = " on finger %d" % finger
    if channel and channel != "none":
        where += "%s %s channel" % ("," if where else " on the", channel)
    return "%s (%s)%s" % (name, meaning, where)


def markdown_table():
    """The README's hints table (generated from HINTS; tests/host/test_liveview.py checks the README has it)."""
    rows = ["| situation | why | next, on a board | next, on `softhand sim` |", "|---|---|---|---|"]
    for key, (situation, why, _, sim) in HINTS.items():

        def cell(simulated):
            return "<br>".join(
                "`%s`" % c.split("  #")[0].strip().replace("|", "\\|")
                for c in commands(key, simulated, "COMMAND")
                if not c.startswith("#")
            )

        rows.append("| %s | %s | %s | %s |" % (situation, why, cell(False), "same" if sim is None else cell(True)))
    return "\n".join(rows)


def led_table():
    """The README's LED table, drawn from board/softhand_fw/led.py's masks (20 slots of 100 ms)."""
    from softhand_fw import led
    from softhand_shared import protocol

    n = len(led.PAT_PRESET)
    pats = (
        (
            "idle, preset %s (%s)" % (" / ".join(str(i + 1) for i in range(n)), " / ".join(protocol.PRESET_NAMES[:n])),
            led.PAT_PRESET,
        ),
        ("idle, a preset stored on the board (`softhand presets`)", (led._PAT_STORED,)),
        ("approaching, sweep, manual", (led._PAT_MOVING,)),
        ("holding", (led._PAT_HOLDING,)),
        ("no object / object lost", (led._PAT_NO_OBJECT,)),
        ("fault latched, or no valid calibration: run `softhand status`, it says what next", (led._PAT_FAULT,)),
    )
    rows = ["| hand | LED over one 2 s frame (# = on, . = off, 100 ms each) |", "|---|---|"]
    for what, masks in pats:
        strips = ["`%s`" % "".join("#" if m >> k & 1 else "." for k in range(20)) for m in masks]
        rows.append("| %s | %s |" % (what, " / ".join(strips)))
    return "\n".join(rows)
