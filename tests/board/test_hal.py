# SPDX-License-Identifier: MIT
"""hal.py: the backend chooser and the one Board built on a backend from a profile.

Tests board/softhand_fw/hal.py: the checks of tests/board/vm/check_hal.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_hal")
