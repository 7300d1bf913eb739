# SPDX-License-Identifier: MIT
"""CircuitPython's boot.py (board/boot_circuitpy.py) and code.py (board/code.py) on the VM with tests/cpfake.

boot.py drives every valve pin low and leaves CIRCUITPY read-only to code unless the drive holds a
``softhand_rw`` flag file, then remounts it writable for code. code.py starts the controller, except
when the button is held at start (safe boot: nothing driven, the REPL free).
"""

import json
from pathlib import Path

import pytest

from softhand import circuitpy
from vmrun import run_vm

ROOT = Path(__file__).resolve().parents[1]
CPFAKE = ROOT / "tests" / "cpfake"
pytestmark = [pytest.mark.vm, pytest.mark.timeout(120)]

SCRIPT = r"""
import json, os, fwplant, cprig, _cpworld as W
from softhand_fw import profiles as _p
PROF = _p.PROFILES["pico"]
plant = fwplant.Plant(fwplant.PLANT_DEFAULT)
plant.button_level = %(button)d
fm = fwplant.FakeMachine(plant, PROF)
fc = fwplant.FakeClock(plant, fm)
cprig.boot(%(flash)r, fm, fc, %(cpfake)r)
# valve pins floating high before boot.py (as if the last run left them so)
for n in PROF["valves"]:
    fm.Pin(n, fm.Pin.OUT, value=1)
R = {}
exec(open("boot.py").read(), {"__name__": "__main__"})
R["valve_levels"] = [fm.pins[n].v for n in PROF["valves"]]
R["readonly_after_boot"] = W.readonly
try:
    with open("/written_by_code.txt", "w") as f:
        f.write("x")
    R["code_can_write"] = True
except OSError as e:
    R["code_can_write"] = e.args[0]
import microcontroller
microcontroller.release_all()
import sys
class Stop(Exception):
    pass
# code.py with main() stubbed to a marker: did it decide to start the controller?
from softhand_fw import app
started = []
def fake_main(profile=None):
    started.append(1)
app.main = fake_main
exec(open("code.py").read(), {"__name__": "__main__"})
R["controller_started"] = bool(started)
R["pwm_outputs"] = len(fm.pwms)
print(json.dumps(R))
"""


def _drive(tmp_path, flag=False):
    d = tmp_path / "CIRCUITPY"
    d.mkdir()
    (d / "boot_out.txt").write_text("Adafruit CircuitPython (fake)\n")
    circuitpy.deploy_circuitpy(d, profile="pico")
    if flag:
        (d / "softhand_rw").write_text("")
    return d


def _run(d, button=1):
    out = run_vm(
        SCRIPT % {"flash": str(d), "cpfake": str(CPFAKE), "button": button},
        path=[CPFAKE, ROOT / "tests"],
        heapsize="1m",
        timeout=60,
    )
    return json.loads(out.strip().splitlines()[-1])


def test_boot_vents_and_leaves_the_drive_to_the_host(tmp_path):
    r = _run(_drive(tmp_path))
    assert r["valve_levels"] == [0, 0, 0]
    assert r["readonly_after_boot"] is True and r["code_can_write"] == 30
    assert r["controller_started"] is True


def test_flag_file_makes_the_drive_writable_for_code(tmp_path):
    d = _drive(tmp_path, flag=True)
    r = _run(d)
    assert r["readonly_after_boot"] is False and r["code_can_write"] is True
    assert (d / "written_by_code.txt").read_text() == "x"


def test_button_held_at_start_is_safe_boot(tmp_path):
    r = _run(_drive(tmp_path), button=0)
    assert r["controller_started"] is False
    assert r["pwm_outputs"] == 0 and r["valve_levels"] == [0, 0, 0]
