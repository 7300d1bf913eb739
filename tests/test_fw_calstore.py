# SPDX-License-Identifier: MIT
"""Calibration storage: validated at boot, atomic replace, last good one kept, power cut at ANY point of a
write leaves the old or the new calibration, never a broken one (board/softhand_fw/calstore.py)."""

import json
import os

import pytest

from softhand_fw import calstore
from softhand_shared import calib

from vmrun import run_vm


class PowerCut(Exception):
    pass


class CuttingFS:
    """os-like file system over a real folder that loses power at its ``cut``-th mutating step.

    Steps: each write() call writes half its bytes, then the second half, each a step (so a cut can leave
    a half-written file); stat/remove/rename are one step each. A cut raises PowerCut; nothing after it runs.
    """

    def __init__(self, cut):
        self.cut = cut
        self.n = 0

    def _tick(self):
        if self.n == self.cut:
            raise PowerCut()
        self.n += 1

    def stat(self, p):
        return os.stat(p)

    def remove(self, p):
        self._tick()
        os.remove(p)

    def rename(self, a, b):
        self._tick()
        os.rename(a, b)

    def open_file(self, p, mode):
        fs = self
        f = open(p, mode)
        if "w" not in mode:
            return f

        class W:
            def __enter__(self):
                return self

            def __exit__(self, *a):
                f.close()

            def write(self, data):
                h = len(data) // 2
                fs._tick()
                f.write(data[:h])
                f.flush()
                fs._tick()
                f.write(data[h:])
                f.flush()
                return len(data)

        return W()


def _cal(preset, th):
    c = calib.example_calibration()
    body = {k: v for k, v in c.items() if k != "checksum"}
    body["preset"] = preset
    body["fingers"][0]["threshold_mN"] = th
    return calib.seal(body)


@pytest.fixture
def old_new():
    a = _cal("plastic_cup", 500)
    b = _cal("paper_cup", 700)
    return a, calib.dumps(a).encode(), b, calib.dumps(b).encode()


@pytest.mark.parametrize("with_bak", [False, True])
def test_power_cut_at_every_step_leaves_old_or_new(tmp_path, old_new, with_bak):
    a, a_text, b, b_text = old_new
    outcomes = set()
    cut = 0
    while True:
        d = tmp_path / ("c%d" % cut)
        d.mkdir()
        path = str(d / "calib.json")
        (d / "calib.json").write_bytes(a_text)
        if with_bak:
            (d / "calib.json.bak").write_bytes(b"garbage from long ago")
        fs = CuttingFS(cut)
        try:
            obj, reason = calstore.store(path, b_text, fs)
            done = True
            assert reason is None and obj["checksum"] == b["checksum"]
        except PowerCut:
            done = False
        # power back: boot
        obj, reason, source = calstore.load(path)
        assert obj is not None, (cut, reason)
        assert obj["checksum"] in (a["checksum"], b["checksum"]), cut
        outcomes.add("new" if obj["checksum"] == b["checksum"] else "old")
        # recovery is stable: the next boot sees the same, from the main file
        obj2, _, source2 = calstore.load(path)
        assert obj2["checksum"] == obj["checksum"] and source2 == "main"
        assert not os.path.exists(path + ".new")
        if done:
            assert obj["checksum"] == b["checksum"]
            assert json.loads((d / "calib.json.bak").read_text())["checksum"] == a["checksum"]  # previous kept
            assert (d / "calib.json.good").read_bytes() == b_text  # last good
            break
        # whatever the cut left in .good, the boot made it the calibration in use
        assert (d / "calib.json.good").read_bytes() == (d / "calib.json").read_bytes(), cut
        cut += 1
    assert outcomes == {"old", "new"} and cut >= 5  # both outcomes occur; every step was cut once


def test_invalid_text_changes_nothing(tmp_path, old_new):
    a, a_text, b, b_text = old_new
    path = tmp_path / "calib.json"
    path.write_bytes(a_text)
    broken = b_text.replace(b'"paper_cup"', b'"paper_cuq"')
    obj, reason = calstore.store(str(path), broken)
    assert obj is None and "checksum" in reason or "preset" in reason
    assert path.read_bytes() == a_text
    assert sorted(os.listdir(tmp_path)) == ["calib.json"]


