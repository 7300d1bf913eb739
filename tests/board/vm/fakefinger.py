# SPDX-License-Identifier: MIT
"""A finger-shaped object with the attributes limits.py and diagnostics.py read (no control behind it)."""

from softhand_shared import protocol as P


class _O:
    pass


class Finger:
    def __init__(self, state=P.STATE_IDLE):
        self.state = state
        self.target_mN = 0  # hold_tol_mN() = max(target / 10, 100) (the native check inlines it)
        self.sense = _O()
        s = self.sense
        s.bend_raw, s.force_raw, s.press_raw, s.press_Pa, s.fm_mN = 30000, 0, -1, 0, 0
        self.est = _O()
        self.est.fc_mN = 0
        self.est.fi_mN = 0
        self.valve = _O()
        self.valve.out_u16 = 0
        self.pi = _O()
        self.pi.e, self.pi.u, self.pi.u_max = 0, 0, 58982

    def hold_tol_mN(self):
        return 100
