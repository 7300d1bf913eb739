# SPDX-License-Identifier: MIT
"""diagnostics.py: plausibility faults the plain limits cannot see (issue 7): noise, stuck inputs, leak, valve."""

from fakefinger import Finger
from softhand_shared import protocol as P
from softhand_fw import config, diagnostics

DT = 5
CH = 21  # diagnostics' _CH slot: the channel (limits.CH_*) of the last trip (a const, folded on the board)


def _run(f, v, ms, each=None):
    for k in range(ms // DT):
        if each is not None:
            each(f, k)
        r = diagnostics.check(f, v, DT)
        if r:
            return r
    return 0


def check_quiet_idle_finger_is_fine():
    f = Finger()
    assert _run(f, diagnostics.new(), 5000) == 0


def check_reversing_bend_jumps_are_noise():
    f = Finger()
    v = diagnostics.new()

    def jump(f, k):
        f.sense.bend_raw = 20000 if k % 2 else 30000

    assert _run(f, v, 200, jump) == P.FAULT_NOISE
    assert v[CH] == 1  # bend


def check_bend_that_never_moves_in_a_ramp_is_stuck():
    f = Finger(P.STATE_APPROACH)
    f.valve.out_u16 = config.VALVE_MIN_DUTY_U16
    v = diagnostics.new()
    assert _run(f, v, 1400) == 0
    assert _run(f, v, 200) == P.FAULT_SENSOR_STUCK and v[CH] == 1


def check_no_air_at_all_blames_the_valve():
    f = Finger(P.STATE_APPROACH)
    f.valve.out_u16 = config.VALVE_MIN_DUTY_U16
    f.sense.press_raw = 6554  # a fitted pressure sensor reading ~0 Pa
    f.sense.press_Pa = 0
    v = diagnostics.new()
    assert _run(f, v, 2000) == P.FAULT_STUCK_VALVE and v[CH] == 4


def check_a_moving_ramp_is_fine():
    f = Finger(P.STATE_APPROACH)
    f.valve.out_u16 = config.VALVE_MIN_DUTY_U16

    def bend(f, k):
        f.sense.bend_raw = 30000 - 10 * k  # bending slowly (no jumps)
        f.sense.force_raw = 2 * k

    assert _run(f, diagnostics.new(), 3000, bend) == 0


def check_leak_when_saturated_short_of_target():
    f = Finger(P.STATE_FORCE)
    f.sense.force_raw = 20000
    f.valve.out_u16 = 58982
    f.pi.e, f.pi.u = 2000, f.pi.u_max
    v = diagnostics.new()
    assert _run(f, v, 2900) == 0
    assert _run(f, v, 200) == P.FAULT_LEAK


def check_a_state_change_restarts_the_checks():
    f = Finger(P.STATE_APPROACH)
    f.valve.out_u16 = config.VALVE_MIN_DUTY_U16
    v = diagnostics.new()
    assert _run(f, v, 1400) == 0
    f.state = P.STATE_SWEEP  # new ramp: the valve-open time starts again
    assert _run(f, v, 1400) == 0
