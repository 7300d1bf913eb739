# SPDX-License-Identifier: MIT
"""params.py: the run-time tunables, their defaults (from config.py) and ranges.

Tests board/softhand_fw/params.py: the checks of tests/board/vm/check_params.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_params")
