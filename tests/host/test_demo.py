# SPDX-License-Identifier: MIT
"""The demo: its metrics on synthetic logs with known answers, and a reduced end-to-end run (``--quick``)
on the virtual board (deploy with mpremote, calibrate, sweep, fit, flash, grasp, lift, rotate, release)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from softhand import demo

ROOT = Path(__file__).resolve().parents[2]


def _rec(t_ms, statuses, duty=(0, 0, 0)):
    return {
        "seq": t_ms // 10,
        "t_ms": t_ms,
        "hand_state": 1,
        "fault_code": 0,
        "fault_finger": 0,
        "preset": 0,
        "fingers": [
            {
                "state": 1,
                "status": st,
                "angle_cdeg": 0,
                "fm_mN": 0,
                "fi_mN": 0,
                "fc_mN": 0,
                "target_mN": 500,
                "duty_u16": d,
                "bend_raw": 0,
                "force_raw": 0,
                "press_raw": -1,
            }
            for st, d in zip(statuses, duty)
        ],
    }


def _truth(t, forces, duty=(0, 0, 0), obj="free"):
    return {"t": t, "force_n": list(forces), "angle_deg": [0, 0, 0], "duty_u16": list(duty), "object": obj}


def test_clock_offset_and_contact_delay_known_values():
    # the world's clock runs 2500 ms behind the board's; valves open at world t = 1.0 s
    truth = [_truth(1.0 + k * 0.005, [0, 0, 0], duty=(1000, 1000, 1000) if k else (0, 0, 0)) for k in range(400)]
    for s in truth:  # true first touch at 2.0 / 2.1 / 2.2 s world time
        s["force_n"] = [0.05 if s["t"] >= 2.0 + 0.1 * i - 1e-9 else 0.0 for i in range(3)]
    recs = [_rec(3500 + k * 10, [1, 1, 1], duty=(1000, 1000, 1000) if k else (0, 0, 0)) for k in range(200)]
    for r in recs:  # the board says CONTACT 250 / 300 / 350 ms after the touch
        w = r["t_ms"] - 2500
        r["fingers"] = [
            dict(fd, status=2 if w >= 2000 + 100 * i + 250 + 50 * i else 1) for i, fd in enumerate(r["fingers"])
        ]
    off = demo.clock_offset_ms(recs, truth)
    assert abs(off - 2505) <= 10  # first records/samples with duty on: 3510 ms vs 1.005 s
    d = demo.contact_delays_ms(recs, truth, 2500)
    assert [round(x) for x in d] == [250, 300, 350]


def test_settling_rmse_and_outcome_known_values():
    tgt = (500, 500, 1000)
    truth = []
    for k in range(1001):  # 0..5 s at 5 ms
        t = k * 0.005
        f1 = 0.5 * (1 - math.exp(-t / 0.2))  # enters 0.5 +- 0.1 at t = 0.2 ln 5 = 0.322 s
        f2 = 0.5 + (0.3 if t < 1.0 else 0.05)  # leaves the band until 1.0 s
        f3 = 1.0 + 0.2 * math.sin(2 * math.pi * t)  # never settles in +-0.1
        truth.append(_truth(t, [f1, f2, f3], obj="held"))
    st = demo.settling_ms(truth, tgt, 0.0, 5.0)
    assert abs(st[0] - 322) < 6 and abs(st[1] - 995) < 6 and st[2] is None
    # averaged over 0.2 s: the exponential enters later (0.2 ln 5 + ~0.1 s), the 1 Hz sinusoid keeps
    # 94 % of its amplitude (sinc) and stays outside the band
    sm = demo.settling_ms(truth, tgt, 0.0, 5.0, smooth_s=0.2)
    assert 380 < sm[0] < 450 and abs(sm[1] - 1000) < 210 and sm[2] is None
    r = demo.rmse_n(truth, tgt, 2.0, 5.0)
    assert r[1] == pytest.approx(0.05, abs=1e-9)
    assert r[2] == pytest.approx(0.2 / math.sqrt(2), rel=0.02)
    assert demo.outcome_of(truth, 0, 5) == "held"
    truth[500]["object"] = "deformed"
    assert demo.outcome_of(truth, 0, 5) == "deformed"
    truth[700]["object"] = "dropped"
    assert demo.outcome_of(truth, 0, 5) == "dropped"


# the bounds only catch a hang: ~130 s on an idle 2-core machine, 280 s was not enough at load average ~15
@pytest.mark.timeout(660)
@pytest.mark.xdist_group("demo")
def test_quick_demo_end_to_end(tmp_path):
    """`softhand demo --quick --json`: the real pipeline on a virtual board, with a summary that holds up."""
    out = tmp_path / "demo"
    p = subprocess.run(
        [sys.executable, "-m", "softhand", "demo", "--quick", "--json", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads(p.stdout)
    assert s["outcome"] == "held", s
    assert all(1 <= d <= 10 for d in s["degrees"]) and all(0 < t < 5 for t in s["thresholds_n"])
    assert all(q <= 0.001 for q in s["max_quantization_error_n"])
    # the world's true forces: contact seen after it happened (to within the clock alignment: one 5 ms
    # truth period plus one 10 ms telemetry period) and within a second (thesis: ~400 ms with a 2 N threshold)
    assert all(d is not None and -15 <= d < 1000 for d in s["contact_delay_ms"]), s["contact_delay_ms"]
    assert all(r is not None and r < 0.5 for r in s["rmse_true_n"]), s["rmse_true_n"]
    assert s["link"]["crc_errors"] == 0 and s["link"]["gaps"] == 0
    assert s["sweep"]["gaps"] == 0 and min(s["sweep"]["rows"].values()) > 200
    for f in s["figures"]:
        assert Path(f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any(f.endswith("grasp.png") for f in s["figures"]) and len(s["figures"]) >= 4
    assert json.loads((out / "summary.json").read_text())["outcome"] == "held"
    assert "softhand demo summary" not in p.stdout  # --json: only the JSON on stdout
