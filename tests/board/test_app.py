# SPDX-License-Identifier: MIT
"""app.py: build() picks the HAL backend once, loads the calibration through its store, builds the Board.

Tests board/softhand_fw/app.py: the checks of tests/board/vm/check_app.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_app")
