# SPDX-License-Identifier: MIT
"""app.py: build() picks the HAL backend once, loads the calibration through its store, builds the Board."""

import fwplant
import rigkit
import softhand_fw
from softhand_fw import app, hal, profiles

TMP = "/tmp"


def _build(path, profile="pico"):
    prof = profiles.PROFILES[profile]
    plant = fwplant.Plant(fwplant.PLANT_DEFAULT)
    m = fwplant.FakeMachine(plant, prof)
    return app.build(profile, fwplant.FakeClock(plant, m), path, m), m


def check_build_with_a_calibration():
    rigkit.rig(TMP, "app_calib.json")  # writes the file
    ctl, m = _build(TMP + "/app_calib.json")
    assert ctl.hand.calib_ok and ctl.hand.calib_source == "main"
    assert ctl.board.hal is hal.backend()  # the backend chosen in build()
    assert ctl.board.profile["name"] == "pico" and ctl.board.machine is m
    assert m.duties() == [0, 0, 0]  # built vented


def check_build_without_a_calibration_still_runs_open_loop():
    ctl, m = _build(TMP + "/nothing_here.json", "esp32s3")
    assert not ctl.hand.calib_ok and "missing" in ctl.hand.calib_reason
    assert ctl.board.mux is None and len(ctl.board.bend) == 3
    ctl.step(5000)
    assert ctl.steps == 1


def check_forget_drops_a_module_on_micropython_only():
    import sys
    from softhand_fw import profiles as p2  # noqa: F401

    softhand_fw.forget("softhand_fw.profiles")
    gone = "softhand_fw.profiles" not in sys.modules
    assert gone == (sys.implementation.name != "cpython")
    from softhand_fw import profiles as p3  # imported again when needed

    assert p3.select("pico")["name"] == "pico"
