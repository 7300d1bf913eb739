# SPDX-License-Identifier: MIT
"""Fake ``time`` for the simulated board, backed by the virtual clock of simvm_world (DESIGN "Simulator").

Virtual time advances only inside sleep_* and by 1 us per ticks_* call (so busy-waits end); ticks wrap at
2**30 as on a 32-bit board. Shadows the builtin via MICROPYPATH (the real one stays reachable as ``utime``).
time()/time_ns()/localtime() count from a fixed virtual epoch (config "epoch_s", default 2026-01-01 UTC)
so runs are reproducible.
"""
import utime as _u

import simvm_world

_W = simvm_world.world()
_PERIOD = simvm_world.TICKS_PERIOD
_MASK = simvm_world.TICKS_MASK
_HALF = _PERIOD >> 1

ticks_us = _W.ticks_us        # bound methods: calling them allocates nothing
ticks_ms = _W.ticks_ms
sleep_us = _W.sleep_us


def ticks_cpu():
    return _W.ticks_us()


def ticks_diff(a, b):
    return ((a - b + _HALF) & _MASK) - _HALF


def ticks_add(a, d):
    return (a + d) & _MASK


def sleep_ms(n):
    _W.sleep_us(int(n) * 1000)


def sleep(s):
    _W.sleep_us(int(s * 1000000))


def time():
    return _W.epoch_s + _W.now // 1000000


def time_ns():
    return (_W.epoch_s * 1000000 + _W.now) * 1000


def localtime(secs=None):
    return _u.gmtime(time() if secs is None else secs)


def gmtime(secs=None):
    return _u.gmtime(time() if secs is None else secs)


def mktime(t):
    return _u.mktime(t)
