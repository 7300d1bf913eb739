# SPDX-License-Identifier: MIT
"""estx_load.py (issue 14).

Tests board/softhand_fw/estx_load.py: the checks of tests/board/vm/check_estx_load.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_estx_load")
