"""Calibration storage on the board's flash: load + validate at boot, atomic replace with recovery.

Files (``path`` is "/calib.json" on a board): ``path`` (the calibration in use), ``path + ".new"`` (a write
in progress), ``path + ".bak"`` (the previous good calibration, kept).

``store(path, text)`` writes a new calibration so that a power cut at ANY point leaves the old or the new
one, never a broken one:

1. refuse text that calib.loads() does not accept (the files are not touched);
2. write ``.new`` completely, close it, read it back and check it byte for byte;
3. remove the old ``.bak``, rename ``path`` -> ``.bak`` (the last good one survives);
4. rename ``.new`` -> ``path``.

No rename ever targets an existing file (FAT's rename is not atomic onto one; littlefs's is).

``load(path)`` at boot applies the recovery rule, then returns (obj, None, source) or (None, reason, ""):

- ``path`` valid: use it; a leftover ``.new`` is an unfinished write cut before step 3 -> removed (old kept).
- ``path`` missing or invalid and ``.new`` valid: the cut came between steps 3 and 4 (or the file was
  damaged later) -> finish the write (rename ``.new`` -> ``path``) and use it (new).
- else ``.bak`` valid: use the previous calibration (source "bak"; the bad file is left for inspection).
- else no calibration: the reason for ``path`` (missing, truncated, checksum, range...).

``fs`` is the ``os`` module (injectable for tests). Allocates freely; never runs in the control step.

RAM: softhand_shared.calib (schema, JSON, CRC-32; ~12 KB of code and objects on the VM) is needed only at
boot and at ``calib commit``, so it is imported on demand (``calib_module()``) and dropped again
(``unload()``) once the calibration's numbers are copied into the estimation models: the controller must
fit in a 128 KB heap.
"""
import os
import sys

from . import config


def calib_module():
    """softhand_shared.calib, imported on demand."""
    from softhand_shared import calib
    return calib


def unload():
    """Forget softhand_shared.calib so the garbage collector can free its code (re-imported when needed).

    MicroPython only: on CPython (host tests sharing one process) modules stay as they are."""
    if sys.implementation.name == "cpython":   # (CircuitPython needs the RAM as much: issue 8)
        return
    sys.modules.pop("softhand_shared.calib", None)
    try:
        import softhand_shared
        if hasattr(softhand_shared, "calib"):
            delattr(softhand_shared, "calib")
    except (ImportError, AttributeError, TypeError):
        pass


def _open(fs, p, mode):
    # tests inject a file system whose writes can be cut short (power-cut simulation): fs.open_file
    f = getattr(fs, "open_file", None)
    return f(p, mode) if f is not None else open(p, mode)


def _read(fs, p):
    # Read exactly the file's size (not a 4 KB buffer: one contiguous block that size can be hard to find in
    # a fragmented 128 KB heap); a file above the limit gets limit + 1 bytes, which calib.loads refuses.
    try:
        n = fs.stat(p)[6]
        with _open(fs, p, "rb") as f:
            return f.read(n if n <= config.CALIB_MAX_BYTES else config.CALIB_MAX_BYTES + 1)
    except OSError:
        return None


def _exists(fs, p):
    try:
        fs.stat(p)
        return True
    except OSError:
        return False


def _remove(fs, p):
    try:
        fs.remove(p)
    except OSError:
        pass


def _check(fs, p):
    data = _read(fs, p)
    if data is None:
        return None, "%s missing" % p
    obj, reason = calib_module().loads(data)
    if obj is None:
        return None, "%s: %s" % (p, reason)
    return obj, None


def load(path, fs=os):
    obj, reason = _check(fs, path)
    if obj is not None:
        if _exists(fs, path + ".new"):
            _remove(fs, path + ".new")
        return obj, None, "main"
    nobj, _ = _check(fs, path + ".new")
    if nobj is not None:
        try:
            if _exists(fs, path):
                _remove(fs, path)
            fs.rename(path + ".new", path)
            return nobj, None, "new"
        except OSError:
            return nobj, None, "new-unrenamed"
    bobj, _ = _check(fs, path + ".bak")
    if bobj is not None:
        return bobj, None, "bak"
    return None, reason, ""


def store(path, text, fs=os, obj=None):
    """Validate and atomically install calibration ``text`` (str or bytes). -> (obj, None) or (None, reason).

    ``obj``: the already validated object parsed from exactly this text (skips a second parse)."""
    if isinstance(text, str):
        text = text.encode()
    if obj is None:
        obj, reason = calib_module().loads(text)
        if obj is None:
            return None, reason
    tmp = path + ".new"
    try:
        with _open(fs, tmp, "wb") as f:
            f.write(text)
        back = _read(fs, tmp)
        same = back == text
        back = None
        if not same:
            _remove(fs, tmp)
            return None, "read-back of %s differs (flash full or failing?)" % tmp
        if _exists(fs, path):
            _remove(fs, path + ".bak")
            fs.rename(path, path + ".bak")
        fs.rename(tmp, path)
    except OSError as e:
        return None, "write failed: %s" % e
    return obj, None


# CircuitPython: the drive may be read-only to code; its backend layers an nvm copy over these file rules.
from .hal import CIRCUITPYTHON as _CP  # noqa: E402

if _CP:
    from .hal_circuitpy import calstore_backend
    load, store = calstore_backend(load, store)
