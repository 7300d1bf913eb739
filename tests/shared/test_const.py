# SPDX-License-Identifier: MIT
"""softhand_shared's ``const``: written once, and MicroPython still folds every ``X = const(...)`` through it.

Tests shared/softhand_shared/__init__.py. On the real VM a folded private constant (``_X = const(1)``) is
not stored in the module at all, and a function using it loads the literal; on CPython ``const`` is the
identity, so the same names exist as plain ints.
"""

import json

import pytest

import softhand_shared
from softhand_fw import pi, valve
from vmrun import run_vm


def test_identity_on_cpython():
    assert softhand_shared.const(1376) == 1376
    assert valve._VALVE_HYST_U16 == 1376 and pi._ERR_MAX_MN == 50000


def test_no_module_carries_its_own_shim():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    own = [
        str(p.relative_to(root))
        for top in ("board", "shared")
        for p in (root / top).rglob("*.py")
        if "def const(" in p.read_text()
    ]
    assert own == ["shared/softhand_shared/__init__.py"]


@pytest.mark.vm
@pytest.mark.timeout(120)
def test_vm_folds_through_the_shared_const():
    code = r"""
import json
from softhand_fw import valve, pi, config
R = {"valve_private": "_VALVE_HYST_U16" in dir(valve), "pi_private": "_ERR_MAX_MN" in dir(pi),
     "public": config.CONTROL_PERIOD_US}
# a private const folded into a function's bytecode: the function works without the global
import softhand_fw.valve as V
class HW:
    def duty_u16(self, v):
        self.v = v
d = V.ValveDriver(HW())
d.set(config.VALVE_MIN_DUTY_U16 + 10)
R["hyst_used"] = d.set(config.VALVE_MIN_DUTY_U16 - 1000)
print("R " + json.dumps(R))
"""
    out = run_vm(code, timeout=60)
    r = json.loads([ln for ln in out.splitlines() if ln.startswith("R ")][-1][2:])
    assert r == {"valve_private": False, "pi_private": False, "public": 5000, "hyst_used": 13763}
