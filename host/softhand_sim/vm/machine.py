# SPDX-License-Identifier: MIT
"""Fake ``machine`` for the simulated board: exactly the subset the firmware HAL uses (DESIGN "HAL",
"MACHINE API SUBSET" in the simulator issue), backed by simvm_world. Shadows the unix port's builtin
``machine`` via MICROPYPATH (the builtin stays reachable as ``umachine``).

Pins are the board profile's (simvm_world emulates "pico" with its CD74HC4067 mux and "esp32s3" native).
Every method the control step calls (Pin.value, ADC.read_u16, PWM.duty_u16, WDT.feed) allocates nothing.
"""
import simvm_world

_W = simvm_world.world()

PWRON_RESET = simvm_world.PWRON_RESET
HARD_RESET = simvm_world.HARD_RESET
WDT_RESET = simvm_world.WDT_RESET
SOFT_RESET = simvm_world.SOFT_RESET


class Pin:
    IN = 0
    OUT = 1
    OPEN_DRAIN = 2
    PULL_UP = 1
    PULL_DOWN = 2

    def __init__(self, id, mode=-1, pull=-1, value=None):
        self.id = int(id)
        if not 0 <= self.id < 64:
            raise ValueError("invalid pin")
        self.mode = mode
        if value is not None:
            _W.pin_write(self.id, value)
        elif pull == Pin.PULL_UP and self.id != _W.btn_pin:
            _W.pins[self.id] = 1

    def value(self, v=None):
        if v is None:
            return _W.pin_read(self.id)
        _W.pin_write(self.id, v)

    def __call__(self, v=None):
        if v is None:
            return _W.pin_read(self.id)
        _W.pin_write(self.id, v)

    def on(self):
        _W.pin_write(self.id, 1)

    def off(self):
        _W.pin_write(self.id, 0)


def _pin_id(pin):
    return pin.id if isinstance(pin, Pin) else int(pin)


class ADC:
    ATTN_0DB = 0
    ATTN_2_5DB = 1
    ATTN_6DB = 2
    ATTN_11DB = 3
    _FS_MV = (950, 1250, 1750, 3100)   # ESP32 input range per attenuation

    def __init__(self, pin, atten=None):
        pid = _pin_id(pin)
        self.mux = pid == _W.mux_sig
        if not self.mux and pid not in _W.adc_pin_ch:
            raise ValueError("Pin(%d) doesn't have ADC capabilities" % pid)
        self.ch = 9 if self.mux else _W.adc_pin_ch[pid]
        # ESP32 without 11 dB attenuation saturates early (the plant's codes assume 11 dB)
        self.num = 1
        self.den = 1
        if _W.plant.adc == "esp32s3":
            a = ADC.ATTN_0DB if atten is None else atten
            self.num = ADC._FS_MV[3]
            self.den = ADC._FS_MV[a]

    def read_u16(self):
        w = _W
        if self.mux:
            # the CD74HC4067 channel the select pins address (a read right after switching still sees
            # the previous channel), inlined: this runs 9 times per control step
            p = w.pins
            sel = w.mux_sel
            ch = w.mux_map[p[sel[0]] | (p[sel[1]] << 1) | (p[sel[2]] << 2) | (p[sel[3]] << 3)]
            if ch != w.mux_last:
                w.mux_prev = w.mux_last
                w.mux_last = ch
            if w.now - w.mux_sw_us < 5:
                ch = w.mux_prev
        else:
            ch = self.ch
        v = w.adc_read(ch)
        if self.num != self.den:
            v = v * self.num // self.den
            if v > 65535:
                v = 65535
        return v


class PWM:
    def __init__(self, pin, freq=1000, duty_u16=None, duty_ns=None):
        self.id = _pin_id(pin)
        vp = _W.valve_pins
        self.finger = vp.index(self.id) if self.id in vp else -1
        self._freq = int(freq)
        self._duty = 0
        if duty_u16 is not None:
            self.duty_u16(duty_u16)

    def duty_u16(self, v=None):
        if v is None:
            return self._duty
        if v < 0:
            v = 0
        elif v > 65535:
            v = 65535
        self._duty = v
        if self.finger >= 0:
            _W.duty[self.finger] = v

    def freq(self, hz=None):
        if hz is None:
            return self._freq
        self._freq = int(hz)

    def deinit(self):
        self.duty_u16(0)


class WDT:
    def __init__(self, id=0, timeout=5000):
        _W.wdt_start(timeout)

    def feed(self):
        _W.wdt_last = _W.now


class Timer:
    ONE_SHOT = 0
    PERIODIC = 1

    def __init__(self, id=-1, mode=1, period=-1, callback=None, freq=None):
        self.id = id
        self.next_us = simvm_world.NEVER
        self.period_us = 0
        self.periodic = True
        self.callback = None
        if callback is not None or period != -1 or freq is not None:
            self.init(mode=mode, period=period, callback=callback, freq=freq)

    def init(self, mode=1, period=-1, callback=None, freq=None):
        if freq is not None:
            self.period_us = int(1000000 // freq)
        else:
            self.period_us = int(period) * 1000 if period > 0 else 1000000
        self.periodic = mode == Timer.PERIODIC
        self.callback = callback
        self.next_us = _W.now + self.period_us
        _W.add_timer(self)

    def deinit(self):
        self.next_us = simvm_world.NEVER
        _W.remove_timer(self)


def _resets(w=_W, hard=simvm_world.EXIT_HARD_RESET, soft=simvm_world.EXIT_SOFT_RESET):
    # closures over the world bound at import: a script that rebinds this module's globals (machine._W)
    # or deletes sys.modules entries still resets the board (issue 19)
    def reset():
        w.exit_vm(hard, "hard")

    def soft_reset():
        w.exit_vm(soft, "soft")
    return reset, soft_reset


reset, soft_reset = _resets()
del _resets


def unique_id():
    s = _W.plant_seed & 0xFFFFFFFF
    return bytes([0xE6, 0x61, 0x41, 0x04, (s >> 24) & 255, (s >> 16) & 255, (s >> 8) & 255, s & 255])


def freq():
    return 240000000 if _W.plant.adc == "esp32s3" else 125000000


def reset_cause():
    return _W.reset_cause
