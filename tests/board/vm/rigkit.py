# SPDX-License-Identifier: MIT
"""A fwplant.Rig (plant + fake machine + virtual clock + the real controller) with a calibration on file."""

import fwplant
from softhand_shared import calib


def rig(tmp, name="calib.json", valid=True, profile="pico", with_wdt=False):
    path = tmp + "/" + name
    if valid:
        with open(path, "w") as f:
            f.write(calib.dumps(fwplant.test_calibration()))
    return fwplant.Rig(path, profile, None, with_wdt)


def ok(reply):
    import json

    assert reply.startswith("OK "), reply
    return json.loads(reply[reply.index("{") :])


def err_code(reply):
    assert reply.startswith("ERR "), reply
    return reply.split(" ")[2]


def place(r, i, cdeg, k=200):
    """An object in finger i's way at ``cdeg`` with stiffness k mN/deg (fwplant: F_c is its spring force)."""
    r.plant.fingers[i].obj_cdeg = cdeg
    r.plant.fingers[i].obj_k = k
