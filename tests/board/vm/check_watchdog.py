# SPDX-License-Identifier: MIT
"""watchdog.py: machine.WDT fed from a Timer only while the main loop beats, or after a clean exit."""

import fakehw
from softhand_fw.watchdog import Watchdog


class M:
    """machine-like WDT(timeout=) and Timer(id, mode=, period=, callback=) whose callback the test fires."""

    def __init__(self):
        self.feeds = 0
        self.timeout = None
        self.timers = []
        m = self

        class WDT:
            def __init__(self, timeout=5000):
                m.timeout = timeout

            def feed(self):
                m.feeds += 1

        class Timer:
            PERIODIC = 1

            def __init__(self, tid=-1, mode=1, period=1000, callback=None):
                self.period = period
                self.cb = callback
                m.timers.append(self)

        self.WDT = WDT
        self.Timer = Timer


def _tick(m, clk, ms):
    clk.sleep_ms(ms)
    for t in m.timers:
        t.cb(t)


def check_start_needs_a_wdt_and_a_timer():
    assert Watchdog.start(object(), fakehw.Clock()) is None
    m = M()
    w = Watchdog.start(m, fakehw.Clock())
    assert w is not None and m.timeout == 2000 and m.timers[0].period == 200


def check_feeds_while_the_loop_beats_and_stops_when_it_stalls():
    m = M()
    clk = fakehw.Clock()
    w = Watchdog(m, clk)
    for _ in range(10):
        w.beat()
        _tick(m, clk, 200)
    assert m.feeds == 10
    for _ in range(10):  # no beat for 2 s: stalled
        _tick(m, clk, 200)
    n = m.feeds
    assert 10 < n < 10 + 5  # fed only while the last beat was < 1 s old
    for _ in range(5):
        _tick(m, clk, 200)
    assert m.feeds == n  # so the WDT resets the board


def check_clean_exit_keeps_feeding():
    m = M()
    clk = fakehw.Clock()
    w = Watchdog(m, clk)
    w.exited()
    n = m.feeds
    for _ in range(50):  # 10 s at the REPL with no main loop
        _tick(m, clk, 200)
    assert m.feeds == n + 50
