# SPDX-License-Identifier: MIT
"""controller.py: the step, the telemetry record, events, the host link and the main loop's exit."""

import json

import rigkit
from softhand_shared import protocol as P, teledecode as TD

TMP = "/tmp"


def check_step_fills_the_telemetry_record():
    r = rigkit.rig(TMP)
    r.run_ms(100)
    t = r.ctl.tele
    assert len(t) == P.TELE_NFIELDS and r.ctl.steps == 20
    assert t[P.TH_HAND_STATE] == P.STATE_IDLE
    assert t[TD.tele_index(1, "bend_raw")] == r.ctl.hand.fingers[0].sense.bend_raw > 0


def check_boot_event_names_firmware_and_calibration():
    r = rigkit.rig(TMP)
    ev = json.loads(r.ctl.boot_event()[3:])
    assert ev["ev"] == "boot" and ev["fw"] == r.ctl.fw_version() and ev["proto"] == P.PROTOCOL_VERSION
    assert ev["board"] == "pico" and ev["calib"] is True and ev["tele_hz"] == 0


def check_tele_rate_sets_the_records_per_second():
    r = rigkit.rig(TMP)
    rigkit.ok(r.cmd("tele 100"))
    due = 0
    for _ in range(200):  # 1 s at 200 Hz
        r.step()
        if r.ctl.tele_due:
            due += 1
            r.ctl.tele_due = 0
    assert 95 <= due <= 105, due  # 100 Hz (+ the first record at once; dt as the clock measured it)


class Script:
    """hal_api Serial over a byte script; after it is read, the next read raises KeyboardInterrupt
    (as Ctrl-C would), which must end run() with every valve vented."""

    def __init__(self, data):
        self.data = data
        self.out = []
        self.dropped = 0

    def read_into(self, buf):
        if not self.data:
            raise KeyboardInterrupt
        n = min(len(buf), len(self.data))
        buf[0:n] = self.data[0:n]
        self.data = self.data[n:]
        return n

    def writable(self):
        return True

    def write(self, buf, n):
        self.out.append(bytes(buf[0:n]))
        return True


def check_run_answers_lines_and_vents_on_ctrl_c():
    r = rigkit.rig(TMP)
    rigkit.ok(r.cmd("duty 1 30000"))
    ser = Script(b"hello\nstatus\n")
    try:
        r.ctl.run(ser, watchdog=False)
    except KeyboardInterrupt:
        pass
    else:
        assert False, "run() returned"
    out = b"".join(ser.out).decode()
    assert out.startswith("EV {") and "OK hello {" in out and "OK status {" in out
    assert r.duties() == [0, 0, 0]
