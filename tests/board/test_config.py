# SPDX-License-Identifier: MIT
"""config.py: the shared named constants agree with each other and with the thesis numbers they encode.

Tests board/softhand_fw/config.py: the checks of tests/board/vm/check_config.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_config")
