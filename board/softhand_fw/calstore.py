# SPDX-License-Identifier: MIT
"""Calibration storage on the board's flash: load + validate at boot, atomic replace with recovery.

Files (``path`` is "/calib.json" on a board): ``path`` (the calibration in use), ``path + ".new"`` (a write
in progress), ``path + ".good"`` (a byte copy of the last calibration that validated as ``path``: the last
good one), ``path + ".bak"`` (the calibration before the last ``store``).

``store(path, text)`` writes a new calibration so that a power cut at ANY point leaves the old or the new
one, never a broken one:

1. refuse text that calib.loads() does not accept (the files are not touched);
2. write ``.new`` completely, close it, read it back and check it byte for byte;
3. remove the old ``.bak``, rename ``path`` -> ``.bak`` (the previous one survives);
4. rename ``.new`` -> ``path`` (the commit point);
5. write ``.good`` = the new text. A cut here leaves a torn ``.good``, which validation refuses and the
   next boot rewrites from the valid ``path``.

No rename ever targets an existing file (FAT's rename is not atomic onto one; littlefs's is).

``load(path)`` at boot applies the recovery rule, then returns (obj, note, source) or (None, reason, ""):

- ``path`` valid: use it (source "main"); a leftover ``.new`` is an unfinished write cut before step 4
  -> removed (old kept). If ``.good`` is not byte-identical to ``path`` it is rewritten, so a valid file
  copied by hand becomes the last good one.
- ``path`` missing or invalid and ``.new`` valid: the cut came between steps 3 and 4 -> finish the write
  (rename ``.new`` -> ``path``, refresh ``.good``) and use it (source "new").
- else ``.good`` valid: ``path`` was replaced by a bad file (a hand copy with mpremote, a damaged flash):
  use the last good calibration (source "good"). The bad file is left for inspection.
- else ``.bak`` valid: the previous calibration (source "bak"; only if ``.good`` is gone too).
- else no calibration: the reason for ``path`` (missing, truncated, checksum, range...).

``note`` is None for "main"/"new"; for a fallback it names ``path``'s problem and the copy in use, so
``status`` can say why the board is not running on ``/calib.json``.

``fs`` is the ``os`` module (injectable for tests). On CircuitPython the backend's store is calstore_nvm,
which keeps a copy in ``microcontroller.nvm`` over these same file rules (hal_api.calstore()). Allocates freely; never runs in the control step.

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


def _check(fs, p, loads=None):
    """-> (obj, None, data) for a valid calibration file, or (None, reason, None). ``loads``: another
    file's validator with calib.loads's contract (presets.py: the same atomic files, another content)."""
    data = _read(fs, p)
    if data is None:
        return None, "%s missing" % p, None
    obj, reason = (loads or calib_module().loads)(data)
    if obj is None:
        return None, "%s: %s" % (p, reason), None
    return obj, None, data


def _keep_good(fs, p, data, compare=True):
    """Make ``p`` (the .good copy) byte-identical to ``data``, a validated calibration. Best effort: a
    failed write only costs the fallback (retried next boot); it never blocks the calibration in use.
    ``compare``: read ``p`` first and leave it alone when it already matches (boot: no flash wear)."""
    if compare and _read(fs, p) == data:
        return
    try:
        with _open(fs, p, "wb") as f:
            f.write(data)
    except OSError:
        pass


def load(path, fs=os, loads=None):
    obj, reason, data = _check(fs, path, loads)
    if obj is not None:
        if _exists(fs, path + ".new"):
            _remove(fs, path + ".new")
        _keep_good(fs, path + ".good", data)
        return obj, None, "main"
    nobj, _, ndata = _check(fs, path + ".new", loads)
    if nobj is not None:
        try:
            if _exists(fs, path):
                _remove(fs, path)
            fs.rename(path + ".new", path)
        except OSError:
            return nobj, None, "new-unrenamed"
        _keep_good(fs, path + ".good", ndata)
        return nobj, None, "new"
    for ext, source in ((".good", "good"), (".bak", "bak")):
        fobj, _, _ = _check(fs, path + ext, loads)
        if fobj is not None:
            return fobj, "%s; using %s%s" % (reason, path, ext), source
    return None, reason, ""


def store(path, text, fs=os, obj=None, loads=None):
    """Validate and atomically install calibration ``text`` (str or bytes). -> (obj, None) or (None, reason).

    ``obj``: the already validated object parsed from exactly this text (skips a second parse)."""
    if isinstance(text, str):
        text = text.encode()
    if obj is None:
        obj, reason = (loads or calib_module().loads)(text)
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
    _keep_good(fs, path + ".good", text, False)
    return obj, None
