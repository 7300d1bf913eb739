# SPDX-License-Identifier: MIT
"""pi_ff.py: ctl 2, feedforward + PI trim (issue 15), reached through pi.PI with ``set_ff``.

Tests board/softhand_fw/pi_ff.py: the checks of tests/board/vm/check_pi_ff.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py). Its viper twin (_native_ff.py) is proven
bit-identical with this reference in tests/test_fw_native_ctl.py.
"""

import dual

test_cpython, test_vm = dual.tests("check_pi_ff")
