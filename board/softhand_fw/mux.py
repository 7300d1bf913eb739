# SPDX-License-Identifier: MIT
"""CD74HC4067 16-way analog multiplexer in front of one ADC pin (the Pico has only 3 ADC inputs).

``Mux(machine, clock, adc, sel_pins, settle_us)``: ``adc`` is the backend's AnalogIn on the SIG pin (hal.Board
builds it: this module never picks a HAL backend); S0..S3 on ``sel_pins`` (S0 = least significant bit), outputs
made with ``machine.Pin``. read_u16(ch) selects channel ch (0..15), waits ``settle_us`` for the node to settle (the divider's
source impedance of ~20-50 kOhm charges the mux's and ADC's input capacitance, ~1 us time constant; 20 us
is ample) and reads. Only select lines that change are written. ``MuxChannel(mux, ch)`` is one channel
with the same read_u16() as hal.AnalogIn. Allocation-free.
"""


class Mux:
    def __init__(self, machine, clock, adc, sel_pins, settle_us=20):
        self.adc = adc
        self.s0 = machine.Pin(sel_pins[0], machine.Pin.OUT, value=0)
        self.s1 = machine.Pin(sel_pins[1], machine.Pin.OUT, value=0)
        self.s2 = machine.Pin(sel_pins[2], machine.Pin.OUT, value=0)
        self.s3 = machine.Pin(sel_pins[3], machine.Pin.OUT, value=0)
        self.clock = clock
        self.settle_us = settle_us
        self.cur = 0

    def select(self, ch):
        diff = ch ^ self.cur
        if diff & 1:
            self.s0.value(ch & 1)
        if diff & 2:
            self.s1.value((ch >> 1) & 1)
        if diff & 4:
            self.s2.value((ch >> 2) & 1)
        if diff & 8:
            self.s3.value((ch >> 3) & 1)
        self.cur = ch

    def read_u16(self, ch):
        if ch != self.cur:
            self.select(ch)
            if self.settle_us:
                self.clock.sleep_us(self.settle_us)
        return self.adc.read_u16()


class MuxChannel:
    def __init__(self, mux, ch):
        self.mux = mux
        self.ch = ch

    def read_u16(self):
        return self.mux.read_u16(self.ch)
