# SPDX-License-Identifier: MIT
# CircuitPython has no machine module. Shadowing MicroPython's builtin one makes the firmware take its
# CircuitPython backend (hal.py's hook) exactly as on a real CircuitPython board.
raise ImportError("no module named 'machine'")
