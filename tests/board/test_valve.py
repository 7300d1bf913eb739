# SPDX-License-Identifier: MIT
"""valve.py: requested duty -> written duty, with the VQ110U's minimum pulse and hysteresis (thesis 4.1.2).

Tests board/softhand_fw/valve.py: the checks of tests/board/vm/check_valve.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_valve")
