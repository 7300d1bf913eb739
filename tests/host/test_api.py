# SPDX-License-Identifier: MIT
"""Issue 17: the Python API's runnable example (examples/api_simpletest.py) runs as a user runs it,
against a simulated hand it starts itself (softhand.Hand.sim), and its recording reads back."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.xdist_group("api_example"), pytest.mark.vm]


@pytest.mark.timeout(300)
def test_api_simpletest_runs(tmp_path):
    from softhand import mcaplog

    out = tmp_path / "api.mcap"
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "api_simpletest.py"), str(out)],
        capture_output=True,
        text=True,
        timeout=280,
        cwd=tmp_path,
    )
    print("\n" + p.stdout + p.stderr[-2000:])
    assert p.returncode == 0, p.stderr
    assert "calibration valid" in p.stdout and "grasp outcome: holding" in p.stdout
    assert "released; state IDLE" in p.stdout
    d = mcaplog.read_mcap(out)
    seqs = [m["seq"] for _, m in d["messages"]["/softhand/telemetry"]]
    assert d["complete"] and len(seqs) > 50 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert "recorded %d records" % len(seqs) in p.stdout


@pytest.mark.timeout(30)
def test_api_refuses_bad_arguments_before_sending():
    import softhand
    from softhand import api

    with pytest.raises(ValueError):
        api._forces_mN([0.5, 0.5])
    with pytest.raises(ValueError):
        api._forces_mN([0.5, float("nan"), 1])
    with pytest.raises(ValueError):
        softhand.Hand(None) if not __import__("os").environ.get("SOFTHAND_PORT") else api._forces_mN([-1, 0, 0])
    assert softhand.Hand is api.Hand
