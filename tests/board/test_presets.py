# SPDX-License-Identifier: MIT
"""Issue 16: presets stored on the board's flash (board/softhand_fw/presets.py, softhand_shared/presetfile.py).

A power cut at any step of a preset write leaves the old or the new file, never a broken one (the same
cut simulation as test_fw_calstore.py); the `presets` wire commands add, list and remove, refuse bad input
changing nothing; the stored presets survive a reboot, the long press cycles through built-in then stored
presets, and a short press grasps with the stored one. CPython (fwplant rig), plus the file format
round trip on the MicroPython VM.
"""

import json
import os

import pytest

from softhand_fw import presets
from softhand_shared import presetfile, protocol

from test_fw_calstore import CuttingFS, PowerCut
from vmrun import run_vm


OLD = [("mug", 1000, 1000, 2000)]
NEW = [("mug", 1000, 1000, 2000), ("paper_cup2", 900, 900, 1800)]


def test_format_round_trip_and_refusals():
    text = presetfile.dumps(NEW)
    assert presetfile.loads(text, protocol.PRESET_NAMES) == (NEW, None)
    assert presetfile.loads(text[:-5])[0] is None  # torn
    assert presetfile.loads(text.replace(b"900 900", b"901 900"))[1] == "checksum mismatch"
    assert presetfile.check("auto", 1, 1, 2, protocol.PRESET_NAMES) == "auto is a built-in preset"
    assert "crush guard" in presetfile.check("big", 100, 100, presetfile.MAX_TARGET_MN + 1)
    assert presetfile.check("Bad-Name", 1, 1, 2) is not None
    assert presetfile.check("zero", 0, 0, 0) is not None


def test_power_cut_at_every_step_of_a_preset_write_leaves_old_or_new(tmp_path):
    outcomes = set()
    cut = 0
    while True:
        d = tmp_path / ("c%d" % cut)
        d.mkdir()
        path = str(d / "presets.txt")
        (d / "presets.txt").write_bytes(presetfile.dumps(OLD))
        fs = CuttingFS(cut)
        try:
            new, reason = presets.add(fs, OLD, "paper_cup2", 900, 900, 1800, path)
            done = True
            assert reason is None and new == NEW
        except PowerCut:
            done = False
        got, note = presets.load(os, path)  # power back: boot
        assert got in (OLD, NEW), (cut, got, note)
        outcomes.add("new" if got == NEW else "old")
        again, _ = presets.load(os, path)  # and the next boot sees the same
        assert again == got and not os.path.exists(path + ".new")
        if done:
            assert got == NEW
            break
        cut += 1
    assert outcomes == {"old", "new"} and cut >= 5


def _rig(tmp_path):
    import fwplant
    from softhand_shared import calib

    p = tmp_path / "calib.json"
    p.write_text(calib.dumps(fwplant.test_calibration()))
    return fwplant.Rig(str(p))


def _ok(reply, cmd):
    assert reply.startswith("OK %s {" % cmd), reply
    return json.loads(reply.split(" ", 2)[2])


def test_presets_commands_reboot_and_long_press_cycle(tmp_path):
    r = _rig(tmp_path)
    lst = _ok(r.cmd("presets"), "presets")
    assert [p["name"] for p in lst["presets"]] == list(protocol.PRESET_NAMES)
    # refused: nothing written, nothing changed
    for bad in (
        "presets add auto 500 500 1000",
        "presets add big 3000 3000 6000",
        "presets add x 0 0 0",
        "presets add Bad 1 1 2",
        "presets rm nothing",
        "presets add y 1 1",
        "presets frob",
    ):
        assert r.cmd(bad).startswith("ERR presets "), bad
    assert not (tmp_path / "presets.txt").exists()
    lst = _ok(r.cmd("presets add mug 1000 1000 2000"), "presets")
    assert lst["presets"][-1] == {"name": "mug", "index": 4, "stored": True, "targets": [1000, 1000, 2000]}
    _ok(r.cmd("presets add jar 1500 1500 3000"), "presets")
    assert presetfile.loads((tmp_path / "presets.txt").read_bytes(), protocol.PRESET_NAMES)[0] == [
        ("mug", 1000, 1000, 2000),
        ("jar", 1500, 1500, 3000),
    ]
    # reboot: the stored presets are back; the long press cycles built-in ones, then the stored ones
    r = _rig(tmp_path)
    h = r.ctl.hand
    assert [p[0] for p in h.stored] == ["mug", "jar"]
    seen = []
    for _ in range(6):
        h.button_long()
        seen.append(h.preset_name(h.active_preset()))
    assert seen == ["paper_cup", "eggshell", "auto", "mug", "jar", "plastic_cup"], seen
    ev = [e["preset"] for e in r.events() if e.get("ev") == "preset"]
    assert ev == seen
    for _ in range(5):
        h.button_long()  # plastic_cup -> paper_cup, eggshell, auto, mug, jar
    assert h.preset_name(h.active_preset()) == "jar"
    h.button_short()  # grasp with it
    r.run_ms(100)
    assert list(h.targets) == [1500, 1500, 3000]
    st = _ok(r.cmd("status"), "status")
    assert st["preset"] == "jar" and st["preset_idx"] == 5
    assert r.cmd("presets rm jar").startswith("ERR presets state")  # not while grasping
    r.cmd("release")
    r.run_ms(1500)
    lst = _ok(r.cmd("presets rm jar"), "presets")
    assert [p["name"] for p in lst["presets"]][-1] == "mug" and lst["active"] == "auto"
    assert _ok(r.cmd("grasp mug"), "grasp")["targets"] == [1000, 1000, 2000]


@pytest.mark.vm
def test_preset_file_on_the_vm_is_the_cpython_text(tmp_path):
    text = presetfile.dumps(NEW)
    out = run_vm(
        "from softhand_shared import presetfile as P\n"
        't = P.dumps(%r)\nprint(t.decode(), end="")\nprint(P.loads(t)[0] == %r)\n' % (NEW, NEW)
    )
    assert out == text.decode() + "True\n"


def test_host_cli_refuses_bad_presets_before_touching_the_board(capsys):
    from softhand import cli

    port = ["--port", "/nonexistent/softhand-test"]
    assert cli.main(["presets", "add", "Bad-Name", "--force", "1,1,2"] + port) == 2
    assert "a-z" in capsys.readouterr().err
    assert cli.main(["presets", "add", "big", "--force", "3,3,6"] + port) == 2
    assert "crush guard" in capsys.readouterr().err
    assert cli.main(["presets", "add", "mug"] + port) == 2
    assert cli.main(["presets", "remove"] + port) == 2
