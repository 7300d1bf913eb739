# SPDX-License-Identifier: MIT
"""`softhand status` (host/softhand/status.py format_status) shows the auto grasp's class, its cues and
targets, and says when the classifier fell back because the bend was never captured (issue 16)."""

import pytest

from softhand import status as S

pytestmark = pytest.mark.timeout(30)


def _s(obj, targets=(400, 400, 800)):
    f = {"finger": 1, "state": "FORCE", "status": "HOLDING", "duty_pct": 20.0, "contact_force_n": 0.4, "target_n": 0.4}
    return {
        "board": "sim",
        "port": "/dev/null",
        "firmware": "x",
        "protocol": 1,
        "host_protocol": 1,
        "state": "FORCE",
        "fault": None,
        "calibration": {"valid": True, "checksum": "abc", "reason": ""},
        "targets_mN": list(targets),
        "object": obj,
        "fingers": [dict(f, finger=i + 1) for i in range(3)],
    }


def test_status_text_names_the_class_and_the_nominal_bend_fallback():
    cap = {"class": "crushable", "contact_cdeg": 2210, "slope_cdeg_per_N": 540, "rise_mN": 400, "bend": "captured"}
    txt = S.format_status(_s(cap, (900, 900, 1800)))
    assert "auto grasp: class crushable, contact at 22.1 deg, slope 540 cdeg/N, targets 0.9/0.9/1.8 N" in txt
    assert "bend never captured" not in txt
    txt = S.format_status(_s(dict(cap, bend="nominal")))
    assert "targets 0.4/0.4/0.8 N; bend never captured" in txt
    assert "auto grasp: class pending" in S.format_status(_s({"class": "pending", "bend": "pending"}))
    assert "auto grasp" not in S.format_status(_s(None))  # a fixed preset: no line
