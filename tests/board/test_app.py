"""app.py: build() picks the HAL backend once, loads the calibration through its store, builds the Board.

Tests board/softhand_fw/app.py: the checks of tests/board/vm/check_app.py, each on CPython, and all of
them on the real MicroPython VM in one process.
"""
import pytest

import dual

MOD = "check_app"


@pytest.mark.parametrize("name", dual.names(MOD))
def test_cpython(name, tmp_path):
    dual.run_cpython(MOD, name, tmp_path)


@pytest.mark.vm
@pytest.mark.timeout(300)
def test_vm(tmp_path):
    assert dual.run_on_vm(MOD, tmp_path) == dual.expect_all_ok(MOD)
