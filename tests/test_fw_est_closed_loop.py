# SPDX-License-Identifier: MIT
"""Issue 14 on the MicroPython VM, closed loop against tests/fwplant.py with a version-2 calibration (the
"est" block: creep, hysteresis, corrected F_i, angle bands, CUSUM): the grasp holds its targets without a
fault, the thesis method is one `set est 0` / `set det 0` away (switched while holding), `status` names the
detector that fired, and a version-1 calibration loads none of it."""

import copy
import json

import pytest

from vmrun import ROOT, run_vm

pytestmark = [pytest.mark.vm, pytest.mark.timeout(300)]
FREE_CDEG = [k * 10000 // 5 for k in range(8)]  # fwplant: free angle p / 5 cdeg per Pa

SCRIPT = r"""
import json, sys
import fwplant
out = {}
def rig(path):
    r = fwplant.Rig(path)
    for f in r.plant.fingers:
        f.obj_cdeg = 3000
    return r
def hold_err(r, ms):
    worst = 0
    for _ in range(ms // 100):
        r.run_ms(100)
        for f, t in zip(r.ctl.hand.fingers, (2000, 2000, 4000)):
            worst = max(worst, abs(f.est.fc_mN - t))
    return worst
r = rig(%(v2)r)
out["estx"] = r.ctl.hand.models[0].x is not None
r.cmd("grasp 2000 2000 4000")
r.run_ms(4000)
out["states"] = [f.state for f in r.ctl.hand.fingers]
out["err_est1"] = hold_err(r, 2000)
st = json.loads(r.cmd("status").split(" ", 2)[2])
out["detector"] = [f["detector"] for f in st["fingers"]]
out["set_est2"] = r.cmd("set est 2")[:2]     # mid-hold: no touch seen, so est 2 runs as est 1 until the next
out["err_est2_mid"] = hold_err(r, 1000)
out["a_mid"] = r.ctl.hand.models[0].ext[61]   # estx._X_A: -1, not learnt
out["set_est0"] = r.cmd("set est 0")[:2]
out["err_est0"] = hold_err(r, 2000)
out["fault"] = r.ctl.hand.fault_code
r.cmd("release")
r.run_ms(1500)
r.cmd("set est 2")
r.cmd("grasp 2000 2000 4000")
r.run_ms(4000)
out["err_est2"] = hold_err(r, 2000)
out["a_est2"] = [m.ext[61] for m in r.ctl.hand.models]
out["fault_est2"] = r.ctl.hand.fault_code
r.cmd("release")
r.run_ms(1500)
r.cmd("set est 1")
r.cmd("set det 0")
r.cmd("grasp 2000 2000 4000")
r.run_ms(4000)
st = json.loads(r.cmd("status").split(" ", 2)[2])
out["detector_det0"] = [f["detector"] for f in st["fingers"]]
r1 = rig(%(v1)r)
out["v1_estx"] = r1.ctl.hand.models[0].x is not None
print("RESULT " + json.dumps(out))
"""


def _v2(cal):
    c = copy.deepcopy(cal)
    c.pop("checksum")
    c["version"] = 2
    for f in c["fingers"]:
        f["est"] = {
            "creep_q16": 1300,
            "hyst_q12": 410,
            "hyst_tau_ms": 3000,
            "internal": copy.deepcopy(f["internal"]),
            "band_cdeg": [2000, 4000, 6000],
            "band_mN": [300, 300, 300, 350],
            "cusum_k_mN": 225,
            "cusum_h_mNs": 14,
            # est 2's table: fwplant's free bend (BEND_CDEG_PER_KPA above its dead band), in cdeg at 0, 10, .. kPa
            "free_step_Pa": 10000,
            "free_cdeg": FREE_CDEG,
        }
    return c


def test_v2_calibration_closed_loop(tmp_path):
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    import fwplant
    from softhand_shared import calib

    v1 = fwplant.test_calibration()
    (tmp_path / "v1.json").write_text(calib.dumps(v1))
    (tmp_path / "v2.json").write_text(calib.dumps(calib.seal(_v2(v1))))
    out = run_vm(
        SCRIPT % {"v1": str(tmp_path / "v1.json"), "v2": str(tmp_path / "v2.json")},
        path=[ROOT / "tests"],
        heapsize="512k",
        timeout=250,
    )
    r = json.loads(out.split("RESULT ", 1)[1])
    print(r)
    assert r["estx"] and not r["v1_estx"]
    assert r["states"] == [2, 2, 2] and r["fault"] == 0, r
    # holds 2/2/4 N with either estimator; fwplant's FSR has no creep or hysteresis, so est 1 (told 2 %/decade,
    # 10 %) corrects what is not there: its worst instant in the window is allowed more (measured 371 mN)
    assert r["err_est1"] < 500 and r["err_est0"] < 300, r
    assert all(d in ("band", "cusum") for d in r["detector"]), r
    assert r["set_est0"] == "OK" and r["set_est2"] == "OK"
    # est 2 switched on mid-hold saw no touch: it leaves the FSR's estimate alone
    assert r["a_mid"] == -1 and r["err_est2_mid"] < 500, r
    # a whole grasp with est 2: the stiffness learnt on every finger, the targets held, no fault
    assert all(a > 0 for a in r["a_est2"]) and r["fault_est2"] == 0 and r["err_est2"] < 500, r
    assert r["detector_det0"] == ["threshold"] * 3, r
