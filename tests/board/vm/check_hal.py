# SPDX-License-Identifier: MIT
"""hal.py: the backend chooser and the one Board built on a backend from a profile."""

import fwplant
from softhand_fw import hal, hal_machine, profiles, mux


def _board(name):
    prof = profiles.PROFILES[name]
    plant = fwplant.Plant(fwplant.PLANT_DEFAULT)
    m = fwplant.FakeMachine(plant, prof)
    return hal.Board(prof, hal_machine, m, fwplant.FakeClock(plant, m)), m, plant


def check_backend_here_is_hal_machine():
    # CPython and the unix VM both have (or fake) machine; CircuitPython is tested in test_hal_api.py
    assert hal.backend() is hal_machine and hal.circuitpython() is False


def check_pico_board_reads_through_the_mux():
    b, m, plant = _board("pico")
    assert b.hal is hal_machine and b.mux is not None
    assert all(isinstance(c, mux.MuxChannel) for c in b.bend + b.force + b.press)
    got = [c.read_u16() for c in b.bend]
    want = [f.bend_counts() for f in plant.fingers]
    assert all(abs(g - w) <= 2 for g, w in zip(got, want)), (got, want)  # +-2 counts of plant noise


def check_esp32_board_uses_native_adc_pins():
    b, m, plant = _board("esp32s3")
    assert b.mux is None
    assert all(isinstance(c, hal_machine.AnalogIn) for c in b.bend + b.force)
    assert len(b.valves) == 3 and b.button is not None and b.led is not None


def check_vent_all():
    b, m, plant = _board("pico")
    for v in b.valves:
        v.duty_u16(30000)
    assert m.duties() == [30000] * 3
    b.vent_all()
    assert m.duties() == [0, 0, 0]


def check_mux_channel_without_a_mux_is_refused():
    prof = dict(profiles.PROFILES["pico"])
    prof["adc_mux"] = None
    plant = fwplant.Plant(fwplant.PLANT_DEFAULT)
    m = fwplant.FakeMachine(plant, profiles.PROFILES["esp32s3"])
    try:
        hal.Board(prof, hal_machine, m, fwplant.FakeClock(plant, m))
    except ValueError as e:
        assert "adc_mux" in str(e)
    else:
        assert False, "accepted"
