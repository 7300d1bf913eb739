# SPDX-License-Identifier: MIT
"""hal_machine.py: the MicroPython backend on machine.Pin/ADC/PWM (a fake machine) and time.

Tests board/softhand_fw/hal_machine.py: the checks of tests/board/vm/check_hal_machine.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_hal_machine")
