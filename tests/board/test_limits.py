# SPDX-License-Identifier: MIT
"""limits.py: the plain limits that trip a fault (ADC rail, pressure, force ceiling, inflation time, max duty).

Tests board/softhand_fw/limits.py: the checks of tests/board/vm/check_limits.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_limits")
