# SPDX-License-Identifier: MIT
"""pi_ff.py: ctl 2 of the force controller (issue 15), the plant-slope feedforward with its fill/vent pulse,
the PI trim, the slope re-identification and the bumpless switch back to ctl 1."""

from softhand_fw import config
from softhand_fw.pi import PI

# the layout of PI.ff (= pi_ff._FF_*, pi._FF_RM, _native_ff._FF_*: private consts, checked below on CPython)
FF = {"UFF": 0, "LK": 1, "RM": 2, "UZ": 3, "H": 4, "HNOM": 5, "TAU": 6, "KICK": 7, "KP": 8, "TI": 9, "HOLD": 10}
FF_N = 11


def check_ff_layout_is_one_in_every_module():
    from softhand_fw import pi, pi_ff

    if getattr(pi_ff, "_FF_H", None) is None:
        return  # MicroPython: private consts are not module attributes (CPython checks them)
    with open(pi.__file__.replace("pi.py", "_native_ff.py")) as f:
        src = f.read()
    for k, v in FF.items():
        assert getattr(pi_ff, "_FF_" + k) == v, k
        if hasattr(pi, "_FF_" + k):
            assert getattr(pi, "_FF_" + k) == v, k
        if ("_FF_%s = const(" % k) in src:
            assert ("_FF_%s = const(%d)" % (k, v)) in src, k
    assert pi_ff._FF_N == FF_N


def _ff(kp=0, ti=120, hold=100, h=3000, tau=60, kick=0, u_max=config.MAX_CLOSURE_U16):
    p = PI(u_max)
    p.set_ff(kp, ti, hold, h, tau, kick)
    return p


def check_ff_parameters_land_in_the_state_layout():

    p = _ff(kp=6554, ti=150, hold=20, h=1234, tau=55, kick=77)
    f = p.ff
    assert p.ctl == 2 and len(f) == FF_N
    assert (f[FF["H"]], f[FF["HNOM"]], f[FF["TAU"]], f[FF["KICK"]]) == (1234, 1234, 55, 77)
    assert (f[FF["KP"]], f[FF["TI"]], f[FF["HOLD"]]) == (6554, 150, 20)
    assert p.kp == 6554 and p.kp_hold == 6554 * 20 // 100


def check_ff_contact_step_goes_straight_to_the_model_duty():

    p = _ff(h=3000)
    p.reset(20000)
    # at contact F_c = 1 N: uz = 20000 - 3000; a 3 N target -> 20000 + 2 N * 3000 duty_u16/N at once
    assert p.update(3000, 1000) == 26000
    assert p.ff[FF["UZ"]] == 17000
    assert p.update(3000, 1000) == 26000  # no PI (kp 0): the feedforward alone, held
    # a new target moves the duty by h * (new target - filtered force): the force is still 1 N, so 2 N is
    # 1 N more than the duty now gives
    assert p.update(2000, 1000) == 26000 + 3000


def check_ff_pulse_adds_kick_percent_and_decays():
    p = _ff(h=3000, tau=10, kick=100)
    p.reset(20000)
    u0 = p.update(3000, 1000)
    # the 6000 duty step plus a pulse of 100 % of it, halved by one 5 ms step of a 10 ms decay
    assert u0 == 26000 + 3000, u0
    u = u0
    for _ in range(20):
        u = p.update(3000, 1000)
    assert u == 26000, u  # the pulse is gone


def check_ff_relearns_the_slope_when_settled():

    # a plant twice as steep in duty as the nominal model (h 6000 instead of 3000): F = (u - 17000) / 6
    p = _ff(kp=2000, ti=100, hold=50, h=3000)
    p.reset(20000)
    y = 500
    for _ in range(2000):
        u = p.update(3000, y)
        y = (u - 17000) * 1000 // 6000
    assert abs(y - 3000) <= 20, y
    assert p.quiet == 1
    # the secant through the model's zero-force duty (20000 - 0.5 N * 3000 = 18500): (35000 - 18500) / 3 N
    assert 5000 <= p.ff[FF["H"]] <= 5700, p.ff[FF["H"]]
    assert p.kp == 2000 * p.ff[FF["H"]] // 3000  # gains normalised by the identified slope


def check_ff_switch_to_ctl1_is_bumpless():
    p = _ff(kp=2000, ti=100, h=3000)
    p.reset(20000)
    for _ in range(400):
        u = p.update(3000, 3000)
    p.set_2dof(2000, 100, 50, 100)
    assert abs(p.update(3000, 3000) - u) <= 2
