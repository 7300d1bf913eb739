# SPDX-License-Identifier: MIT
"""The simulator-side benchmark code RUNS (tools/bench_sim.py, bench_acc.py, bench_tele.py, bench.py):
one calibration, one small run of every thesis protocol, 2 s of telemetry, and the report writer on
the accuracy section. Sizes are the smallest that exercise each code path; figures are not judged here
(BENCHMARKS.md does that), only that each measurement produced the quantity it reports.
"""

import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import bench_sim as B  # noqa: E402

# one worker runs them all (make test uses --dist loadgroup): the calibration fixture is made once
# (with test_sim_freespace, the same group)
pytestmark = [pytest.mark.vm, pytest.mark.timeout(300), pytest.mark.xdist_group("bench_sim")]


@pytest.fixture(scope="module")
def sb(simbench_plant1):
    # conftest's: plant 1 calibrated once by the workflow, shared with test_sim_freespace (same xdist group)
    return simbench_plant1


def _num(v):
    return isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v))


def test_calibration_and_accuracy(sb):
    import bench_acc

    ci = sb.cal_info[1]
    assert ci["source"] == "workflow" and ci["rows"] > 100
    # the hand's own FSR gain was measured (not the nominal constant) and compared with the plant's truth
    assert [g["finger"] for g in ci["fsr_gain"]] == [1, 2, 3]
    assert all(_num(g["calibrated_err_pct"]) and _num(g["true_mN_per_uS"]) for g in ci["fsr_gain"])
    assert [g["calibrated_mN_per_uS"] for g in ci["fsr_gain"]] != [g["nominal_mN_per_uS"] for g in ci["fsr_gain"]]
    rows = bench_acc.calibration_accuracy(sb.cals[1], sb.sweep_csv(1))
    assert [r["finger"] for r in rows] == [1, 2, 3]
    for r in rows:
        assert r["n_cdeg"] > 100 and r["bend_counts"] > 100 and r["fsr_counts"] > 100
        assert all(_num(r[k]) for k in ("fi_worst_mN", "fi_arith_worst_mN", "fm_worst_mN", "fc_worst_mN"))


def test_contact_and_free_space(sb):
    cd = B.contact_detection(sb, [(1, 2)], dur=8.0)
    assert [r["finger"] for r in cd] == [1, 2, 3]
    assert any(r["detect_s"] is not None for r in cd)  # the can is in reach: contact is seen
    fs = B.free_space(sb, [(1, 101)], 1, method=[])
    assert fs[0]["attempts"] == 1 and len(fs[0]["false"]) == 3
    assert fs[0]["virtual_s"] >= 12.0


def test_estimation_and_one_finger(sb):
    ee = B.estimation_error(sb, [(1, 12, 55.0, 2000)], hold_s=1.0)
    assert len(ee) == 3 and all(_num(r["mean_true_n"]) for r in ee)
    assert all(r["plant_seed"] == 1 and r["seed"] == 12 for r in ee)
    of = B.one_finger(sb, [(1, 21, "Kp 10 Ki 1.5", 2500)], gains={"Kp 10 Ki 1.5": B.GAINS["Kp 10 Ki 1.5"]}, dur=9.0)
    assert of[0]["detect_s"] is not None and _num(of[0]["rmse_true_from_contact_n"])


def test_three_finger_step_and_grasp(sb):
    st = B.three_finger_step(sb, 1, 31, t_change=7.0, dur=9.0)
    assert len(st["closed"]) == 3 and len(st["open"]) == 3
    assert all(len(o["duty_u16"]) == 2 for o in st["open"])
    gt = B.grasp_trials(sb, ("paper_cup",), (B.BEST_LEVEL["paper_cup"],), 1, [1], seeds=[4242])
    assert gt[0]["seed"] == 4242
    assert gt[0]["outcome"] in ("held", "dropped", "deformed", "released", "untouched")


