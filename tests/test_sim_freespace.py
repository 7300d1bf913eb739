# SPDX-License-Identifier: MIT
"""Free-space approaches on the simulated hand (no object): no contact may be detected and no fault raised.

Calibrated as a user would (a free-space sweep of this hand, fitted by softhand.calibrate), then four
approaches 12.5 s apart (tools/bench_sim.free_space: `clear`, `grasp 1000 1000 2000`, the thesis ramp to max
closure, NO_OBJECT, release). The second and later approaches start 1.5 s after the previous one vented,
while the FSR still reads a few hundred mN from the full closure (hysteresis): before contact.py measured F_c
from its lowest value of the approach, that was taken for contact at 0 % duty; and before the threshold took
sigma from the noisiest bend band (fit.py), the FSR noise near full closure crossed the 0.3 N floor. A
second run re-grasps only ~0.5 s after the fingers vented (period 11 s), when the FSR still reads about
0.5 N. Checked when this was written: with fit.py's change undone the first run fails (thresholds 0.3 N: 2
false contacts, a LEAK fault); with contact.py's undone the second one fails (2 false contacts on finger 1).
make bench runs 100 approaches on 4 hands."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import bench_sim as B  # noqa: E402

# the calibration (conftest simbench_plant1: SimBench's defaults, 2 sweep cycles) is shared with test_bench_sim
pytestmark = [pytest.mark.vm, pytest.mark.timeout(400), pytest.mark.xdist_group("bench_sim")]


def test_free_space_approaches_detect_nothing(simbench_plant1):
    sb = simbench_plant1
    fs = B.free_space(sb, [(1, 101)], 4)[0]
    quick = B.free_space(sb, [(1, 101)], 4, period=11.0)[0]
    cd = B.contact_detection(sb, [(1, 2)], dur=12.0)
    th = [f["threshold_mN"] for f in sb.cals[1]["fingers"]]
    print(
        "\nthresholds %s mN; free space: %d approaches, false contacts per finger %s, NO_OBJECT %s, faults %s;"
        " rigid can: delays %s ms"
        % (
            th,
            fs["attempts"],
            fs["false"],
            fs["no_object"],
            fs["faults"],
            [None if r["delay_ms"] is None else round(r["delay_ms"]) for r in cd],
        )
    )
    assert fs["attempts"] == 4
    assert fs["false"] == [0, 0, 0] and fs["faults"] == {}
    assert fs["no_object"] == [4, 4, 4]
    print(
        "quick re-grasps: false contacts %s, NO_OBJECT %s, faults %s"
        % (quick["false"], quick["no_object"], quick["faults"])
    )
    assert quick["attempts"] == 4 and quick["false"] == [0, 0, 0] and quick["faults"] == {}
    # the thresholds did not make contact undetectable: the rigid can is found by every finger
    assert all(r["delay_ms"] is not None and r["delay_ms"] < 800 for r in cd), cd
