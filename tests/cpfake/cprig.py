# SPDX-License-Identifier: MIT
"""Boot the real firmware on its CircuitPython backend inside the MicroPython VM (test harness).

``boot(flash_dir, machine_obj, clock_obj)`` does what a CircuitPython board does at power-up, with the
hardware of ``machine_obj``/``clock_obj`` (tests/fwplant's FakeMachine + FakeClock, or the simulator's
World through :func:`_cpworld.use_sim`):

1. imports this folder's fake CircuitPython modules while the host filesystem is visible;
2. mounts ``flash_dir`` (a CIRCUITPY drive as ``softhand deploy --circuitpy`` lays it out: code.py,
   boot.py, lib/softhand_fw, lib/softhand_shared, calib.json) as "/", read-only to code, and this
   folder as "/_cp" (standing in for the modules CircuitPython has built in);
3. sets sys.path = ["/_cp", "/lib"] and forgets every softhand module imported before, so the firmware
   comes from the drive.

Afterwards ``import machine`` fails (this folder's machine.py refuses), so softhand_fw.hal.backend() picks
hal_circuitpy, as on a CircuitPython board. ``CPRig`` steps a controller built there at
200 Hz exactly like fwplant.Rig does on the ``machine`` backend, so one scenario runs on both.
"""

import sys

import _cpworld as W

FAKES = (
    "board",
    "microcontroller",
    "analogio",
    "pwmio",
    "digitalio",
    "keypad",
    "supervisor",
    "storage",
    "usb_cdc",
    "watchdog",
    "time",
)
CP_DIR = "/_cp"


def boot(flash_dir, machine_obj, clock_obj, cp_dir, readonly=True):
    """Install the backend, mount the drive, point sys.path at it (see the module docstring)."""
    import os

    for name in FAKES:
        __import__(name)
    W.install(machine_obj, clock_obj, flash=flash_dir, ro=readonly)
    os.mount(os.VfsPosix(cp_dir), CP_DIR)
    os.chdir("/")
    for k in list(sys.modules):
        if k.startswith("softhand"):
            del sys.modules[k]
    sys.path[:] = [CP_DIR, "/lib"]


class CPRig:
    """The controller on the CircuitPython backend, stepped like fwplant.Rig (same methods)."""

    def __init__(self, profile="pico", calib_path="/calib.json"):
        import microcontroller
        from softhand_fw import app, hal, profiles

        microcontroller.release_all()  # a new CPRig models a reload: pins free, nvm and drive kept
        assert hal.circuitpython(), "the CircuitPython backend was not selected"
        self.prof = profiles.PROFILES[profile]
        self.ctl = app.build(self.prof, calib_path=calib_path)
        self.clk = self.ctl.clock
        self.watch = None
        self.last_us = None
        self.dt_min = 1 << 30  # smallest and largest ticks_diff between two steps (us)
        self.dt_max = -(1 << 30)

    def cmd(self, text):
        return self.ctl.handle_line(text.encode()).decode()

    def step(self):
        self.clk.sleep_us(5000)
        now = self.clk.ticks_us()
        if self.last_us is not None:
            dt = self.clk.ticks_diff(now, self.last_us)
            self.dt_min = min(self.dt_min, dt)
            self.dt_max = max(self.dt_max, dt)
        self.last_us = now
        self.ctl.step(now)
        if self.watch is not None:
            self.watch(self)

    def run_ms(self, ms):
        for _ in range(ms // 5):
            self.step()

    def states(self):
        return [f.state for f in self.ctl.hand.fingers]

    def statuses(self):
        return [f.status for f in self.ctl.hand.fingers]
