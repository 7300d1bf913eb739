# SPDX-License-Identifier: MIT
"""mux.py: a CD74HC4067 in front of one ADC: select lines, settle time, only changed lines written.

Tests board/softhand_fw/mux.py: the checks of tests/board/vm/check_mux.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_mux")
