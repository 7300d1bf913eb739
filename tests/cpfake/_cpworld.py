# SPDX-License-Identifier: MIT
"""The hardware behind the fake CircuitPython modules in this folder (MicroPython VM only).

The fake ``board``/``microcontroller``/``analogio``/``pwmio``/``digitalio``/``keypad``/``supervisor``/
``storage``/``usb_cdc``/``watchdog``/``time`` modules do no physics of their own: they translate the
CircuitPython API into calls on a *backend* with MicroPython's ``machine`` API (Pin, ADC, PWM) and a
``time``-like clock (ticks_us, sleep_us). :func:`install` sets it:

- the simulator's World (host/softhand_sim/vm: its ``machine`` and ``time`` modules, the same simulated
  hand the ``machine`` backend runs against) via :func:`use_sim`, or
- any object pair with that API (tests/fwplant.py's FakeMachine + FakeClock).

Virtual time only moves when the firmware sleeps (time.sleep, microcontroller.delay_us), as on the
simulator's ``machine`` side. ``supervisor.ticks_ms()`` is the backend's millisecond clock plus
``TICKS_OFFSET_MS``, modulo 2**29 like CircuitPython's, started close to its wrap (as CircuitPython
itself does, to expose wrap bugs early) so a test of a few seconds crosses it.
"""

import sys

CP_TICKS_PERIOD = 1 << 29
TICKS_OFFSET_MS = CP_TICKS_PERIOD - 3000  # wraps 3 s after start

machine = None  # backend machine API (Pin, ADC, PWM)
clock = None  # backend clock (ticks_us, ticks_ms, sleep_us)
flash_dir = None  # host folder mounted as "/" (CIRCUITPY), or None: leave the VFS alone
readonly = True  # CIRCUITPY read-only to code, CircuitPython's default
NVM_SIZE = 4096  # RP2040 CircuitPython's nvm size
console = None  # the usb_cdc.console object (created lazily)
reset_reason = "POWER_ON"  # microcontroller.cpu.reset_reason's name
wdt_start = None  # callable(timeout_ms) -> object with feed(): the backend's hardware watchdog, if any
wdt_stop = None  # callable(): stop it (CircuitPython can; MicroPython's machine.WDT cannot)
log = []  # (t_ms, what, detail) of noteworthy fake-hardware events (watchdog feeds etc.)


def install(machine_obj, clock_obj, flash=None, ro=True):
    """Set the backend; with ``flash`` mount that host folder as "/" (read-only to code if ``ro``)."""
    global machine, clock, flash_dir, readonly
    machine = machine_obj
    clock = clock_obj
    flash_dir = flash
    if flash is not None:
        mount(flash, ro)
    else:
        readonly = ro


vfs = None  # the VFS object mounted as "/" (the simulator swaps it out and back in)
on_mount = None  # callable(vfs) told about every (re)mount (the simulator's World keeps it)


EROFS = 30


class Drive:
    """The CIRCUITPY drive: a host folder as "/", read-only to code when ``ro`` (OSError 30, EROFS, on
    any write, as CircuitPython raises). Paths go to an os.VfsPosix of the folder, with its rename
    fixed: VfsPosix joins both paths in one shared buffer, so with both absolute the old one is lost
    (ENOENT); the new one is passed relative to the root, with the process's cwd at the root."""

    def __init__(self, folder, ro):
        import os

        self._v = os.VfsPosix(folder)
        self.ro = ro
        self._cwd = "/"

    def _p(self, path):
        if path[:1] == "/":
            return path
        return (self._cwd.rstrip("/") + "/" + path) if path else self._cwd

    def _w(self):
        if self.ro:
            raise OSError(EROFS)

    def mount(self, readonly, mkfs):
        pass

    def umount(self):
        pass

    def open(self, path, mode):
        if "w" in mode or "a" in mode or "+" in mode or "x" in mode:
            self._w()
        return self._v.open(self._p(path), mode)

    def stat(self, path):
        return self._v.stat(self._p(path))

    def statvfs(self, path):
        return self._v.statvfs(self._p(path))

    def ilistdir(self, path):
        return self._v.ilistdir(self._p(path))

    def mkdir(self, path):
        self._w()
        self._v.mkdir(self._p(path))

    def rmdir(self, path):
        self._w()
        self._v.rmdir(self._p(path))

    def remove(self, path):
        self._w()
        self._v.remove(self._p(path))

    def rename(self, old, new):
        self._w()
        self._v.chdir("/")
        self._v.rename(self._p(old), self._p(new).lstrip("/"))

    def chdir(self, path):
        p = self._p(path)
        if not self._v.stat(p)[0] & 0x4000:
            raise OSError(20)  # ENOTDIR
        self._cwd = p

    def getcwd(self):
        return self._cwd


def mount(folder, ro):
    """(Re)mount ``folder`` as "/" (a :class:`Drive`), read-only to code if ``ro``."""
    global readonly, vfs
    import os

    try:
        os.umount("/")
    except OSError:
        pass
    vfs = Drive(folder, ro)
    os.mount(vfs, "/")
    os.chdir("/")
    readonly = ro
    if on_mount is not None:
        on_mount(vfs)


def use_sim(vm_dir):
    """Back the fake modules by the simulator's World: import its ``machine`` and ``time`` from
    ``vm_dir`` (host/softhand_sim/vm) under their own names, then forget them in sys.modules, so that
    the firmware's own ``import machine`` finds this folder's machine.py (which refuses, as on
    CircuitPython) and ``import time`` this folder's CircuitPython-flavoured time.py."""
    saved = sys.path[:]
    for name in ("machine", "time"):
        sys.modules.pop(name, None)
    sys.path[:0] = [vm_dir]
    try:
        import machine as sim_machine
        import time as sim_time
    finally:
        sys.path[:] = saved
        sys.modules.pop("machine", None)
        sys.modules.pop("time", None)
    return sim_machine, sim_time


def now_ms():
    return clock.ticks_ms()


def cp_ticks_ms():
    return (clock.ticks_ms() + TICKS_OFFSET_MS) % CP_TICKS_PERIOD


def sleep_us(n):
    if n > 0:
        clock.sleep_us(n)


def note(what, detail=None):
    log.append((clock.ticks_ms() if clock is not None else 0, what, detail))
    if len(log) > 200:
        del log[0]
