# SPDX-License-Identifier: MIT
"""Fake ``keypad``: Keys(pins, value_when_pressed=..., pull=...) with a debounced event queue.

CircuitPython scans in the background every ``interval`` seconds (default 0.02) and queues an Event on
each debounced change. Here a scan happens when the queue is asked (``events.get_into/get``/len) and at
least one interval of virtual time has passed since the last scan: the firmware polls every 5 ms, so
that is every 4th poll, as often as the real scanner.
"""

import _cpworld as W


class Event:
    def __init__(self, key_number=0, pressed=True, timestamp=None):
        self.key_number = key_number
        self.pressed = pressed
        self.released = not pressed
        self.timestamp = timestamp


class EventQueue:
    def __init__(self, keys, max_events=64):
        self.keys = keys
        self.q = []
        self.max = max_events
        self.overflowed = False

    def _put(self, n, pressed, t):
        if len(self.q) >= self.max:
            self.overflowed = True
            return
        self.q.append((n, pressed, t))

    def get_into(self, ev):
        self.keys._scan()
        if not self.q:
            return False
        n, pressed, t = self.q.pop(0)
        ev.key_number = n
        ev.pressed = pressed
        ev.released = not pressed
        ev.timestamp = t
        return True

    def get(self):
        ev = Event()
        return ev if self.get_into(ev) else None

    def clear(self):
        self.q = []

    def __len__(self):
        self.keys._scan()
        return len(self.q)

    def __bool__(self):
        return len(self) > 0


class Keys:
    def __init__(self, pins, *, value_when_pressed, pull=True, interval=0.02, max_events=64):
        m = W.machine
        self.pins = []
        for p in pins:
            p.claim(self)
            if pull and not value_when_pressed:
                self.pins.append(m.Pin(p.id, m.Pin.IN, m.Pin.PULL_UP))
            else:
                self.pins.append(m.Pin(p.id, m.Pin.IN))
        self.cp_pins = pins
        self.vwp = 1 if value_when_pressed else 0
        self.interval_ms = int(interval * 1000)
        self.state = [0] * len(pins)
        self.last_ms = W.now_ms()
        self.events = EventQueue(self, max_events)
        self.scans = 0

    def _scan(self):
        now = W.now_ms()
        if now - self.last_ms < self.interval_ms:
            return
        self.last_ms = now
        self.scans += 1
        for i in range(len(self.pins)):  # no enumerate(): it allocates, the real scanner is C
            down = 1 if self.pins[i].value() == self.vwp else 0
            if down != self.state[i]:
                self.state[i] = down
                self.events._put(i, bool(down), W.cp_ticks_ms())

    @property
    def key_count(self):
        return len(self.pins)

    def reset(self):
        self.state = [0] * len(self.pins)

    def deinit(self):
        for p in self.cp_pins:
            p.release()
