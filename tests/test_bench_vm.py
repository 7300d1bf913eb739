# SPDX-License-Identifier: MIT
"""The board-side benchmark code RUNS (tools/bench_vmcost.py, tools/bench_vm/*): small sizes, no figures checked.

What is checked is that each measurement produced what it claims to measure (a step count, a heap figure,
a positive instruction difference), not how good the figures are: BENCHMARKS.md judges those.
The calibration is the test suite's own (fwplant.test_calibration); the plant is the simulator's.
"""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import bench_vmcost as V  # noqa: E402

pytestmark = [pytest.mark.vm, pytest.mark.timeout(240)]


@pytest.fixture(scope="module")
def cal(tmp_path_factory):
    import fwplant
    from softhand_shared import calib

    p = tmp_path_factory.mktemp("benchcal") / "calib.json"
    p.write_text(calib.dumps(fwplant.test_calibration()))
    return p


def test_live_alloc_both_implementations(cal, tmp_path):
    live = V.run_live(cal, tmp_path, n=40, warm_steps=60, heap_lock_steps=40)
    fx, fl = live["fixed"], live["float"]
    assert fx["steps"] == fl["steps"] == 40
    assert fx["heap_locked_steps"] + (1 if fx["heap_lock_error"] else 0) >= 1
    assert fl["heap_locked_steps"] == 0  # the float baseline is never run locked
    # the instrument sees allocation when there is some: floats are heap objects on MicroPython
    assert fl["bytes_total"] > 0
    assert len(fx["codes"]) == 10 and all(isinstance(c, int) for c in fx["codes"])
    assert fx["sim_bytes"] > 0 and fx["boot_bytes"] > fx["sim_bytes"]


def test_cost_task_runs_every_stage_plain_vm(cal, tmp_path):
    codes = [2000, 1960, 1960, 3600, 3700, 3700, 600, 690, 740, 0]
    for mode, stages in (("fixed", V.STAGES_FIXED), ("float", V.STAGES_FLOAT)):
        for st in stages:
            cfg = V.base_cfg(cal, task="cost", mode=mode, stage=st, n=3, warm_steps=20, codes=codes, ns=12345)
            res, _ = V.run_vm_task(cfg, tmp_path, timeout=60, name="c_%s_%s" % (mode, st))
            assert res["stage"] == st and res["mode"] == mode and res["n"] == 3


def test_callgrind_difference(cal, tmp_path):
    live = {"codes": [2000, 1960, 1960, 3600, 3700, 3700, 600, 690, 740, 0], "ns": 12345}
    cg = V.callgrind_costs(
        cal, live, tmp_path / "cg", n=20, jobs=2, timeout=200, stages_fixed=("empty", "total"), stages_float=()
    )
    assert cg["n"] == 20
    # the empty loop costs a few instructions per iteration; its difference is within run-to-run noise
    # (a few thousand instructions: the step reads the clock), so it is only bounded here
    print("\nper step: total %.0f instructions, empty loop %.1f" % (cg["fixed"]["total"], cg["empty_per_iter"]))
    assert abs(cg["empty_per_iter"]) < 0.02 * cg["fixed"]["total"]
    assert cg["fixed"]["total"] > 50000
    assert set(cg["states"]) == {"fixed/empty", "fixed/total"}
    assert (
        len(cg["states"]["fixed/total"]) == 3
    )  # (these synthetic codes end in FAULT; make bench's live codes in FORCE)


def test_mem_task(cal, tmp_path):
    res = V.run_mem(cal, tmp_path, heapsize="512k", profile="pico", n=20, warm_steps=20)
    assert res["steps"] == 40
    assert res["boot_bytes"] > res["sim_bytes"] > 0
    assert res["live_peak_bytes"] >= res["boot_bytes"]
    assert res["cmd_peak_what"]
    json.dumps(res)
