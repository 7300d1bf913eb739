# SPDX-License-Identifier: MIT
"""Reliability soak in make test: 100 grasp/release cycles of the firmware on the VM (tools/soak.py; the
full 10,000 cycles run with ``make soak``). Varied objects (soft/medium/rigid, contact 10..60 deg, one in
50 without an object) and targets (presets, random per-finger forces, target changes while holding).
Checks: gc.mem_free() after collect does not drift (samples every 5 cycles), every control step ran
under heap_lock (zero allocation), no stuck grasp or release, no fault on a healthy hand. The wall-clock
step times (median under 1 ms, 90 % within the 5 ms period) are printed, not judged: a test judges no speed
(`make soak` does)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

pytestmark = [pytest.mark.vm, pytest.mark.timeout(240)]


def test_soak_short(tmp_path):
    import soak

    res = soak.run(cycles=100, seed=3, sample=5, workdir=tmp_path)
    s = res["stats"]
    m = res["mem_free"]
    print(
        "\nsoak 100 cycles: %d held (%d at target), objects soft/medium/rigid %s, %d no-object, %d steps, "
        "step us max %d hist %s, mem_free %d..%d over %d samples, %.0f s wall"
        % (
            s["held"],
            s["at_target"],
            s["objects"],
            s["no_object"],
            s["steps"],
            s["max_step_us"],
            s["step_us_hist"],
            min(m),
            max(m),
            len(m),
            res["wall_s"],
        )
    )
    assert s["cycles"] == 100 and s["held"] + s["no_object"] == 100
    assert len(m) == 20
    # heap, stuck states, faults, problems; the wall-clock step times are printed, not judged (a loaded
    # machine preempts the VM; `make soak` judges them)
    print("step-time checks (not judged here): %s" % (soak.verdict(res) or "ok"))
    assert soak.verdict(res, timing=False) == [], soak.verdict(res, timing=False)
