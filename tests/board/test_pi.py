"""pi.py: the PI on the contact-force error (thesis eq. 3.15) in duty_u16, with its clamps and anti-windup.

Tests board/softhand_fw/pi.py: the checks of tests/board/vm/check_pi.py, each on CPython, and all of
them on the real MicroPython VM in one process.
"""
import pytest

import dual

MOD = "check_pi"


@pytest.mark.parametrize("name", dual.names(MOD))
def test_cpython(name, tmp_path):
    dual.run_cpython(MOD, name, tmp_path)


@pytest.mark.vm
@pytest.mark.timeout(300)
def test_vm(tmp_path):
    assert dual.run_on_vm(MOD, tmp_path) == dual.expect_all_ok(MOD)
