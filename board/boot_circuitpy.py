# SPDX-License-Identifier: MIT
# boot.py for CircuitPython (copied to CIRCUITPY/boot.py by `softhand deploy --circuitpy PATH`).
# Runs once at power-up or hard reset, before USB starts; must return quickly.
#
# 1. Every valve pin low = valve closed = finger vented (the VQ110U is normally closed and vents its
#    outlet when off). CircuitPython resets the pins to inputs after boot.py; the 100 kOhm gate pull-down
#    (docs/wiring.md) then keeps the valves shut until code.py drives them.
# 2. Who may write the CIRCUITPY drive: by default the USB host (deploys and `softhand calibrate flash
#    --circuitpy` copy files onto it), and the board keeps calibrations it receives over serial in
#    microcontroller.nvm (softhand_fw.calstore_nvm.CalStore), so code never needs to write the drive.
#    If a file named `softhand_rw` is on the drive, the drive is remounted writable for code instead
#    (the host then sees it read-only): for a hand run standalone, without a USB host, that should keep
#    /calib.json itself current. To give the drive back to the host, delete the flag from the REPL
#    (`import os; os.remove("/softhand_rw")`) and reset, or start CircuitPython's safe mode (reset twice),
#    which skips boot.py.
try:
    import digitalio
    from softhand_fw import hal_circuitpy, profiles

    _vents = []  # kept until boot.py ends, so the pins stay driven low until CircuitPython resets them
    for _n in profiles.select()["valves"]:
        _p = digitalio.DigitalInOut(hal_circuitpy.gpio(_n))
        _p.switch_to_output(value=False)
        _vents.append(_p)
except Exception as _e:  # never keep the board from reaching code.py and the REPL
    print("boot.py: could not vent valve pins:", _e)

try:
    import os
    import storage

    if "softhand_rw" in os.listdir("/"):
        storage.remount("/", readonly=False)
        print("boot.py: CIRCUITPY writable for code (softhand_rw present), read-only to the USB host")
except Exception as _e:
    print("boot.py: remount failed:", _e)
