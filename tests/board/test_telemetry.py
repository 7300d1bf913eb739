# SPDX-License-Identifier: MIT
"""telemetry.py: one record per step into protocol.TELE_NFIELDS ints, in the DESIGN's layout.

Tests board/softhand_fw/telemetry.py: the checks of tests/board/vm/check_telemetry.py, each on CPython, and all of
them on the real MicroPython VM in one process (dual.py).
"""

import dual

test_cpython, test_vm = dual.tests("check_telemetry")
