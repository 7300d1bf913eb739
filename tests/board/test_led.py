# SPDX-License-Identifier: MIT
"""led.py: one LED's 2 s patterns for the hand's situations (issue 5).

Tests board/softhand_fw/led.py: the checks of tests/board/vm/check_led.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_led")
