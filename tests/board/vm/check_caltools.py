# SPDX-License-Identifier: MIT
"""caltools.py: params, sweep, raw and duty (the calibration and bench tools), with their refusals."""

import rigkit
from softhand_shared import protocol as P
from softhand_fw import caltools

TMP = "/tmp"


def _cmds(r):
    from softhand_fw.commands import Commands

    return Commands(r.ctl)


def check_params_lists_every_key_with_its_range():
    from softhand_fw.params import KEYS

    r = rigkit.rig(TMP)
    got = caltools.run(_cmds(r), "params", [])
    assert sorted(got) == sorted(k for k, _, _, _ in KEYS)
    assert got["kp"] == [6554, 0, 20000]


def check_raw_averages_16_samples_of_every_channel():
    r = rigkit.rig(TMP)
    got = caltools.run(_cmds(r), "raw", [])
    assert got["samples"] == 16
    for k in ("bend", "force", "press"):
        assert len(got[k]) == 3 and all(0 <= v <= 65535 for v in got[k]), (k, got[k])
    assert got["bend"][0] > 0


def check_sweep_reports_its_duration_and_is_refused_when_busy():
    r = rigkit.rig(TMP)
    c = _cmds(r)
    got = caltools.run(c, "sweep", ["all", "2"])
    assert got["fingers"] == [1, 2, 3] and got["cycles"] == 2 and got["duration_ms"] > 2 * 9000
    try:
        caltools.run(c, "sweep", ["1", "1"])
    except P.ProtocolError as e:
        assert e.code == P.ERR_STATE
    else:
        assert False, "second sweep accepted"


def check_duty_is_range_checked_and_open_loop():
    r = rigkit.rig(TMP)
    c = _cmds(r)
    for args, code in ((["4", "100"], P.ERR_RANGE), (["1", "70000"], P.ERR_RANGE)):
        try:
            caltools.run(c, "duty", args)
        except P.ProtocolError as e:
            assert e.code == code
        else:
            assert False, args
    assert caltools.run(c, "duty", ["3", "25000"]) == {"finger": 3, "duty_u16": 25000}
    r.run_ms(20)
    assert r.duties()[2] == 25000
