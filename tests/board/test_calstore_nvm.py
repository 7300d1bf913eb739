# SPDX-License-Identifier: MIT
"""calstore_nvm.py: the CircuitPython calibration store: calib.json on the drive plus a copy in nvm.

Tests board/softhand_fw/calstore_nvm.py: the checks of tests/board/vm/check_calstore_nvm.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_calstore_nvm")
