# SPDX-License-Identifier: MIT
"""finger.py: one finger's switching controller (thesis fig. 4.9/4.10): ramp, contact, PI hold, release.

Tests board/softhand_fw/finger.py: the checks of tests/board/vm/check_finger.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_finger")
