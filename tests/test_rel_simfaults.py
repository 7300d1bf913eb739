# SPDX-License-Identifier: MIT
"""Reliability: the simulator's own fault injection against the real firmware (issue 7 "Faults").

Headless scenarios in virtual time (softhand.scenario_runner.run_scenario: the unmodified firmware .mpy on the
MicroPython VM next to the plant; faults come from the world's event list, host lines reach the
firmware's stdin at their virtual time; telemetry at 100 Hz is decoded and kept). Three scenarios:

1. idle, uncalibrated board: open and shorted divider on each of the 9 channels (bend, FSR, pressure of
   fingers 1-3), then a noise burst (0.5 s, 300 LSB) on a bend and a pressure channel (on an unloaded FSR such a
   burst moves F_m by < 0.1 N: not reported, harmless; under load it is, see 3.), and a
   valve stuck open, one after another (the world's fault cleared and the board's ``clear`` sent between);
2. open-loop sweeps (the thesis's calibration ramp, no calibration needed): stuck ADC on a bend and on
   an FSR channel, an open FSR and a valve stuck closed, each injected before a ``sweep`` (a leak in a
   sweep is not detected: the sim's leak still bends the finger to ~60 %% of its travel and the chamber
   to ~55 %% of its normal pressure, and the firmware does not know the supply pressure; the sweep's 80 %%
   top and its vent bound it. test_leak_in_a_sweep_is_bounded checks that);
3. a calibrated hand (the scenario runner's "auto" calibration: a sweep fitted as a user would) holding
   a plastic cup: open bend divider, open FSR, noise on an FSR (no squeeze while they are detected: the
   true force is checked), a leak, a valve stuck closed, a valve stuck open. The sim's
   leak is one the PI can make up for with more duty: then the hand keeps holding (FORCE, mean F_c over the last second within 30 %% of target; duty
   bounded by max_closure, 90 %) and nothing is reported -- accepted as "HOLDS"; a leak that makes the
   target unreachable is LEAK within 20 s (diagnostics FAR_MS; shown on the test plant in test_rel_faults).

For every fault: the first telemetry record with a fault code comes within the stated bound of the
injection, the code and finger are right, an ``EV fault`` arrived, and from that record on every finger's
duty is 0 (except a valve stuck open, which the board cannot close: it is reported). Detection times are
printed. The VM gets a 512 KB heap: the subject is detection, the heap budget is test_fw_heap's.
"""

import pytest

pytestmark = [pytest.mark.vm, pytest.mark.timeout(280)]
HEAP = "512k"
CH = ["bend1", "bend2", "bend3", "force1", "force2", "force3", "pressure1", "pressure2", "pressure3"]


def _timeline(items, t0=1.0):
    """items: (label, [events at offsets], window_s, expect) -> scenario events and the expectations."""
    evs = [{"t": 0.3, "do": "host", "line": "tele 100"}]
    exp = []
    t = t0
    for label, sub, win, want in items:
        for off, ev in sub:
            e = dict(ev)
            e["t"] = round(t + off, 3)
            evs.append(e)
        exp.append({"label": label, "t": t, "end": t + win, "want": want})
        evs.append({"t": round(t + win - 0.3, 3), "do": "fault", "kind": "clear"})
        evs.append({"t": round(t + win - 0.2, 3), "do": "host", "line": "clear"})
        evs.append({"t": round(t + win - 0.15, 3), "do": "host", "line": "release"})
        t += win
    return evs, exp, t


def _run(evs, dur, calibration=None, obj="none"):
    from softhand import scenario_runner as scenario

    sc = {
        "plant_seed": 1,
        "seed": 2,
        "object": obj,
        "duration_s": dur,
        "record_telemetry": True,
        "events": evs,
        "record_truth": True,
        "truth_period_ms": 10,
    }
    if calibration is not None:
        sc["calibration"] = calibration
    r = scenario.run_scenario(sc, timeout_s=240, heapsize=HEAP)
    assert not r["error"], (r["error"], r.get("stderr"), r["console"][-10:])
    return r


