# SPDX-License-Identifier: MIT
"""hal_machine.py: the MicroPython backend on machine.Pin/ADC/PWM (a fake machine) and time."""

import fakehw
from softhand_fw import calstore, hal_machine as H


class PWM:
    def __init__(self, pin, freq=60, duty_u16=0):
        self.freq = freq
        self.writes = []

    def duty_u16(self, v):
        self.writes.append(v)


class ADC:
    ATTN_11DB = 3

    def __init__(self, pin, atten=None):
        self.pin = pin
        self.atten = atten

    def read_u16(self):
        return 1234


class M(fakehw.Machine):
    def __init__(self):
        fakehw.Machine.__init__(self)
        self.PWM = PWM
        self.ADC = ADC


def check_valve_starts_vented_and_writes_only_on_change():
    v = H.Valve(M(), 10, 60)
    assert v.pwm.freq == 60 and v.last_u16 == 0 and v.pwm.writes == [0]
    v.duty_u16(30000)
    v.duty_u16(30000)
    v.duty_u16(0)
    assert v.pwm.writes == [0, 30000, 0] and v.last_u16 == 0


def check_analog_in_and_esp32_attenuation():
    m = M()
    assert H.AnalogIn(m, 26).read_u16() == 1234
    assert H.AnalogIn(m, 26).adc.atten is None
    assert H.AnalogIn(m, 4, True).adc.atten == ADC.ATTN_11DB


def check_button_is_active_low_and_led_writes_on_change():
    m = M()
    b = H.Button(m, 15)
    m.pins[15].v = 1  # pull-up: released
    assert b.pressed() == 0
    m.pins[15].v = 0
    assert b.pressed() == 1
    led = H.Led(m, 25)
    n = m.pins[25].writes
    led.set(1)
    led.set(1)
    led.set(0)
    assert m.pins[25].writes - n == 2 and m.pins[25].v == 0


def check_clock_binds_the_time_functions():
    t = fakehw.Clock()
    c = H.Clock(t)
    c.sleep_us(250)
    assert c.ticks_us() == 250 and c.ticks_diff(c.ticks_add(10, 5), 10) == 5


def check_default_machine_and_store():
    assert H.calstore() is calstore
    try:
        import machine
    except ImportError:
        return
    assert H.default_machine(None) is machine
