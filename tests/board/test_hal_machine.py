"""hal_machine.py: the MicroPython backend on machine.Pin/ADC/PWM (a fake machine) and time.

Tests board/softhand_fw/hal_machine.py: the checks of tests/board/vm/check_hal_machine.py, each on CPython, and all of
them on the real MicroPython VM in one process.
"""
import pytest

import dual

MOD = "check_hal_machine"


@pytest.mark.parametrize("name", dual.names(MOD))
def test_cpython(name, tmp_path):
    dual.run_cpython(MOD, name, tmp_path)


@pytest.mark.vm
@pytest.mark.timeout(300)
def test_vm(tmp_path):
    assert dual.run_on_vm(MOD, tmp_path) == dual.expect_all_ok(MOD)
