# SPDX-License-Identifier: MIT
# boot.py: runs at every reset, must return quickly. First thing: every valve pin low = valve closed =
# finger vented (the VQ110U is normally closed and vents its outlet when off), so after a power-up, a
# watchdog reset or machine.reset() no finger stays inflated, whatever main.py does next.
try:
    import machine
    from softhand_fw import profiles

    for _pin in profiles.select()["valves"]:
        machine.Pin(_pin, machine.Pin.OUT, value=0)
    del _pin
except Exception as _e:  # never keep the board from reaching the REPL
    print("boot.py: could not vent valve pins:", _e)
