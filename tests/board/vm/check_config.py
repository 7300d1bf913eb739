# SPDX-License-Identifier: MIT
"""config.py: the shared named constants agree with each other and with the thesis numbers they encode."""

from softhand_fw import config


def check_control_period():
    assert config.CONTROL_PERIOD_US == 1000 * config.CONTROL_PERIOD_MS == 5000  # 200 Hz


def check_valve_timing_follows_from_60_hz():
    assert config.PWM_PERIOD_US == (1000000 + config.PWM_FREQ_HZ // 2) // config.PWM_FREQ_HZ
    # the shortest pulse that opens the valve, as a duty: VALVE_OPEN_US of the PWM period
    assert abs(config.VALVE_MIN_DUTY_U16 - 65535 * config.VALVE_OPEN_US // config.PWM_PERIOD_US) <= 1


def check_percentages():
    # rounded to the nearest duty_u16 count
    assert config.RAMP_STEP_U16 == (65535 * 2 + 50) // 100
    assert config.MAX_CLOSURE_U16 == config.SWEEP_MAX_U16 == (65535 * 90 + 50) // 100
    assert config.KP_U16_PER_N == (65535 * 10 + 50) // 100
    assert config.KI_U16_PER_NS == (65535 * 15 + 500) // 1000


def check_int_array_is_zeroed_int32():
    a = config.int_array(7)
    assert len(a) == 7 and list(a) == [0] * 7
    a[3] = -(2**30)
    assert a[3] == -(2**30)
