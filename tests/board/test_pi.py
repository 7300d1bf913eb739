# SPDX-License-Identifier: MIT
"""pi.py: the PI on the contact-force error (thesis eq. 3.15) in duty_u16, with its clamps and anti-windup.

Tests board/softhand_fw/pi.py: the checks of tests/board/vm/check_pi.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_pi")
