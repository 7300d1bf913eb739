# SPDX-License-Identifier: MIT
"""Integer PRNG shared by the plant and the world: the same seed gives the same numbers on MicroPython and CPython.

xorshift32 (Marsaglia 2003) on plain ints masked to 32 bits: every intermediate stays below 2**45, a small
int on the 63-bit unix VM, so drawing a number never allocates. ``uniform`` and ``gauss`` use only + - * /
on floats (no libm), so CPython and MicroPython agree to the last bit.
"""

MASK32 = 0xFFFFFFFF
INV32 = 1.0 / 4294967296.0


def mix_seed(*parts):
    """A non-zero 32-bit state from any ints (splitmix-like integer hash, masked at every step)."""
    h = 0x2545F491
    for p in parts:
        p = int(p) & MASK32
        h = (h ^ p) & MASK32
        h = (h * 0x045D9F3B) & MASK32
        h ^= h >> 16
        h = (h * 0x045D9F3B) & MASK32
        h ^= h >> 16
    return h or 0x9E3779B9


def xorshift32(s):
    """One xorshift32 step on a non-zero 32-bit state; returns the new state (also the output)."""
    s ^= (s << 13) & MASK32
    s ^= s >> 17
    s ^= (s << 5) & MASK32
    return s


class Rng:
    """Deterministic stream: next_u32(), random() in [0, 1), uniform(a, b), gauss(mu, sigma)."""

    def __init__(self, *seed_parts):
        self.s = mix_seed(*seed_parts)

    def next_u32(self):
        self.s = xorshift32(self.s)
        return self.s

    def random(self):
        return self.next_u32() * INV32

    def uniform(self, a, b):
        return a + (b - a) * self.random()

    def gauss(self, mu=0.0, sigma=1.0):
        # Irwin-Hall: the sum of 12 uniforms minus 6 has mean 0, variance 1 and tails to +-6 sigma. Summed
        # as integers (< 2**36, a small int) and turned into one float at the end: bit-identical on both
        # interpreters, and a couple of float objects per draw instead of dozens (MicroPython boxes every
        # float; a flood of them at set-up would fragment the heap the firmware gets).
        t = 0
        for _ in range(12):
            t += self.next_u32()
        return mu + sigma * ((t - 25769803776) * INV32)

    def gauss4(self):
        """Cheaper unit normal (sum of 4 uniforms, scaled to variance 1)."""
        t = self.next_u32() + self.next_u32() + self.next_u32() + self.next_u32()
        return (t - 8589934592) * (INV32 * 1.7320508075688772)
