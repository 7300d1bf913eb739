# SPDX-License-Identifier: MIT
"""diagnostics.py: plausibility faults the plain limits cannot see (issue 7): noise, stuck inputs, leak, valve.

Tests board/softhand_fw/diagnostics.py: the checks of tests/board/vm/check_diagnostics.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_diagnostics")
