# SPDX-License-Identifier: MIT
"""Calibration store for CircuitPython: ``calib.json`` on the drive plus a copy in ``microcontroller.nvm``.

CIRCUITPY is read-only to code (unless boot.py remounted it, and then the USB host cannot write it), so the
board keeps its calibration in nvm. hal_circuitpy.calstore() names this module; it has calstore.py's
contract (``load``, ``store``, ``calib_module``, ``unload``) and layers the nvm copy over calstore's file
rules (see :class:`CalStore` for which copy wins).

nvm record: b"SHC1", payload length (u16 LE), 2 zero bytes, CRC-32 of the payload (u32 LE), CRC-32 of the
calib.json text it was taken over from (u32 LE, 0 = none), then the payload (calibration text).
Written in ONE slice assignment: CircuitPython erases and programs the nvm sector in one call, so a power
cut leaves the old record or an erased one (bad magic), and then calib.json is used.
"""
from . import calstore as _files

NVM_MAGIC = b"SHC1"
NVM_HEADER = 16


def _u32(b, i):
    return b[i] | (b[i + 1] << 8) | (b[i + 2] << 16) | (b[i + 3] << 24)


def _put_u32(b, i, v):
    for k in range(4):
        b[i + k] = (v >> (8 * k)) & 0xFF


def _crc(data):
    from softhand_shared import calib
    return int(calib.crc32_hex(data), 16)


def nvm_read(nvm):
    """(payload bytes, source crc) of a valid nvm record, or (None, 0)."""
    if nvm is None or len(nvm) < NVM_HEADER:
        return None, 0
    h = bytes(nvm[0:NVM_HEADER])
    if h[0:4] != NVM_MAGIC:
        return None, 0
    n = h[4] | (h[5] << 8)
    if n == 0 or NVM_HEADER + n > len(nvm):
        return None, 0
    data = bytes(nvm[NVM_HEADER:NVM_HEADER + n])
    if _crc(data) != _u32(h, 8):
        return None, 0
    return data, _u32(h, 12)


def nvm_write(nvm, data, src_crc):
    """Store ``data`` (bytes) in ``nvm`` with ``src_crc``; read it back. -> None or a reason."""
    if nvm is None:
        return "this board has no microcontroller.nvm"
    n = len(data)
    if NVM_HEADER + n > len(nvm) or n > 0xFFFF:
        return "calibration is %d bytes, nvm holds %d" % (n, len(nvm) - NVM_HEADER)
    rec = bytearray(NVM_HEADER + n)
    rec[0:4] = NVM_MAGIC
    rec[4] = n & 0xFF
    rec[5] = n >> 8
    _put_u32(rec, 8, _crc(data))
    _put_u32(rec, 12, src_crc)
    rec[NVM_HEADER:] = data
    nvm[0:NVM_HEADER + n] = rec
    back, src = nvm_read(nvm)
    if back != bytes(data) or src != src_crc:
        return "nvm read-back differs"
    return None


def _read_file(path):
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError:
        return None


class CalStore:
    """calstore.load/store for CircuitPython: ``calib.json`` on the drive + a copy in nvm.

    Rule: the host writes ``/calib.json`` (``softhand calibrate flash --circuitpy``), the board writes nvm
    (``calib commit`` over serial). At boot, a valid file whose CRC differs from the one the nvm record
    was taken from is newer than the record: it is copied into nvm and used (source "file"). Otherwise a
    valid nvm record is used (source "nvm"). Otherwise calstore's file rules apply (``.new``/``.good``/``.bak``).
    ``store`` writes nvm with the CRC of the current file, so that file does not override it later; if the
    drive happens to be writable for code (boot.py remounted it), the file is also replaced, so what the
    drive shows is what the board uses.
    """

    def __init__(self, file_load, file_store, nvm=None):
        if nvm is None:
            try:
                import microcontroller
                nvm = microcontroller.nvm
            except ImportError:
                nvm = None
        self.nvm = nvm
        self.file_load = file_load
        self.file_store = file_store
        self.file_reason = None   # why the last store could not write calib.json (EROFS: drive read-only)

    def load(self, path, fs=None):
        from softhand_shared import calib
        data = _read_file(path)
        rec, src = nvm_read(self.nvm)
        file_reason = None
        if data is not None:
            fcrc = _crc(data)
            if rec is None or fcrc != src:
                obj, file_reason = calib.loads(data)
                if obj is not None:
                    nvm_write(self.nvm, data, fcrc)   # failure only costs re-importing next boot
                    return obj, None, "file"
        if rec is not None:
            obj, reason = calib.loads(rec)
            if obj is not None:
                return obj, None, "nvm"
        if fs is None:
            import os as fs
        obj, reason, source = self.file_load(path, fs)
        if obj is None and file_reason:
            reason = "%s: %s" % (path, file_reason)
        return obj, reason, source

    def store(self, path, text, fs=None, obj=None):
        """Same contract as calstore.store: -> (obj, None) or (None, reason). ``obj``: already parsed."""
        if isinstance(text, str):
            text = text.encode()
        if obj is None:
            from softhand_shared import calib
            obj, reason = calib.loads(text)
            if obj is None:
                return None, reason
        if fs is None:
            import os as fs
        fobj, self.file_reason = self.file_store(path, text, fs, obj)   # fails (read-only drive) unless remounted
        cur = _read_file(path)
        src = _crc(cur) if cur is not None else 0
        err = nvm_write(self.nvm, text, src)
        if err is not None and fobj is None:
            return None, err
        return obj, None


calib_module = _files.calib_module
unload = _files.unload
_STORE = []   # the one CalStore, made at first use (it reads microcontroller.nvm)


def _store():
    if not _STORE:
        _STORE.append(CalStore(_files.load, _files.store))
    return _STORE[0]


def load(path, fs=None):
    """calstore.load's contract, nvm copy included: -> (obj, note, source) or (None, reason, "")."""
    return _store().load(path, fs)


def store(path, text, fs=None, obj=None):
    """calstore.store's contract, nvm copy included: -> (obj, None) or (None, reason)."""
    return _store().store(path, text, fs, obj)
