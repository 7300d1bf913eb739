# SPDX-License-Identifier: MIT
"""Telemetry records as the CLI and the live view read them (one place, so neither imports the other)."""

FINGER_FIELDS = ("state", "status", "angle_cdeg", "fm_mN", "fi_mN", "fc_mN", "target_mN", "duty_u16")


def finger_list(rec):
    """The 3 per-finger dicts of a record: its ``fingers`` (teledecode.decode_telemetry) or, for a recorder
    CSV row, built from the flat ``f<i>_<field>`` columns."""
    fs = rec.get("fingers")
    if fs is not None:
        return fs
    return [{f: rec["f%d_%s" % (i, f)] for f in FINGER_FIELDS} for i in (1, 2, 3)]
