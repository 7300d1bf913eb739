"""What board and host must agree on: fixed-point format, calibration schema, wire protocol.

Imported unchanged by the MicroPython firmware and the CPython host: keep it to the common subset
(no f-strings with format specs the board lacks, no typing, no dataclasses).
"""
