# SPDX-License-Identifier: MIT
"""Fake CircuitPython ``time``: sleep(seconds), monotonic(), monotonic_ns() on the backend's virtual clock.

Deliberately no ticks_us/ticks_ms/sleep_us: CircuitPython's time has none, so firmware that used them
would fail here as on a real board.
"""

import _cpworld as W

_ns_base = 0
_last_us = None


def _now_ns():
    # the backend's ticks_us wraps at 2**30: unwrap it into a monotonic count
    global _ns_base, _last_us
    t = W.clock.ticks_us()
    if _last_us is not None and t < _last_us:
        _ns_base += 1 << 30
    _last_us = t
    return (_ns_base + t) * 1000


def sleep(seconds):
    if seconds < 0:
        raise ValueError("sleep length must be non-negative")
    W.sleep_us(int(seconds * 1000000 + 0.5))


def monotonic():
    return _now_ns() / 1e9


def monotonic_ns():
    return _now_ns()


def time():
    return 946684800 + _now_ns() // 1000000000
