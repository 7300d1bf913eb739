# SPDX-License-Identifier: MIT
"""sensing.py: ADC counts -> bend angle and F_m for one finger (thesis 3.2, corrected eq. 3.1-3.3).

Tests board/softhand_fw/sensing.py: the checks of tests/board/vm/check_sensing.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_sensing")
