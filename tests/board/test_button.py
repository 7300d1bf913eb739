# SPDX-License-Identifier: MIT
"""button.py: debounced short and long presses from the raw button level (issue 5).

Tests board/softhand_fw/button.py: the checks of tests/board/vm/check_button.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_button")
