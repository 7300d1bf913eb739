# SPDX-License-Identifier: MIT
"""Watchdog (issue 5): machine.WDT fed from a machine.Timer callback, never from the main loop directly.

rp2 and esp32 watchdogs cannot be stopped once started, so a Ctrl-C into the REPL must not leave a WDT
that nobody feeds. The Timer callback (every WDT_FEED_MS) feeds the WDT only while

- the main loop's heartbeat (``beat()``, once per loop iteration) is younger than HEARTBEAT_MAX_MS, or
- the controller has exited cleanly with every valve vented (``exited()``, called from app.py's finally).

A loop stalled in Python code (callbacks still run) or in a blocking C call (they do not) stops the
feeding, and the board resets after WDT_TIMEOUT_MS; boot.py then starts with the valves vented. After a
clean exit (Ctrl-C from mpremote) the REPL stays usable indefinitely. Known limit: a soft reset into the
raw REPL (which skips main.py) leaves the running WDT unfed, so the board hard-resets WDT_TIMEOUT_MS later;
use safe boot (button held at power-up) for long mpremote sessions.

``Watchdog.start(machine, clock, timer_id)`` returns None when the port has no WDT/Timer (unix VM).
"""
from softhand_shared import const


# Constants of this stage only (named, with units; config.py holds the shared ones).
_WDT_TIMEOUT_MS = const(2000)  # rp2 allows up to 8388 ms; esp32 any
_WDT_FEED_MS = const(200)  # machine.Timer period that feeds while the loop is alive
_HEARTBEAT_MAX_MS = const(1000)  # a main loop silent this long is stalled: stop feeding -> reset


class Watchdog:
    def __init__(self, machine, clock, timeout_ms=_WDT_TIMEOUT_MS, feed_ms=_WDT_FEED_MS, timer_id=-1):
        self.clock = clock
        self.clean = 0
        self.feeds = 0
        self.beat_ms = clock.ticks_ms()
        self.wdt = machine.WDT(timeout=timeout_ms)   # hal_circuitpy's Machine has one too
        self.timer = machine.Timer(timer_id, mode=machine.Timer.PERIODIC, period=feed_ms, callback=self._cb)

    @staticmethod
    def start(machine, clock, timer_id=-1):
        if not hasattr(machine, "WDT") or not hasattr(machine, "Timer"):
            return None
        return Watchdog(machine, clock, timer_id=timer_id)

    def _cb(self, _t):
        if self.clean or self.clock.ticks_diff(self.clock.ticks_ms(), self.beat_ms) < _HEARTBEAT_MAX_MS:
            self.wdt.feed()
            self.feeds += 1

    def beat(self):
        self.beat_ms = self.clock.ticks_ms()

    def exited(self):
        """The controller stopped and vented: keep feeding from the timer from now on."""
        self.clean = 1
        self.wdt.feed()
