# SPDX-License-Identifier: MIT
"""Viper (machine-code) versions of the shared hot loops, for MicroPython ports with the native emitter.

ARMv6-M (RP2040, Cortex-M0): a constant outside 0..65535 that is not an 8-bit value shifted loads from a
literal word that frozen code only finds when the function happens to be 4-byte aligned (MicroPython 1.29
aligns frozen Thumb code to 2 bytes; mpy-tool.py), so such constants are formed at run time from small ones
here (``sat``, ``gmax``, ...). tests/test_fw_native.py checks every literal of every viper function.

Imported only through ``try``: a port without viper (CircuitPython, a minimal build) refuses this module at
compile time with SyntaxError and the callers keep their pure-Python versions, which stay the reference (the
tests check both give identical results). Values stay below 2**16, so 32- and 64-bit ports agree.
Deploying as .mpy needs ``mpy-cross -march=<board arch>`` (host/softhand/deploy.py does that).
"""
import micropython

from .sensors import pressure_Pa as _pressure_Pa

_NONE = None                    # None as an object (sense's "is not None")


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
    one = 1
    sb = one << 31          # sign bit of an int32 item (a 64-bit port loads items zero-extended); formed at
    lim = (one << 30) - one  # run time (module docstring), 1 << 31 also because it is a big int on 32 bits
    m24 = (one << 24) - one
    b[0] = 0x54
    pos = 1
    i = 0
    while i < n:
        b[pos] = 0x2C
        pos += 1
        v = (int(p[i]) ^ sb) - sb
        if i == 0:
            v = v & m24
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
        nd = 2
        p10 = 100
        while nd < 10 and v >= p10:     # digit count (10**nd formed as it goes: see module docstring)
            nd += 1
            p10 = p10 * 10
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


@micropython.viper
def sense(s):
    """softhand_fw.sensing.FingerSensing.read_py (the reference) in machine code: one finger's sensing.

    ``s``: the FingerSensing. Reads the bend sensor's and the FSR's counts (in that order) and converts them
    as sensors.bend_angle_cdeg and sensors.force_mN do, with the parameters of ``s.model.par``: array('i')
    [divider_ohm, r0_ohm, r90_ohm, mN_per_uS_q8, offset_uS, ...] (ranges as in sensors.py; only the offset
    may be negative). Sets ``s.bend_raw``, ``s.force_raw``, ``s.angle_cdeg``, ``s.fm_mN``, and with a
    pressure sensor ``s.press_raw``, ``s.press_Pa`` (sensors.pressure_Pa). The same operations on the same
    values as the Python functions (so every intermediate stays within their +-2**30); identical results
    on every input (tests/test_fw_native.py). Allocation-free."""
    b = int(s.bend_in.read_u16())
    f = int(s.force_in.read_u16())
    p = ptr32(s.model.par)
    div = int(p[0])
    rmax = 1 << 28
    res = 0
    k = 0
    while k < 2:                            # sensors.resistance_ohm of the bend (k 0), then the FSR
        c = b if k == 0 else f
        if c <= 0:
            v = rmax
        elif c >= 65535:
            v = 0
        else:
            n = 65535 - c
            q = div // c
            r = div - q * c
            if q > rmax // n:
                v = rmax
            else:
                # sensors.mul_div_frac(r, n, c): base-16 long multiplication
                qq = 0
                rem = 0
                sh = 12
                while sh >= 0:
                    qq = qq << 4
                    rem = (rem << 4) + r * ((n >> sh) & 15)
                    t = rem // c
                    qq += t
                    rem = rem - t * c
                    sh -= 4
                v = q * n + qq
                if v > rmax:
                    v = rmax
        if k == 0:
            res = v
        k += 1
    # sensors.angle_cdeg(res, r0, r90)
    r0 = int(p[1])
    span = int(p[2]) - r0
    d = res - r0
    if span < 0:
        span = 0 - span
        d = 0 - d
    a = 0
    if span != 0:
        neg = d < 0
        if neg:
            d = 0 - d
        while span >= (1 << 24):
            span = span >> 1
            d = d >> 1
        if span != 0:
            lim = 18000 if neg else 36000
            if d // span >= lim // 9000:
                a = lim
            else:
                # sensors.mul_div(d, 9000, span): d = q span + r, q * 9000 + mul_div_frac(r, 9000, span)
                q = d // span
                r = d - q * span
                one = 1
                sat = (one << 30) - one             # 0x3FFFFFFF, sensors._SAT (module docstring)
                if q > 0 and q > (sat - 9000) // 9000:
                    a = sat
                else:
                    qq = 0
                    rem = 0
                    sh = 12
                    while sh >= 0:
                        qq = qq << 4
                        rem = (rem << 4) + r * ((9000 >> sh) & 15)
                        t = rem // span
                        qq += t
                        rem = rem - t * span
                        sh -= 4
                    a = q * 9000 + qq
                if a > lim:
                    a = lim
            if neg:
                a = 0 - a
    # sensors.conductance_nS(f) from the FSR's resistance v, then sensors.force_from_nS
    gmax = 32000
    gmax = gmax * 31250                     # sensors.G_MAX_NS = 10**9 (module docstring)
    if v <= 1:
        g = gmax
    else:
        g = gmax // v
    gain = int(p[3])
    sb = 1
    sb = sb << 31                           # the offset may be negative: sign-extend (64-bit ports)
    dd = g - ((int(p[4]) ^ sb) - sb) * 1000
    if dd <= 0 or gain <= 0:
        fm = 0
    else:
        fmax = 3125
        fmax = fmax << 5                    # sensors.FORCE_MAX_MN = 100000
        if dd // 256000 >= fmax // gain + 1:
            fm = fmax
        else:
            fm = ((dd >> 10) * gain + (((dd & 1023) * gain) >> 10)) // 250
            if fm > fmax:
                fm = fmax
    s.bend_raw = b
    s.force_raw = f
    s.angle_cdeg = a
    s.fm_mN = fm
    pin = s.press_in
    if pin is not _NONE:        # viper: "is None" only against an object (an instance's truth costs ~800
                                # ARMv6-M instructions: a __bool__ / __len__ lookup)
        pc = pin.read_u16()
        s.press_raw = pc
        pmax = 689
        s.press_Pa = _pressure_Pa(pc, pmax * 1000 + 476)      # sensing._PRESSURE_PMAX_PA = 689476


