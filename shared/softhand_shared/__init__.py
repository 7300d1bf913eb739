# SPDX-License-Identifier: MIT
"""What board and host must agree on: fixed-point format, calibration schema, wire protocol.

Imported unchanged by the MicroPython firmware and the CPython host: keep it to the common subset
(no f-strings with format specs the board lacks, no typing, no dataclasses).
"""

# ``const`` for every module of board/ and shared/ (``from softhand_shared import const``), written once.
# MicroPython's compiler folds ``X = const(<int>)`` at compile time whatever the name was imported from
# (checked on the VM: tests/shared/test_const.py; ``_X`` constants are not even stored), so the import
# form does not matter to it; CPython (tests, host tools) gets the identity function.
try:
    from micropython import const
except ImportError:  # CPython
    def const(v):
        return v
