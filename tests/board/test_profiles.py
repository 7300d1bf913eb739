# SPDX-License-Identifier: MIT
"""profiles.py: each board profile names every channel a Board needs; select() picks one or refuses.

Tests board/softhand_fw/profiles.py: the checks of tests/board/vm/check_profiles.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_profiles")
