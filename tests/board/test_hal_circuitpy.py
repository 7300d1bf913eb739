# SPDX-License-Identifier: MIT
"""hal_circuitpy.py: the CircuitPython backend's parts that need no board: ticks, sleeps, timers, serial.

Tests board/softhand_fw/hal_circuitpy.py: the checks of tests/board/vm/check_hal_circuitpy.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_hal_circuitpy")
