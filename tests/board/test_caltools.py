# SPDX-License-Identifier: MIT
"""caltools.py: params, sweep, raw and duty (the calibration and bench tools), with their refusals.

Tests board/softhand_fw/caltools.py: the checks of tests/board/vm/check_caltools.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_caltools")
