# SPDX-License-Identifier: MIT
"""Issue 16: `softhand learn NAME` (host/softhand/learn.py).

- the search on a model object (holds from some level up, crushes from another): lowest holding level plus
  the margin, never a deforming level, refusals;
- the interactive (hardware) path with a fake stdin against the real firmware on CPython (tests/fwplant.py
  rig behind a link.Board-like adapter): the user's answers steer the search and the preset lands in the
  board's /presets.txt through its own `presets add` (atomic, checksummed);
- the simulator path: the trials are headless scenarios of one object instance on a simulated hand.
"""

import io
import json

import pytest

from softhand import learn
from softhand.commands import UsageError
from softhand_shared import presetfile, protocol


def model(hold_from, crush_from=None):
    calls = []

    def trial(f1, f2, f3):
        assert f1 == f2 and f1 + f2 == f3
        calls.append(f3)
        if crush_from is not None and f3 >= crush_from:
            return "deformed"
        return "held" if f3 >= hold_from else "dropped"

    return trial, calls


def test_search_lowest_holding_level_plus_margin():
    trial, calls = model(1000)
    r = learn.search(trial, attempts=2, margin=1)
    assert r["found"] and r["lowest"] == 1000 and r["targets"] == (625, 625, 1250), r
    assert calls == [500, 750, 1000, 1000, 1250, 1250]  # one drop per level below, 2 holds at each kept


def test_search_margin_never_reaches_a_deforming_level():
    trial, _ = model(1000, crush_from=1250)
    r = learn.search(trial, attempts=2, margin=2)
    assert r["found"] and r["targets"] == (500, 500, 1000) and "deformed" in r["note"], r


def test_search_deformed_before_holding_and_dropped_everywhere():
    trial, _ = model(2000, crush_from=1500)
    r = learn.search(trial, attempts=1)
    assert not r["found"] and r["targets"] is None and "deformed at F3 1.5 N" in r["note"]
    trial, calls = model(99999)
    r = learn.search(trial, attempts=1)
    assert not r["found"] and calls[-1] == presetfile.MAX_TARGET_MN and "every level" in r["note"]
    with pytest.raises(ValueError):
        learn.search(trial, levels=(500, presetfile.MAX_TARGET_MN + 1))


class RigBoard:
    """link.Board's command() over the CPython firmware rig; every command advances the hand 100 ms."""

    def __init__(self, rig):
        self.rig = rig
        self.sent = []

    def command(self, line, timeout=5.0):
        from softhand import link

        self.rig.run_ms(100)
        self.sent.append(line)
        rep = self.rig.cmd(line)
        if rep.startswith("ERR"):
            p = rep.split(" ", 3)
            raise link.BoardError(p[1], p[2], p[3] if len(p) > 3 else "")
        return json.loads(rep.split(" ", 2)[2])

    def close(self):
        pass


def _rig(tmp_path):
    import fwplant
    from softhand_shared import calib

    p = tmp_path / "calib.json"
    p.write_text(calib.dumps(fwplant.test_calibration()))
    return fwplant.Rig(str(p))


def test_interactive_path_with_fake_stdin_stores_the_preset_on_the_board(tmp_path, monkeypatch):
    rig = _rig(tmp_path)
    b = RigBoard(rig)
    # the user: Enter to grasp, then answers; 0.5 N dropped, 0.75 N held twice, margin 1.0 N: deformed
    stdin = io.StringIO("\ndropped\n\nh\n\nheld\n\nx\n\n")
    err = io.StringIO()
    ask = learn.ask_fn(stdin, err)
    monkeypatch.setattr(learn, "wait_outcome", lambda bb, t: ("holding", {}, 0.1))
    r = learn.search(learn.board_trial_fn(b, ask), attempts=2, margin=1)
    assert r["found"] and r["lowest"] == 750 and r["targets"] == (375, 375, 750), r
    assert [o for _, o in r["trials"]] == ["dropped", "held", "held", "deformed"]
    assert [ln for ln in b.sent if ln.startswith("grasp")] == [
        "grasp 250 250 500",
        "grasp 375 375 750",
        "grasp 375 375 750",
        "grasp 500 500 1000",
    ]
    assert b.sent.count("release") == 4  # every trial ends released
    assert "undamaged" in err.getvalue()  # after the deformation: a fresh object
    # store it the way cmd_learn does: the board's own presets command
    b.command("presets add cup7 %d %d %d" % r["targets"])
    lst = b.command("presets")
    assert {"name": "cup7", "targets": [375, 375, 750]}.items() <= next(
        p for p in lst["presets"] if p["name"] == "cup7"
    ).items()
    data = (tmp_path / "presets.txt").read_bytes()
    assert presetfile.loads(data, protocol.PRESET_NAMES)[0] == [("cup7", 375, 375, 750)]


def test_interactive_answers_are_checked_and_eof_stores_nothing():
    err = io.StringIO()
    ask = learn.ask_fn(io.StringIO("maybe\nDEFORMED\n"), err)
    assert ask("? ", learn.ANSWERS) == "deformed" and "please answer" in err.getvalue()
    ask = learn.ask_fn(io.StringIO(""), io.StringIO())
    with pytest.raises(UsageError):
        ask("? ", learn.ANSWERS)


def test_cli_refuses_bad_input(capsys):
    from softhand import cli

    assert cli.main(["learn", "auto", "--sim-object", "egg"]) == 2  # a built-in preset's name
    assert cli.main(["learn", "Bad-Name", "--sim-object", "egg"]) == 2
    assert cli.main(["learn", "x1", "--sim-object", "egg", "--levels", "9"]) == 2  # above the guard
    assert cli.main(["learn", "x1", "--sim-object", "teapot"]) == 2
    err = capsys.readouterr().err
    assert "built-in" in err and "crush guard" in err


@pytest.mark.vm
@pytest.mark.timeout(900)
def test_sim_path_learns_a_plastic_cup(tmp_path, capsys):
    """Two levels on one simulated plastic cup instance (headless sweep calibration): the search runs real
    scenarios; the preset is the lowest level whose trial held, and that trial neither dropped nor crushed."""
    from softhand import cli

    rc = cli.main(
        [
            "learn",
            "cup1",
            "--sim-object",
            "plastic_cup",
            "--plant-seed",
            "2",
            "--seed",
            "11",
            "--levels",
            "0.25,0.8",
            "--attempts",
            "1",
            "--margin",
            "0",
            "--json",
        ]
    )
    out = capsys.readouterr().out
    res = json.loads(out.strip().splitlines()[-1])
    print(res)
    assert rc == (0 if res["found"] else 1)
    assert res["stored"] is False  # no board given: printed, not stored
    if res["found"]:
        f3 = res["targets"][2]
        assert (f3, "held") in [tuple(t) for t in res["trials"]]
        assert all(o == "dropped" for lv, o in res["trials"] if lv < f3)
