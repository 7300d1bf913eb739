# SPDX-License-Identifier: MIT
"""_native_est.py (issue 14).

Tests board/softhand_fw/_native_est.py: the checks of tests/board/vm/check__native_est.py, each on CPython
(where the kernels must refuse to load) and all of them on the real MicroPython VM in one process (dual.py),
where each kernel is compared with its reference bit for bit.
"""

import dual

test_cpython, test_vm = dual.tests("check__native_est")
