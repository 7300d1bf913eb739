# SPDX-License-Identifier: MIT
"""estimation.py: median-of-3 + IIR, F_i = h(theta) and F_c = F_m - F_i (thesis 3.3, eq. 3.10, 3.13).

Tests board/softhand_fw/estimation.py: the checks of tests/board/vm/check_estimation.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_estimation")
