# SPDX-License-Identifier: MIT
"""limits.py: the plain limits that trip a fault (ADC rail, pressure, force ceiling, inflation time, max duty)."""

from fakefinger import Finger
from softhand_shared import protocol as P
from softhand_fw.limits import CH_NAMES, Limits
from softhand_fw.params import Params

DT = 5


def _run(lim, f, ms):
    for _ in range(ms // DT):
        r = lim.check_inputs(f, DT)
        if r:
            return r
    return 0


def check_nothing_trips_on_a_healthy_finger():
    f = Finger(P.STATE_FORCE)
    f.est.fc_mN = 1000
    assert _run(Limits(Params()), f, 5000) == 0


def check_bend_at_a_rail_trips_after_50_ms():
    lim = Limits(Params())
    f = Finger()
    f.sense.bend_raw = 65535
    assert _run(lim, f, 45) == 0
    assert _run(lim, f, 10) == P.FAULT_ADC_RAIL and CH_NAMES[lim.channel] == "bend"


def check_a_short_rail_glitch_decays():
    lim = Limits(Params())
    f = Finger()
    for _ in range(20):  # 20 ms on the rail, 30 ms off, repeated: never 50 ms net
        f.sense.bend_raw = 0
        assert _run(lim, f, 20) == 0
        f.sense.bend_raw = 30000
        assert _run(lim, f, 30) == 0


def check_force_ceiling_only_under_closed_loop():
    p = Params()
    f = Finger(P.STATE_SWEEP)  # no model yet in a sweep: F_c means nothing
    f.est.fc_mN = p.ceiling_mN + 1
    assert _run(Limits(p), f, 100) == 0
    f.state = P.STATE_FORCE
    lim = Limits(p)
    assert _run(lim, f, 15) == P.FAULT_FORCE_CEILING and CH_NAMES[lim.channel] == "force"


def check_pressure_limit():
    p = Params()
    f = Finger()
    f.sense.press_raw = 40000
    f.sense.press_Pa = p.max_pressure_Pa + 1
    lim = Limits(p)
    assert lim.check_inputs(f, DT) == 0 and lim.check_inputs(f, DT) == 0
    assert lim.check_inputs(f, DT) == P.FAULT_PRESSURE


def check_inflation_time_open_loop_only():
    p = Params()
    p.max_inflate_ms = 1000
    f = Finger(P.STATE_FORCE)  # holding for minutes is the point
    f.valve.out_u16 = 30000
    assert _run(Limits(p), f, 5000) == 0
    f.state = P.STATE_APPROACH
    lim = Limits(p)
    assert _run(lim, f, 1000) == 0
    assert _run(lim, f, 10) == P.FAULT_INFLATION_TIME and CH_NAMES[lim.channel] == "valve"


def check_max_duty_is_the_last_check():
    p = Params()
    lim = Limits(p)
    f = Finger()
    assert lim.check_output(f, p.max_duty_u16) == 0
    assert lim.check_output(f, p.max_duty_u16 + 1) == P.FAULT_MAX_DUTY
