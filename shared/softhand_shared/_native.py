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


@micropython.viper
def tele_encode(buf, vals, n: int, d2, table) -> int:
    """protocol.TelemetryEncoder.encode_py in machine code: the record ``T,v0,...*XXXX\\n`` of the first n
    items of array('i') ``vals`` into bytearray ``buf``; -> its length. ``d2``: protocol._D2 (two digits per
    value 0..99), ``table``: the CRC table. Same bytes as encode_py for every input (tests/test_shared_vm.py);
    every intermediate is a clamped value below 2**30, so 32- and 64-bit ports agree. Allocation-free."""
    b = ptr8(buf)
    p = ptr32(vals)
    d = ptr8(d2)
    t = ptr16(table)
    sb = 1
    sb = sb << 31           # sign bit of an int32 item (a 64-bit port loads items zero-extended); formed at
    lim = 0x3FFFFFFF        # run time: a folded 1 << 31 constant is a big-int object on a 32-bit port
    b[0] = 0x54
    pos = 1
    i = 0
    while i < n:
        b[pos] = 0x2C
        pos += 1
        v = (int(p[i]) ^ sb) - sb
        if i == 0:
            v = v & 0xFFFFFF
        elif v > lim:
            v = lim
        elif v < 0 - lim:
            v = 0 - lim
        i += 1
        if v < 0:
            b[pos] = 0x2D
            pos += 1
            v = 0 - v
        if v < 10:
            b[pos] = 0x30 + v
            pos += 1
            continue
        if v < 100:
            nd = 2
        elif v < 10000:
            nd = 3 if v < 1000 else 4
        elif v < 1000000:
            nd = 5 if v < 100000 else 6
        elif v < 100000000:
            nd = 7 if v < 10000000 else 8
        else:
            nd = 9 if v < 1000000000 else 10
        j = pos + nd - 1
        pos += nd
        while v >= 10000:
            q = v // 10000          # one library division per 4 digits, then exact multiply-shifts
            r = v - q * 10000
            v = q
            h = (r * 5243) >> 19    # r // 100 for r < 10000
            r = (r - h * 100) << 1
            b[j] = d[r + 1]
            b[j - 1] = d[r]
            r = h << 1
            b[j - 2] = d[r + 1]
            b[j - 3] = d[r]
            j -= 4
        if v >= 100:
            h = (v * 5243) >> 19
            r = (v - h * 100) << 1
            b[j] = d[r + 1]
            b[j - 1] = d[r]
            j -= 2
            v = h
        if v >= 10:
            r = v << 1
            b[j] = d[r + 1]
            b[j - 1] = d[r]
        else:
            b[j] = 0x30 + v
    crc = 0xFFFF
    k = 0
    while k < pos:
        crc = ((crc << 8) & 0xFF00) ^ t[((crc >> 8) ^ b[k]) & 0xFF]
        k += 1
    b[pos] = 0x2A
    h = crc >> 12
    b[pos + 1] = h + (0x30 if h < 10 else 0x37)
    h = (crc >> 8) & 15
    b[pos + 2] = h + (0x30 if h < 10 else 0x37)
    h = (crc >> 4) & 15
    b[pos + 3] = h + (0x30 if h < 10 else 0x37)
    h = crc & 15
    b[pos + 4] = h + (0x30 if h < 10 else 0x37)
    b[pos + 5] = 0x0A
    return pos + 6
