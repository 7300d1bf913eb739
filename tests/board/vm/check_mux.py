# SPDX-License-Identifier: MIT
"""mux.py: a CD74HC4067 in front of one ADC: select lines, settle time, only changed lines written."""

import fakehw
from softhand_fw.mux import Mux, MuxChannel

SEL = (2, 3, 4, 5)


class RoutedAdc:
    """Reads 1000 * the channel the select pins address now (so a wrong select shows as a wrong value)."""

    def __init__(self, m):
        self.m = m

    def read_u16(self):
        ch = 0
        for bit, pid in enumerate(SEL):
            ch |= self.m.pins[pid].v << bit
        return 1000 * ch


def _mux(settle_us=20):
    m = fakehw.Machine()
    clk = fakehw.Clock()
    mux = Mux(m, clk, RoutedAdc(m), SEL, settle_us)
    return m, clk, mux


def check_every_channel_is_routed():
    m, clk, mux = _mux()
    for ch in range(16):
        assert mux.read_u16(ch) == 1000 * ch, ch
    for ch in (15, 0, 9, 6):
        assert MuxChannel(mux, ch).read_u16() == 1000 * ch


def check_settles_only_after_a_channel_change():
    m, clk, mux = _mux(20)
    mux.read_u16(3)
    mux.read_u16(3)
    mux.read_u16(3)
    mux.read_u16(4)
    assert clk.sleeps == [20, 20]
    m, clk, mux = _mux(0)
    mux.read_u16(7)
    assert clk.sleeps == []


def check_only_changed_select_lines_are_written():
    m, clk, mux = _mux()
    before = [m.pins[p].writes for p in SEL]
    mux.read_u16(1)  # 0 -> 1: S0 only
    mux.read_u16(3)  # 1 -> 3: S1 only
    after = [m.pins[p].writes for p in SEL]
    assert [a - b for a, b in zip(after, before)] == [1, 1, 0, 0]


def check_select_lines_start_low():
    m, clk, mux = _mux()
    assert [m.pins[p].v for p in SEL] == [0, 0, 0, 0] and mux.cur == 0
