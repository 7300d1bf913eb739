# SPDX-License-Identifier: MIT
"""hand.py: three fingers, presets (F1 + F2 = F3), calibration gate, hand-wide faults and the event ring.

Tests board/softhand_fw/hand.py: the checks of tests/board/vm/check_hand.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_hand")