def _check(r, exp, title):
    tl = r["telemetry"]["list"]
    assert tl, r["console"][-10:]
    # board time -> scenario time: the first record answers `tele 100` sent at 0.3 s
    off_ms = tl[0]["t_ms"] - 300
    faults = [e for e in r["events"] if e.get("ev") == "fault"]
    rows = []
    for x in exp:
        code, finger, bound_ms, vent = x["want"]
        t0 = x["t"] * 1000 + off_ms
        t1 = x["end"] * 1000 + off_ms - 300
        recs = [q for q in tl if t0 <= q["t_ms"] < t1]
        hit = [q for q in recs if q["fault_code"] not in (0, 6)]  # 6 = CALIB shown while uncalibrated
        if not hit and "|HOLDS" in code:
            # a leak the PI can make up for: still holding at target at the window's end, duty bounded
            tail = recs[-100:]
            for i in range(3):
                fs = [q["fingers"][i] for q in tail]
                assert all(f["state"] == 2 for f in fs), (x["label"], i, fs[-1])
                tg = fs[-1]["target_mN"]
                mean = sum(f["fc_mN"] for f in fs) / len(fs)
                assert abs(mean - tg) <= 0.3 * tg, (x["label"], "finger %d mean F_c %d vs %d" % (i + 1, mean, tg))
            assert max(max(f["duty_u16"] for f in q["fingers"]) for q in recs) <= 58982
            rows.append((x["label"], "HOLDS (compensated)", 0, -1))
            continue
        assert hit, ("%s: not detected" % x["label"], [(q["t_ms"], q["fault_code"]) for q in recs[::20]])
        q = hit[0]
        from softhand_shared import protocol as P

        got = P.FAULT_NAMES[q["fault_code"]]
        dt = q["t_ms"] - t0
        rows.append((x["label"], got, q["fault_finger"], dt))
        assert got in code.split("|"), (x["label"], got, code)
        assert finger in (0, q["fault_finger"]), (x["label"], q["fault_finger"], finger)
        assert dt <= bound_ms + 15, "%s detected after %d ms (bound %d)" % (x["label"], dt, bound_ms)
        for later in hit[1:]:
            if later["t_ms"] > q["t_ms"] + 20 and vent:
                d = [f["duty_u16"] for f in later["fingers"]]
                assert d == [0, 0, 0], ("%s: not vented" % x["label"], later["t_ms"], d)
    assert len(faults) >= len([x for x in rows if x[3] >= 0]), (len(faults), rows)
    print(
        "\n%s (%d faults, %d EV fault events, ms from injection to the first faulted record):"
        % (title, len(exp), len(faults))
    )
    for label, got, fi, dt in rows:
        print("  %-28s -> %-14s finger %d after %4d ms" % (label, got, fi, dt))
    return rows


def test_rails_noise_and_stuck_open_at_idle():
    items = []
    for i, ch in enumerate(CH):
        fi = i % 3 + 1
        kind = ch.rstrip("123")
        for what in ("open", "short"):
            if kind == "force" and what == "open":
                continue  # an open FSR reads as an unloaded one at idle: found at the next actuation
            code = "PRESSURE|ADC_RAIL" if (kind == "pressure" and what == "short") else "ADC_RAIL"
            items.append(
                ("%s %s" % (what, ch), [(0.0, {"do": "fault", "kind": what, "channel": ch})], 1.0, (code, fi, 80, True))
            )
    for ch in ("bend2", "pressure1"):  # FSR noise: under load only (test_faults_while_holding_a_cup)
        fi = int(ch[-1])
        items.append(
            (
                "noise burst %s" % ch,
                [(0.0, {"do": "fault", "kind": "noise", "channel": ch, "duration_s": 0.5, "lsb": 300})],
                1.5,
                ("NOISE", fi, 400, True),
            )
        )
    items.append(
        (
            "valve stuck open f2",
            [(0.0, {"do": "fault", "kind": "stuck_open", "finger": 2})],
            2.0,
            ("STUCK_VALVE", 2, 800, False),
        )
    )
    evs, exp, end = _timeline(items)
    r = _run(evs, end + 0.5)
    _check(r, exp, "idle faults in the simulator")


def test_stuck_inputs_leak_and_closed_valve_in_a_sweep():
    sweep = lambda f: {"do": "host", "line": "sweep %d 1" % f}  # noqa: E731
    items = [
        (
            "stuck ADC bend1",
            [(0.0, {"do": "fault", "kind": "stuck_adc", "channel": "bend1", "duration_s": 30}), (0.1, sweep(1))],
            7.0,
            ("SENSOR_STUCK|STUCK_VALVE", 1, 5500, True),
        ),
        (
            "stuck ADC force2",
            [(0.0, {"do": "fault", "kind": "stuck_adc", "channel": "force2", "duration_s": 30}), (0.1, sweep(2))],
            9.0,
            ("SENSOR_STUCK", 2, 8000, True),
        ),
        (
            "open FSR force3",
            [(0.0, {"do": "fault", "kind": "open", "channel": "force3"}), (0.1, sweep(3))],
            9.0,
            ("SENSOR_STUCK", 3, 8000, True),
        ),
        (
            "valve stuck closed f2",
            [(0.0, {"do": "fault", "kind": "stuck_closed", "finger": 2}), (0.1, sweep(2))],
            8.0,
            ("STUCK_VALVE", 2, 6500, True),
        ),
    ]
    evs, exp, end = _timeline(items)
    r = _run(evs, end + 0.5)
    _check(r, exp, "faults found by an open-loop sweep in the simulator")


def test_leak_in_a_sweep_is_bounded():
    """A leak during the open-loop sweep: the ramp stops at its 90 % top and ramps back to 0 (no fault)."""
    evs = [
        {"t": 0.3, "do": "host", "line": "tele 100"},
        {"t": 1.0, "do": "fault", "kind": "leak", "finger": 1},
        {"t": 1.1, "do": "host", "line": "sweep 1 1"},
    ]
    r = _run(evs, 22.0)  # thesis 4.3 sweep: 9 s up to 90 %, 9 s back down
    tl = r["telemetry"]["list"]
    duties = [q["fingers"][0]["duty_u16"] for q in tl]
    assert max(duties) <= 58982 and duties[-1] == 0, (max(duties), duties[-1])
    assert any(e.get("ev") == "sweep_done" for e in r["events"])
    print("\nleak in a sweep: peak duty %d (90 %% = 58982), ends vented, faults %s" % (max(duties), r["faults"]))


