"""Viper (machine-code) versions of the shared hot loops, for MicroPython ports with the native emitter.

Imported only through ``try``: a port without viper (CircuitPython, a minimal build) refuses this module at
compile time with SyntaxError and the callers keep their pure-Python versions, which stay the reference (the
tests check both give identical results). Values stay below 2**16, so 32- and 64-bit ports agree.
Deploying as .mpy needs ``mpy-cross -march=<board arch>`` (host/softhand/deploy.py does that).
"""
import micropython


@micropython.viper
def crc16_ccitt(buf, n: int, crc: int, table) -> int:
    """CRC-16/CCITT-FALSE register ``crc`` updated with buf[0:n]; ``table`` is the 256-entry array('H').
    About 15x the pure-Python speed; allocation-free."""
    p = ptr8(buf)
    t = ptr16(table)
    i = 0
    while i < n:
        crc = ((crc << 8) & 0xFF00) ^ t[((crc >> 8) ^ p[i]) & 0xFF]
        i += 1
    return crc
