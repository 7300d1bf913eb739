"""estimation.py: median-of-3 + IIR, F_i = h(theta) and F_c = F_m - F_i (thesis 3.3, eq. 3.10, 3.13).

Tests board/softhand_fw/estimation.py: the checks of tests/board/vm/check_estimation.py, each on CPython, and all of
them on the real MicroPython VM in one process.
"""
import pytest

import dual

MOD = "check_estimation"


@pytest.mark.parametrize("name", dual.names(MOD))
def test_cpython(name, tmp_path):
    dual.run_cpython(MOD, name, tmp_path)


@pytest.mark.vm
@pytest.mark.timeout(300)
def test_vm(tmp_path):
    assert dual.run_on_vm(MOD, tmp_path) == dual.expect_all_ok(MOD)
