# SPDX-License-Identifier: MIT
"""calupload.py: calib begin/data/commit/abort/show over the wire, hex parsing, CRC-32 and length checks."""

import fwplant
import rigkit
from softhand_shared import calib
from softhand_shared import protocol as P
from softhand_fw import calupload

TMP = "/tmp"


def _err(fn, *a):
    try:
        fn(*a)
    except P.ProtocolError as e:
        return e.code
    return None


def check_hex_helpers():
    assert [calupload.hexval(c) for c in "09afAFg "] == [0, 9, 10, 15, 10, 15, -1, -1]
    assert bytes(calupload.hexbytes("00ff7Fa0")) == b"\x00\xff\x7f\xa0"
    assert _err(calupload.hexbytes, "abc") == P.ERR_PARSE
    assert _err(calupload.hexbytes, "zz") == P.ERR_PARSE


def _upload(r, text, crc=None):
    from softhand_fw.commands import Commands

    c = Commands(r.ctl)
    crc = crc or calib.crc32_hex(text)
    assert calupload.run(c, "begin", [str(len(text)), crc]) == {"nbytes": len(text)}
    h = "".join("%02x" % b for b in text)
    step = P.CALIB_DATA_MAX_HEX
    for i in range(0, len(h), step):
        calupload.run(c, "data", [h[i : i + step]])
    return c


def check_commit_installs_a_new_calibration():
    r = rigkit.rig(TMP, "up_calib.json", valid=False)
    assert not r.ctl.hand.calib_ok
    text = calib.dumps(fwplant.test_calibration()).encode()
    c = _upload(r, text)
    got = calupload.run(c, "commit", [])
    assert got["stored"] == TMP + "/up_calib.json" and r.ctl.hand.calib_ok
    with open(TMP + "/up_calib.json", "rb") as f:
        assert f.read() == text
    assert calupload.run(c, "show", [])["valid"] is True


def check_crc_mismatch_changes_nothing():
    r = rigkit.rig(TMP, "up_bad.json", valid=False)
    text = calib.dumps(fwplant.test_calibration()).encode()
    c = _upload(r, text, "00000000")
    assert _err(calupload.run, c, "commit", []) == P.ERR_CALIB
    assert not r.ctl.hand.calib_ok
    try:
        open(TMP + "/up_bad.json").close()
        assert False, "a refused upload wrote the file"
    except OSError:
        pass


def check_state_and_length_refusals():
    r = rigkit.rig(TMP)
    from softhand_fw.commands import Commands

    c = Commands(r.ctl)
    assert _err(calupload.run, c, "data", ["00"]) == P.ERR_STATE
    assert _err(calupload.run, c, "begin", ["10", "xyz"]) == P.ERR_PARSE
    calupload.run(c, "begin", ["2", "00000000"])
    assert _err(calupload.run, c, "data", ["000000"]) == P.ERR_RANGE
    assert _err(calupload.run, c, "commit", []) == P.ERR_RANGE
    assert calupload.run(c, "abort", []) == {"aborted": True}
    assert c.up is None
