# SPDX-License-Identifier: MIT
"""The controller: build it, step it, run it forever (main.py calls ``main()``).

Public API (the simulator, benchmarks and the host's tests use it):

- ``main(profile=None)``: build() then Controller.run(); never returns (except by an exception, e.g.
  KeyboardInterrupt from Ctrl-C, after every valve has been vented).
- ``build(profile=None, clock=None, calib_path="/calib.json", machine=None, fs=None)`` -> Controller.
  ``profile``: a profile name or dict (profiles.select()); ``clock``: a Clock of hal_api's contract
  (virtual time in tests); ``machine``: the machine module (default: the backend's default_machine()) or
  a test fake; ``fs``: the os module. Picks the HAL backend (hal.backend(): hal_machine or
  hal_circuitpy), loads the calibration through that backend's store, builds the hal.Board.
- ``Controller`` (softhand_fw.controller): ``.step(now_us)`` one allocation-free control step of the whole hand (read every sensor,
  estimate, detect, control, write every PWM, button + LED, fill ``.tele``); ``.hand`` (hand.Hand);
  ``.tele`` (array('i') of protocol.TELE_NFIELDS, the current record); ``.handle_line(bytes)`` -> reply
  bytes; ``.vent_all()``; ``.run()`` the main loop; ``.set_tele(hz)``; figures ``.steps``, ``.overruns``,
  ``.max_step_us``.

Main loop (``run``): a fixed CONTROL_PERIOD_US period on time.ticks_us/ticks_diff; when a step is due:
step -> telemetry (if asked) -> queued events -> serial input -> commands; otherwise sleep_us until the
next step (never a busy wait: the simulator's virtual time only advances in sleep). A step that starts
more than one period late counts an overrun and the schedule restarts from now (no burst of catch-up
steps). Telemetry is OFF at boot, so the REPL stays readable for a person at mpremote; a host asks with
``tele <hz>`` (100 Hz is the usual rate). A host that goes away changes nothing: no host timeout, the hand
keeps holding; output that the serial link cannot take is dropped (hal.Serial), never waited for.
On ANY exit from the loop (KeyboardInterrupt included, which is never caught) the ``finally`` vents every
valve, tells the watchdog the exit was clean, and the exception propagates to the REPL.
"""
import sys

from . import forget as _forget


# What stays loaded after main() returns to the REPL: the watchdog's timer and the HAL still run.
_KEEP = ("softhand_fw.watchdog", "softhand_fw.hal", "softhand_fw.hal_machine", "softhand_fw.hal_circuitpy",
         "softhand_fw.config")


def _profile(profile):
    if profile is None or isinstance(profile, str):
        from . import profiles
        prof = profiles.select(profile)
        _forget("softhand_fw.profiles")
        return prof
    return profile


def build(profile=None, clock=None, calib_path="/calib.json", machine=None, fs=None):
    """A Controller for ``profile`` (name, dict or None = profiles.select()), not yet running.

    Order matters for RAM: the calibration is loaded and validated first, with only the schema code in the
    heap; that code is dropped again before the controller's modules are imported.
    """
    import gc
    prof = _profile(profile)
    if fs is None:
        import os as fs
    from . import hal
    be = hal.backend()    # the port's HAL backend (hal_api.py), chosen here and only here
    cs = be.calstore()    # calstore, or calstore_nvm on CircuitPython
    loaded = cs.load(calib_path, fs)
    cs.unload()
    cs = None
    _forget("softhand_fw.calstore_nvm")
    from . import presets       # presets stored on flash (issue 16), same atomic-file rules
    stored = presets.load(fs, presets.path_for(calib_path))[0]
    presets = None
    _forget("softhand_fw.presets")
    _forget("softhand_shared.presetfile")
    _forget("softhand_fw.calstore")
    gc.collect()
    board = hal.Board(prof, be, machine, clock)
    from .controller import Controller
    ctl = Controller(board, calib_path, fs, loaded)
    ctl.hand.stored = stored
    return ctl


def main(profile=None):
    """What main.py calls: build and run forever (exceptions, Ctrl-C included, propagate after venting)."""
    ctl = build(profile)
    try:
        ctl.run()
    finally:
        # Back to the REPL (Ctrl-C, or an error): the valves are vented (run's finally). Let go of the
        # controller and its modules so mpremote has the heap (the watchdog's timer keeps what it needs).
        ctl = None
        if sys.implementation.name == "micropython":
            for name in list(sys.modules):
                if name.startswith("softhand_fw.") and name not in _KEEP:
                    _forget(name)
            import gc
            gc.collect()