def test_boot_rules(tmp_path, old_new):
    a, a_text, b, b_text = old_new
    path = tmp_path / "calib.json"
    # missing everything
    obj, reason, src = calstore.load(str(path))
    assert obj is None and "missing" in reason
    # damaged main, no .good, good bak: the previous calibration is used, the note says why
    path.write_bytes(a_text[:-40])
    (tmp_path / "calib.json.bak").write_bytes(b_text)
    obj, reason, src = calstore.load(str(path))
    assert obj["checksum"] == b["checksum"] and src == "bak"
    assert "JSON" in reason and reason.endswith("using %s.bak" % path), reason
    # damaged main and bak: no calibration, the reason names the main file's problem
    (tmp_path / "calib.json.bak").write_bytes(b"{}")
    obj, reason, src = calstore.load(str(path))
    assert obj is None and "JSON" in reason
    # oversize file refused without reading it all
    path.write_bytes(b" " * 5000)
    obj, reason, src = calstore.load(str(path))
    assert obj is None and "too large" in reason


def test_last_good_copy(tmp_path, old_new):
    """Issue 7: a bad file copied by hand over /calib.json -> the board keeps the LAST good calibration (the
    one the copy overwrote), not the one before the last store; with none of the copies valid, none."""
    a, a_text, b, b_text = old_new
    path = tmp_path / "calib.json"
    path.write_bytes(a_text)
    # first store ever (no .bak is made): .good = B
    obj, reason = calstore.store(str(path), b_text)
    assert reason is None
    assert (tmp_path / "calib.json.good").read_bytes() == b_text
    assert (tmp_path / "calib.json.bak").read_bytes() == a_text
    for bad in (b_text[: len(b_text) // 2], b_text.replace(b'"paper_cup"', b'"paper_cuq"'), b"", b"\xff" * 300):
        path.write_bytes(bad)
        obj, reason, src = calstore.load(str(path))
        assert obj["checksum"] == b["checksum"] and src == "good", (bad[:30], src)
        assert reason.startswith(str(path)) and reason.endswith("using %s.good" % path), reason
        assert path.read_bytes() == bad  # left for inspection
        assert (tmp_path / "calib.json.good").read_bytes() == b_text
    # .good torn too: the previous calibration (.bak)
    (tmp_path / "calib.json.good").write_bytes(b_text[:-10])
    obj, reason, src = calstore.load(str(path))
    assert obj["checksum"] == a["checksum"] and src == "bak"
    # a VALID file copied by hand is the new last good one: .good follows it at the next boot
    path.write_bytes(a_text)
    obj, reason, src = calstore.load(str(path))
    assert obj["checksum"] == a["checksum"] and src == "main" and reason is None
    assert (tmp_path / "calib.json.good").read_bytes() == a_text
    # an unchanged .good is not rewritten at boot (no flash wear): any mutating step would raise PowerCut
    fs = CuttingFS(0)
    obj, reason, src = calstore.load(str(path), _OsWith(fs))
    assert src == "main" and fs.n == 0
    # the first store on a board that never had a calibration leaves .good too; no .bak
    d = tmp_path / "fresh"
    d.mkdir()
    obj, reason = calstore.store(str(d / "calib.json"), b_text)
    assert sorted(os.listdir(d)) == ["calib.json", "calib.json.good"]
    (d / "calib.json").write_bytes(b"{}")
    obj, reason, src = calstore.load(str(d / "calib.json"))
    assert obj["checksum"] == b["checksum"] and src == "good"


class _OsWith:
    """os with CuttingFS's counted remove/rename/open_file (its writes are counted as steps too)."""

    def __init__(self, cfs):
        self.cfs = cfs

    def __getattr__(self, k):
        if k in ("remove", "rename", "open_file"):
            return getattr(self.cfs, k)
        return getattr(os, k)


def test_store_and_load_on_the_vm(tmp_path, old_new):
    """The same rules with MicroPython's own os (rename, remove, stat), confined to a folder."""
    a, a_text, b, b_text = old_new
    (tmp_path / "calib.json").write_bytes(a_text)
    code = r"""
import os
from softhand_fw import calstore
NEW = %r
obj, reason = calstore.store("%s/calib.json", NEW)
print("STORE", reason is None)
open("%s/calib.json.new", "wb").write(b"half a file")   # a cut write left over
obj, reason, src = calstore.load("%s/calib.json")
print("LOAD", obj["checksum"], src, "calib.json.new" in os.listdir("%s"))
""" % (b_text, tmp_path, tmp_path, tmp_path, tmp_path)
    out = run_vm(code, heapsize="512k", timeout=60)
    assert "STORE True" in out
    assert ("LOAD %s main False" % b["checksum"]) in out
    assert json.loads((tmp_path / "calib.json.bak").read_text())["checksum"] == a["checksum"]
