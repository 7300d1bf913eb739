# SPDX-License-Identifier: MIT
"""hal_circuitpy.py: the CircuitPython backend's parts that need no board: ticks, sleeps, timers, serial."""

from softhand_fw import calstore_nvm, hal_circuitpy as H


class Sup:
    def __init__(self):
        self.ms = 0

    def ticks_ms(self):
        return self.ms


class T:
    def __init__(self, sup):
        self.sup = sup
        self.slept = []

    def sleep(self, s):
        self.slept.append(s)
        self.sup.ms += int(s * 1000 + 0.5)


class Micro:
    def __init__(self):
        self.us = 0

    def delay_us(self, n):
        self.us += n


MICRO = Micro()  # (a module global: MicroPython functions take no attributes)


def _clock():
    sup = Sup()
    MICRO.us = 0
    return H.Clock(T(sup), sup, MICRO), sup


def check_ticks_ms_unwraps_supervisor_to_2_30():
    c, sup = _clock()
    sup.ms = (1 << 29) - 3
    a = c.ticks_ms()
    sup.ms = 4  # supervisor.ticks_ms wrapped at 2**29
    b = c.ticks_ms()
    assert b == (1 << 29) + 4 and c.ticks_diff(b, a) == 7
    assert c.ticks_diff(c.ticks_add((1 << 30) - 2, 5), (1 << 30) - 2) == 5
    assert c.ticks_add((1 << 30) - 2, 5) == 3


def check_short_sleeps_busy_wait_long_ones_yield():
    c, sup = _clock()
    c.sleep_us(20)  # the mux's settle time: microcontroller.delay_us
    assert MICRO.us == 20 and c.t.slept == []
    c.sleep_ms(45)  # time.sleep in <= 20 ms chunks (USB keeps being serviced)
    assert c.t.slept == [0.02, 0.02, 0.005] and sup.ms == 45


def check_machine_stand_in_timer_is_polled_by_the_clock():
    c, sup = _clock()
    m = H.default_machine(c)
    assert isinstance(m, H.Machine)
    fired = []
    m.Timer(-1, mode=m.Timer.PERIODIC, period=200, callback=lambda t: fired.append(sup.ms))
    for _ in range(10):
        c.sleep_ms(100)
    assert len(fired) == 5
    try:
        m.Pin(3, 0)
    except ValueError:
        pass
    else:
        assert False, "input pin accepted"


class Port:
    def __init__(self):
        self.in_waiting = 0
        self.connected = True
        self.rx = b""
        self.tx = []
        self.timeout = None
        self.write_timeout = None

    def readinto(self, buf):
        n = min(len(buf), len(self.rx))
        buf[0:n] = self.rx[0:n]
        self.rx = self.rx[n:]
        self.in_waiting = len(self.rx)
        return n

    def write(self, b):
        self.tx.append(bytes(b))
        return len(b)


def check_serial_never_waits_and_drops_without_a_host():
    p = Port()
    s = H.Serial(p)
    assert p.timeout == 0
    buf = bytearray(8)
    assert s.read_into(buf) == 0
    p.rx = b"hello\n"
    p.in_waiting = 6
    assert s.read_into(buf) == 6 and bytes(buf[:6]) == b"hello\n"
    assert s.write(b"OK x\n", 5) and p.tx == [b"OK x\n"]
    assert s.write(b"abcdef", 3) and p.tx[-1] == b"abc"
    p.connected = False
    assert not s.write(b"z\n", 2) and s.dropped == 1 and not s.writable()


def check_store_is_the_nvm_one():
    assert H.calstore() is calstore_nvm
