# SPDX-License-Identifier: MIT
"""controller.py: the step, the telemetry record, events, the host link and the main loop's exit.

Tests board/softhand_fw/controller.py: the checks of tests/board/vm/check_controller.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_controller")
