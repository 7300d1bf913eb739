# SPDX-License-Identifier: MIT
"""estx.py (issue 14).

Tests board/softhand_fw/estx.py: the checks of tests/board/vm/check_estx.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_estx")
