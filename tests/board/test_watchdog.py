# SPDX-License-Identifier: MIT
"""watchdog.py: machine.WDT fed from a Timer only while the main loop beats, or after a clean exit.

Tests board/softhand_fw/watchdog.py: the checks of tests/board/vm/check_watchdog.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_watchdog")