@micropython.viper
def estimate(e, angle: int, fm: int):
    """softhand_fw.estimation.Estimator.update_py (the reference) in machine code: median of 3 and q4 IIR of
    angle and F_m, F_i = fixedpoint.eval_poly_mN at the filtered angle (clamped to +-100 N), F_c = F_m - F_i.
    ``e``: the Estimator; its filter state ``e.st`` (array('i'), estimation._ST_*), the model's parameters
    ``e.model.par`` (estimation._P_*) and coef_q6 ``e.model.coefs_q6``. Sets ``e.angle_cdeg``, ``e.fm_mN``,
    ``e.fi_mN``, ``e.fc_mN``. Identical results (tests/test_fw_native.py)."""
    m = e.model
    s = ptr32(e.st)
    p = ptr32(m.par)
    cf = ptr32(m.coefs_q6)
    sb = 1
    sb = sb << 31                       # sign bit: a 64-bit port loads int32 items zero-extended
    f1 = (int(s[2]) ^ sb) - sb
    f2 = (int(s[3]) ^ sb) - sb
    s[3] = f1
    s[2] = fm
    g1 = (int(s[4]) ^ sb) - sb
    g2 = (int(s[5]) ^ sb) - sb
    s[5] = g1
    s[4] = angle
    if int(s[6]) == 0:                  # start the filters at the first sample
        aq = angle << 4
        fq = fm << 4
        s[3] = fm
        s[5] = angle
        s[6] = 1
    else:
        # estimation.med3 of the angles and of the forces
        x = angle
        if x > g1:
            if g1 >= g2:
                x = g1
            elif x > g2:
                x = g2
        elif x >= g2:
            pass
        elif g1 > g2:
            x = g2
        else:
            x = g1
        aq = (int(s[0]) ^ sb) - sb
        aq += ((x << 4) - aq) >> 2
        x = fm
        if x > f1:
            if f1 >= f2:
                x = f1
            elif x > f2:
                x = f2
        elif x >= f2:
            pass
        elif f1 > f2:
            x = f2
        else:
            x = f1
        fq = (int(s[1]) ^ sb) - sb
        fq += ((x << 4) - fq) >> 2
    s[0] = aq
    s[1] = fq
    a = aq >> 4
    fmf = fq >> 4
    fi = 0
    if int(p[5]):                       # a valid model: fixedpoint.eval_poly_mN(coefs, degree, a, center, half)
        deg = int(p[6])
        c = (int(p[7]) ^ sb) - sb
        half = int(p[8])
        if a >= c + half:
            d = half
        elif a <= c - half:
            d = 0 - half
        else:
            d = a - c
        hh = half >> 1
        acc = (int(cf[deg]) ^ sb) - sb
        k = deg - 1
        while k >= 0:
            q = acc // half
            acc = q * d + ((acc - q * half) * d + hh) // half + ((int(cf[k]) ^ sb) - sb)
            k -= 1
        fi = (acc + 32) >> 6
        flim = 3125
        flim = flim << 5                    # estimation.F_LIMIT_MN = 100000 (module docstring)
        if fi > flim:
            fi = flim
        elif fi < 0 - flim:
            fi = 0 - flim
    e.angle_cdeg = a
    e.fm_mN = fmf
    e.fi_mN = fi
    e.fc_mN = fmf - fi
