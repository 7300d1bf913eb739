"""sensing.py: ADC counts -> bend angle and F_m for one finger (thesis 3.2, corrected eq. 3.1-3.3).

Tests board/softhand_fw/sensing.py: the checks of tests/board/vm/check_sensing.py, each on CPython, and all of
them on the real MicroPython VM in one process.
"""
import pytest

import dual

MOD = "check_sensing"


@pytest.mark.parametrize("name", dual.names(MOD))
def test_cpython(name, tmp_path):
    dual.run_cpython(MOD, name, tmp_path)


@pytest.mark.vm
@pytest.mark.timeout(300)
def test_vm(tmp_path):
    assert dual.run_on_vm(MOD, tmp_path) == dual.expect_all_ok(MOD)
