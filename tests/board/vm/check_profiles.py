# SPDX-License-Identifier: MIT
"""profiles.py: each board profile names every channel a Board needs; select() picks one or refuses."""

from softhand_fw import profiles


def check_profiles_are_complete():
    for name, p in profiles.PROFILES.items():
        assert p["name"] == name
        for key in ("bend", "force", "valves"):
            assert len(p[key]) == 3, (name, key)
        assert p["pressure"] is None or len(p["pressure"]) == 3
        chans = list(p["bend"]) + list(p["force"]) + list(p["pressure"] or ())
        assert len(set(chans)) == len(chans), name  # no channel used twice
        for c in chans:
            if isinstance(c, tuple):
                assert c[0] == "mux" and 0 <= c[1] <= 15 and p["adc_mux"], (name, c)
        outs = list(p["valves"]) + [p["button"], p["led"]]
        assert len(set(outs)) == len(outs), name


def check_select():
    assert profiles.select("esp32s3")["name"] == "esp32s3"
    assert profiles.select("pico") is profiles.PROFILES["pico"]
    try:
        profiles.select("arduino")
    except ValueError as e:
        assert "arduino" in str(e) and "pico" in str(e)
    else:
        assert False, "unknown profile accepted"


def check_default_without_profile_file():
    old = profiles.PROFILE_FILE
    profiles.PROFILE_FILE = "/nonexistent/softhand_profile"
    try:
        assert profiles.select()["name"] == profiles.DEFAULT_PROFILE
    finally:
        profiles.PROFILE_FILE = old