@pytest.fixture(scope="module")
def sim_calibration(tmp_path_factory):
    from softhand import scenario_runner as scenario
    from softhand_shared import calib

    d = tmp_path_factory.mktemp("simcal")
    obj, info = scenario.auto_calibration(
        scenario.load_scenario({"plant_seed": 1, "seed": 2}), d / "auto", heapsize=HEAP, timeout_s=200
    )
    p = d / "calib.json"
    p.write_text(calib.dumps(obj))
    return str(p)


def test_faults_while_holding_a_cup(sim_calibration):
    """Each fault 6 s after the grasp of a fresh cup (placed, grasped; holding after ~5 s)."""
    grasp = {"do": "host", "line": "grasp plastic_cup"}
    items = []
    for label, ev, win, want in (
        (
            "open bend divider bend1",
            {"do": "fault", "kind": "open", "channel": "bend1"},
            2.0,
            ("ADC_RAIL", 1, 120, True),
        ),
        ("open FSR force1", {"do": "fault", "kind": "open", "channel": "force1"}, 2.0, ("ADC_RAIL", 1, 200, True)),
        (
            "noise burst force2",
            {"do": "fault", "kind": "noise", "channel": "force2", "duration_s": 0.5, "lsb": 300},
            2.0,
            ("NOISE|FORCE_CEILING", 2, 400, True),
        ),
        ("leak f3", {"do": "fault", "kind": "leak", "finger": 3}, 24.0, ("LEAK|STUCK_VALVE|HOLDS", 3, 21000, True)),
        # the finger deflates off the cup: its unloaded FSR (> 10 MOhm) then reads at the bottom rail,
        # which is exactly what an open FSR divider reads, so ADC_RAIL is a right answer too
        (
            "valve stuck closed f1",
            {"do": "fault", "kind": "stuck_closed", "finger": 1},
            24.0,
            ("STUCK_VALVE|LEAK|ADC_RAIL", 1, 21000, True),
        ),
        (
            "valve stuck open f2",
            {"do": "fault", "kind": "stuck_open", "finger": 2},
            4.0,
            # the surge crushes the cup: F_m jumps up and back, so NOISE may be the first trip (misnamed)
            ("STUCK_VALVE|FORCE_CEILING|PRESSURE|NOISE", 2, 3500, False),
        ),
    ):
        # grasp, hold ~8 s, then the fault
        items.append((label, [(-6.0, grasp), (0.0, ev)], win, want))  # grasp, hold ~1.5 s, then the fault
    evs, exp, end = _timeline_with_lead(items, lead=6.5)
    r = _run(evs, end + 0.5, calibration=sim_calibration, obj="plastic_cup")
    _check(r, exp, "faults while holding a plastic cup in the simulator")
    # no squeeze while a fault is being detected: the true contact force in the 0.3 s after an input
    # fault stays within 15 % (+50 mN) of its peak in the second before (an open flex divider used to read
    # 360 deg, and the PI squeezed the cup for the 50 ms debounce: 0.8 -> 1.75 N, cup deformed)
    tr = r["truth"]
    for x in exp[:3]:
        before = [q["force_n"] for q in tr if x["t"] - 1.0 <= q["t"] < x["t"]]
        after = [q["force_n"] for q in tr if x["t"] <= q["t"] < x["t"] + 0.3]
        for i in range(3):
            b = max(f[i] for f in before)
            a = max(f[i] for f in after)
            assert a <= 1.15 * b + 0.05, "%s: finger %d squeezed %.2f -> %.2f N" % (x["label"], i + 1, b, a)
    print("  true force did not rise after the input faults (open bend, open FSR, FSR noise)")


def _timeline_with_lead(items, lead):
    out = []
    for label, sub, win, want in items:
        out.append((label, sub, win + lead, want, lead))
    evs = [{"t": 0.3, "do": "host", "line": "tele 100"}]
    exp = []
    t = 1.0
    for label, sub, win, want, ld in out:
        ti = t + ld  # the fault's time
        evs.append({"t": round(t, 3), "do": "place", "object": {"kind": "plastic_cup"}})  # a fresh cup
        for off, ev in sub:
            e = dict(ev)
            e["t"] = round(ti + off, 3)
            evs.append(e)
        exp.append({"label": label, "t": ti, "end": t + win, "want": want})
        evs.append({"t": round(t + win - 0.3, 3), "do": "fault", "kind": "clear"})
        evs.append({"t": round(t + win - 0.2, 3), "do": "host", "line": "clear"})
        evs.append({"t": round(t + win - 0.15, 3), "do": "host", "line": "release"})
        t += win + 1.5  # the cup is released and the fingers vent before the next grasp
    return evs, exp, t
