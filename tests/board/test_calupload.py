# SPDX-License-Identifier: MIT
"""calupload.py: calib begin/data/commit/abort/show over the wire, hex parsing, CRC-32 and length checks.

Tests board/softhand_fw/calupload.py: the checks of tests/board/vm/check_calupload.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_calupload")
