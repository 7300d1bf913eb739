# SPDX-License-Identifier: MIT
"""Named grasp presets stored on the board's flash (issue 16): ``/presets.txt``.

The text format and its checks are softhand_shared.presetfile's (versioned, CRC-32); the file is written
and recovered exactly like the calibration, by calstore.py's atomic store / boot-recovery rules (a power
cut at any point leaves the old or the new file, never a broken one), with presetfile.loads as validator.

``load(fs)`` -> (list of (name, f1, f2, f3), note) at boot (an invalid or missing file: [] and the reason);
``add(fs, stored, name, f1, f2, f3)`` / ``remove(fs, stored, name)`` -> (new list, None) or (None, reason):
the file is rewritten first, the list changes only when the write succeeded. Loaded by app.build at boot
and by commands.py for the ``presets`` command, dropped after (RAM). Not in the control step.
CircuitPython: not available (its calstore backend is the calibration's nvm copy); load gives [].
"""
import os

from softhand_shared import presetfile, protocol

from . import calstore
from .hal import circuitpython

PATH = "/presets.txt"


def path_for(calib_path):
    """The presets file sits next to the calibration (``/calib.json`` -> ``/presets.txt``)."""
    k = calib_path.rfind("/")
    return calib_path[:k + 1] + "presets.txt"


def _loads(data):
    return presetfile.loads(data, protocol.PRESET_NAMES)


def load(fs=os, path=PATH):
    if circuitpython():
        return [], "stored presets need MicroPython"
    lst, reason, _ = calstore.load(path, fs, _loads)
    if lst is None:
        return [], reason
    return lst, None


def _store(fs, lst, path):
    if circuitpython():
        return None, "stored presets need MicroPython"
    obj, reason = calstore.store(path, presetfile.dumps(lst), fs, None, _loads)
    return obj, reason


def add(fs, stored, name, f1, f2, f3, path=PATH):
    why = presetfile.check(name, f1, f2, f3, protocol.PRESET_NAMES)
    if why:
        return None, why
    new = [p for p in stored if p[0] != name]
    if len(new) >= presetfile.MAX_PRESETS:
        return None, "%d presets stored already (remove one)" % presetfile.MAX_PRESETS
    new.append((name, f1, f2, f3))
    return _store(fs, new, path)


def remove(fs, stored, name, path=PATH):
    new = [p for p in stored if p[0] != name]
    if len(new) == len(stored):
        return None, "no stored preset %s" % name
    return _store(fs, new, path)


def run(cmds, args):
    """The ``presets`` command (commands.py loads this module for it): ``presets [list]`` |
    ``presets add <name> <f1> <f2> <f3>`` | ``presets rm <name>`` -> the reply's JSON object, or raises
    protocol.ProtocolError. add/rm only while the hand is idle; the list changes only when the file write succeeded."""
    P = protocol
    ctl = cmds.ctl
    h = ctl.hand
    sub = args[0] if args else "list"
    if sub == "add" or sub == "rm":
        if len(args) != (5 if sub == "add" else 2):
            raise P.ProtocolError(P.ERR_ARITY, "presets add <name> <f1_mN> <f2_mN> <f3_mN> | presets rm <name>")
        if not h.idle():
            raise P.ProtocolError(P.ERR_STATE, "hand is %s; release first" % P.STATE_NAMES[h.state])
        path = path_for(ctl.calib_path)
        if sub == "add":
            t = [P.parse_int(args[2 + i], 0, 100000, "f%d_mN" % (i + 1)) for i in range(3)]
            new, why = add(ctl.fs, h.stored, args[1], t[0], t[1], t[2], path)
        else:
            new, why = remove(ctl.fs, h.stored, args[1], path)
        if new is None:
            io = "write" in why or "differs" in why
            raise P.ProtocolError(P.ERR_IO if io else P.ERR_RANGE, why)
        act = h.active_preset()
        h.stored = new
        if act >= h.npresets():
            h.preset_idx = P.PRESET_AUTO     # the active stored preset was removed
    elif sub != "list" or len(args) > 1:
        raise P.ProtocolError(P.ERR_RANGE, "presets [list] | presets add <name> <f1> <f2> <f3> | presets rm <name>")
    nb = len(P.PRESET_NAMES)
    return {"presets": [{"name": h.preset_name(i), "index": i, "stored": i >= nb,
                         "targets": list(P.PRESETS[h.preset_name(i)] if i < nb else h.stored[i - nb][1:])}
                        for i in range(h.npresets())],
            "active": h.preset_name(h.active_preset())}
