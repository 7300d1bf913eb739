# SPDX-License-Identifier: MIT
"""params.py: the run-time tunables, their defaults (from config.py) and ranges."""

from softhand_fw import config
from softhand_fw.params import KEYS, Params


def check_every_key_names_an_attribute_with_a_default_in_range():
    p = Params()
    seen = set()
    for key, attr, lo, hi in KEYS:
        assert key not in seen
        seen.add(key)
        v = getattr(p, attr)
        assert lo <= v <= hi, key
        assert lo <= hi


def check_thesis_defaults():
    p = Params()
    assert p.kp_u16_per_N == config.KP_U16_PER_N == 6554
    assert p.ki_u16_per_Ns == config.KI_U16_PER_NS == 983
    assert p.ramp_step_u16 == 1311 and p.ramp_period_ms == 200  # +2 % every 200 ms (thesis 4.2)
    assert p.max_closure_u16 == config.MAX_CLOSURE_U16
    assert p.pi_bumpless == 0  # the thesis method is the default


def check_gain_ranges_keep_the_pi_products_small_ints():
    hi = dict((k, h) for k, _, _, h in KEYS)
    assert hi["kp"] * 50000 < 2**30  # kp * the largest error (pi.py)
    assert hi["ki"] == config.KI_MAX
