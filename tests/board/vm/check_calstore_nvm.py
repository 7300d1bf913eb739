# SPDX-License-Identifier: MIT
"""calstore_nvm.py: the CircuitPython calibration store: calib.json on the drive plus a copy in nvm."""

import fwplant
from softhand_shared import calib
from softhand_fw import calstore, calstore_nvm as N

TMP = "/tmp"


def _text(preset="plastic_cup"):
    return calib.dumps(fwplant.test_calibration(preset=preset)).encode()


def _rm(p):
    import os

    for ext in ("", ".new", ".good", ".bak"):
        try:
            os.remove(p + ext)
        except OSError:
            pass


def check_nvm_record_round_trip_and_damage():
    nvm = bytearray(4096)
    assert N.nvm_read(nvm) == (None, 0)
    assert N.nvm_write(nvm, b"abc", 77) is None
    assert N.nvm_read(nvm) == (b"abc", 77)
    nvm[N.NVM_HEADER] ^= 1  # a flipped bit in the payload: CRC refuses it
    assert N.nvm_read(nvm) == (None, 0)
    assert "holds" in N.nvm_write(bytearray(20), b"x" * 10, 0)
    assert N.nvm_write(None, b"x", 0) is not None


def check_a_new_file_is_taken_over_into_nvm():
    import os

    p = TMP + "/nvm_calib.json"
    _rm(p)
    with open(p, "wb") as f:
        f.write(_text())
    cs = N.CalStore(calstore.load, calstore.store, bytearray(4096))
    obj, note, src = cs.load(p, os)
    assert obj is not None and src == "file"
    obj, note, src = cs.load(p, os)  # same file again: the nvm copy is used
    assert obj is not None and src == "nvm"


def check_nvm_survives_a_missing_file():
    import os

    p = TMP + "/nvm_only.json"
    _rm(p)
    nvm = bytearray(4096)
    assert N.nvm_write(nvm, _text("paper_cup"), 0) is None
    obj, note, src = N.CalStore(calstore.load, calstore.store, nvm).load(p, os)
    assert src == "nvm" and obj["preset"] == "paper_cup"


def check_store_writes_nvm_and_refuses_bad_text():
    import os

    p = TMP + "/nvm_store.json"
    _rm(p)
    nvm = bytearray(4096)
    cs = N.CalStore(calstore.load, calstore.store, nvm)
    obj, reason = cs.store(p, _text("eggshell"), os)
    assert obj is not None and reason is None
    assert calib.loads(N.nvm_read(nvm)[0])[0]["preset"] == "eggshell"
    obj, reason = cs.store(p, b"{not json", os)
    assert obj is None and reason
    assert calib.loads(N.nvm_read(nvm)[0])[0]["preset"] == "eggshell"  # unchanged


def check_module_has_the_calstore_contract():
    for name in ("load", "store", "calib_module", "unload"):
        assert callable(getattr(N, name)), name
