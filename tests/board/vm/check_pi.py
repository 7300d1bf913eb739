# SPDX-License-Identifier: MIT
"""pi.py: the PI on the contact-force error (thesis eq. 3.15) in duty_u16, with its clamps and anti-windup."""

from softhand_fw import config
from softhand_fw.pi import PI

STEPS_PER_S = 1000000 // config.CONTROL_PERIOD_US


def _thesis(kp, ki, u_max=config.MAX_CLOSURE_U16):
    """The thesis parameterisation (param ctl 0) with these gains."""
    p = PI(u_max)
    p.set_thesis(kp, ki)
    return p


def check_thesis_gains_are_the_defaults():
    p = PI()
    assert p.ctl == 0 and p.kp == 6554  # 10 %/N of 65535
    assert p.ki_step == 1288  # 1.5 %/(N s) = 983 duty_u16/(N s), per 5 ms step in Q18
    assert p.u_max == config.MAX_CLOSURE_U16


def check_proportional_part_is_kp_per_newton():
    p = _thesis(6554, 0)
    p.reset(0)
    assert p.update(1000, 0) == 6554  # 1 N of error -> Kp
    assert p.update(1500, 1000) == 3277  # 0.5 N -> Kp / 2
    assert p.e == 500


def check_integral_is_ki_per_newton_second():
    p = _thesis(0, 983)
    p.reset(0)
    u = 0
    for _ in range(STEPS_PER_S):  # 1 N for 1 s
        u = p.update(1000, 0)
    assert abs(u - 983) <= 983 // 100, u  # within the 0.04 % gain quantisation and Q10 rounding


def check_output_is_clamped_to_0_and_u_max():
    p = _thesis(20000, 0, u_max=40000)
    p.reset(0)
    assert p.update(10000, 0) == 40000
    assert p.update(0, 10000) == 0
    p.reset(99999)
    assert p.u == 40000 and p.i_q10 == 40000 << 10
    p.reset(-5)
    assert p.u == 0 and p.i_q10 == 0


def check_error_is_clamped_to_50_N():
    p = _thesis(1000, 0, u_max=65535)
    p.reset(0)
    assert p.update(200000, 0) == 50000  # 50 N * 1000 u16/N
    assert p.e == 50000


def check_conditional_integration_stops_windup():
    p = _thesis(0, 983, u_max=20000)
    p.reset(20000)
    for _ in range(10 * STEPS_PER_S):  # saturated high, error still positive
        p.update(5000, 0)
    assert p.i_q10 == 20000 << 10  # the integrator did not run away above u_max
    u = p.update(0, 1000)  # the error reverses: the output leaves saturation at once
    assert u < 20000


# one step's integral at 1 N: Ki * 1 N * 5 ms = 983 * 0.005 = 4.9 duty_u16
ONE_STEP_I = 983 * config.CONTROL_PERIOD_US // 1000000


def check_thesis_reset_adds_the_proportional_kick():
    p = PI()
    p.reset(20000)
    u = p.update(1000, 0)
    assert 20000 + 6554 <= u <= 20000 + 6554 + ONE_STEP_I + 1, u


def check_bumpless_reset_starts_at_u0():
    p = PI()
    p.reset_bumpless(20000, 1000, 0)
    u = p.update(1000, 0)
    assert 20000 <= u <= 20000 + ONE_STEP_I + 1, u


def check_set_gains_takes_effect():
    p = PI()
    p.reset(0)
    p.set_thesis(3277, 0)
    assert p.update(1000, 0) == 3277
    assert p.ki_step == 0