def test_method_parameters_are_applied_and_an_unknown_key_fails_loudly(sb):
    # a known key: the firmware takes it (its reply is checked by SimBench.run) and the run goes on
    kp = B.GAINS["Kp 10 Ki 1.5"][0]
    r = sb.run(B._base(1, 5, {"kind": "none"}, 1.0, [{"t": 0.5, "do": "host", "line": "get kp"}]), method=[("kp", kp)])
    got = [h for h in r["host"] if h["line"] == "get kp"][0]["reply"]
    assert got["ok"] and got["data"] == {"kp": kp}
    # a key the firmware does not know must not be skipped silently
    with pytest.raises(RuntimeError, match="refused by the firmware"):
        sb.run(B._base(1, 5, {"kind": "none"}, 1.0, []), method=[("no_such_param", 1)])
    with pytest.raises(ValueError):
        B.parse_methods("thesis,ctl")
    assert B.parse_methods("thesis,ctl=1+est=2") == [
        ("thesis", B.METHODS["thesis"]),
        ("ctl=1+est=2", [("ctl", 1), ("est", 2)]),
    ]
    assert dict(B.METHODS["thesis"]) == {"ctl": 0, "est": 0, "det": 0}  # all thesis (issue 14)


def test_seed_plan_is_reproducible_and_changes_with_the_master_seed():
    a, b, c = B.SeedPlan(1), B.SeedPlan(1), B.SeedPlan(2)
    assert a.draw("grasps", 5) == b.draw("grasps", 5)
    assert a.draw("grasps", 5) != c.draw("grasps", 5)
    assert a.draw("grasps", 5) != a.draw("contact", 5)
    assert len(set(a.draw("grasps", 50))) == 50


def test_report_writer_and_telemetry(tmp_path):
    import bench

    out = tmp_path / "B.md"
    js = tmp_path / "B.json"
    # --calibration auto (the headless nominal-constant sweep): the workflow itself is the sb fixture's, and
    # this keeps a second real-time calibration out of the test suite's time
    assert (
        bench.main(
            [
                "--quick",
                "--only",
                "telemetry",
                "--tele-seconds",
                "1",
                "--out",
                str(out),
                "--json",
                str(js),
                "--calibration",
                "auto",
                "--workdir",
                str(tmp_path / "w"),
            ]
        )
        == 0
    )
    text = out.read_text()
    assert "## 4. Telemetry throughput" in text and "## Targets" in text and "Quick mode" in text
    assert "not measured" in text  # sections not run are marked so in the targets table
    import json

    data = json.loads(js.read_text())
    assert data["meta"]["master_seed"] == 1 and data["meta"]["commit"] and data["meta"]["plant_seeds"] == [1]
    assert data["meta"]["calibration"] == "auto"
    rows = data["results"]["telemetry"]["rows"]
    assert [r["requested_hz"] for r in rows] == [100, 1000] and all(r["records"] > 0 for r in rows)
    # measured while the hand holds the can, with the firmware's own dropped records counted
    assert all(r["all_holding"] and r["longest_record_bytes"] > 100 and r["fw_tele_dropped"] is not None for r in rows)


def test_auto_section_quick(sb):
    """Issue 16's bench section (tools/bench_auto.py) at --quick size on the fixture's calibrated hand: one
    button press per object kind plus the can lifted only; the tables and the three target rows come out."""
    import types

    import bench_auto

    ctx = types.SimpleNamespace(
        quick=True,
        args=types.SimpleNamespace(jobs=2),
        results={"targets": {}},
        simbench=lambda: sb,
        plant_seeds=lambda: [1],
    )
    md = bench_auto.section(ctx)
    rows = ctx.results["auto"]
    assert len(rows) == len(bench_auto.KINDS) + 1
    none = [g for g in rows if g["kind"] == "none"][0]
    assert none["class"] == "none" and none["outcome"] == "no_object"
    assert all(g["class"] != "no event" for g in rows)  # every press gave its EV object line
    assert set(ctx.results["targets"]) == {"auto_grasp", "auto_classify", "auto_guard"}
    assert "confusion table" in md and "| egg (want rigid) |" in md
    # the "what if" row: the can with the guard raised, one attempt per hand, kept out of the tables above
    assert [g["variant"] for g in ctx.results["auto_raised_guard"]] == ["raised"]
    assert "What if the guard were raised" in md
    # what the plant allows (ideal force control): the rotated can needs more F3 than the guard gives, the
    # lifted-only can and the other kinds less; no fixed level holds every paper cup
    b = ctx.results["auto_bound"]
    assert b["rigid"]["need_f3_n_median"] > bench_auto.CEILING_N * 0.9 and b["rigid"]["intact_within_guard"] == 0.0
    assert b["rigid_lift_only"]["need_f3_n_max"] < bench_auto.CEILING_N * 0.9
    assert b["egg"]["best_intact"] == 1.0 and b["soft"]["best_intact"] == 1.0
    assert 0.5 < b["paper_cup"]["best_intact"] < 1.0
    assert "6b. What the simulated plant allows" in md
    print(md)
