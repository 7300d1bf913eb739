# SPDX-License-Identifier: MIT
"""The firmware on a 32-bit ARM MicroPython (issue 13): QEMU's Cortex-M0 (ARMv6-M, the RP2040's instruction
set) running MicroPython's qemu port with the firmware frozen in (tools/arm/build.py, ``make arm``).

On this VM small ints end at +-2**30: a value beyond is a heap int, so under micropython.heap_lock() it
raises MemoryError. That makes the lock test also the 32-bit range test, with no instrumentation:

- 10,000 whole-hand steps (step + telemetry line) under heap_lock through every finger state, on the pico
  profile (mux) against fwplant's plant; the plant and its ADC codes are computed outside the lock
  (armbench.Sampled: the test plant is not 32-bit-safe, the firmware must be);
- a fuzz of the whole step with extreme gains and limits and any count on any channel, under the lock;
- the heap: gc.mem_alloc() after boot and at the peak of commands, a live grasp and a calibration upload +
  commit (calstore's atomic write on littlefs in RAM), within the 128 KB the firmware must fit in;
- a closed-loop grasp against the plant: contact, force held near target, release vents.

Skips (with the reason) when arm-none-eabi-gcc, qemu-system-arm or the MicroPython source is missing
(Debian: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm; MICROPY_SRC points at
a checkout or the tarball, default ../shared/vendor/). The build is made once per session (cached outside
the checkout, tools/arm/build.py default_out(), so a fresh clone re-freezes and links only); the group runs on one xdist worker. QEMU runs without -icount here (faster;
no test judges time).
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT / "tools", ROOT / "tools" / "arm"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import bench_arm  # noqa: E402
import build as arm_build  # noqa: E402
import qemu  # noqa: E402

pytestmark = [pytest.mark.arm, pytest.mark.xdist_group("arm")]
BUDGET_BYTES = 128 * 1024


@pytest.fixture(scope="session")
def arm_fw():
    why = arm_build.missing()
    if why:
        pytest.skip("ARM reference build not possible: " + why)
    return arm_build.build()


@pytest.fixture(scope="session")
def cal():
    return bench_arm.calib_text()


@pytest.fixture(scope="session")
def cal_v2():
    """A version-2 calibration shaped like the workflow's (test_fw_heap.v2_calibration): estx and the
    _native_est kernels run in the step (issue 14)."""
    import json
    from softhand_shared import calib
    from test_fw_heap import v2_calibration

    return calib.dumps(v2_calibration(json.loads(bench_arm.calib_text())))


def run(info, cal, code, timeout):
    out = qemu.run(info, bench_arm.prelude(info, cal) + code, timeout=timeout, icount_shift=None)
    return bench_arm._arm_json(out)


@pytest.mark.timeout(300)
def test_small_int_end_is_a_heap_int(arm_fw, cal):
    """The detector itself: on this build 2**30 - 1 is a small int, 2**30 allocates (MemoryError locked)."""
    r = run(
        arm_fw,
        cal,
        r"""
import sys
res = {}
a = 1 << 29
def under_lock(fn):
    micropython.heap_lock()
    try:
        fn()
        return "ok"
    except MemoryError:
        return "MemoryError"
    finally:
        micropython.heap_unlock()
res["max_small"] = under_lock(lambda: a + (a - 1))
res["min_small"] = under_lock(lambda: -a - a)
res["past_max"] = under_lock(lambda: a + a)
res["past_min"] = under_lock(lambda: -a - a - 1)
res["maxsize"] = sys.maxsize
print("ARM " + json.dumps(res))
""",
        120,
    )
    print("ARM small ints:", r)
    assert r == {
        "max_small": "ok",
        "min_small": "ok",
        "past_max": "MemoryError",
        "past_min": "MemoryError",
        "maxsize": 2**31 - 1,
    }


def _alloc_phases(grasp_only=False):
    """test_fw_alloc's scenario (its phases, object changes, fault and button schedule), shared so the
    two VMs run the same one; here phase() locks the firmware only (see armbench.locked_steps).
    ``grasp_only``: its first part, grasp, two targets, both force controllers, release (5,100 steps)."""
    import test_fw_alloc

    src = test_fw_alloc.SCRIPT
    a = src.index('phase(b"grasp plastic_cup"')
    end = 'phase(b"release", 300)' if grasp_only else "phase(None, 2000)"
    b = src.index(end, a) + len(end)
    # test_fw_alloc's SCRIPT is %-formatted there ("%%d" stands for "%d"); here it is pasted in as it is
    return (
        "for f in plant.fingers:\n    f.obj_cdeg = 3000\n"
        + src[a:b].replace("clk.us", "rig.clk.us").replace("%%", "%")
        + "\n"
    )


ALLOC = r"""
rig = armbench.Rig("/calib.json", "pico", True)
smp = armbench.Sampled(rig.m)
ctl = rig.ctl
plant = rig.plant
fingers = rig.fingers
seen_st = bytearray(8)
seen_ss = bytearray(8)
def watch():
    for i in range(3):
        seen_st[fingers[i].state] = 1
        seen_ss[fingers[i].status] = 1
locked = 0
assert ctl.handle_line(b"set est 2").startswith(b"OK")   # issue 14: with a v2 calibration the pressure fusion runs
def phase(cmd, n):
    global locked
    if cmd:
        r = ctl.handle_line(cmd)
        assert r.startswith(b"OK"), r
    ctl.drain_events()
    gc.collect()
    locked += armbench.locked_steps(rig, smp, n, watch)
%s
print("ARM " + json.dumps({"locked_steps": locked, "states": [k for k in range(8) if seen_st[k]],
                           "statuses": [k for k in range(8) if seen_ss[k]], "presses": ctl.button.presses,
                           "preset": ctl.hand.preset_idx, "steps": ctl.steps}))
"""


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("version", [1, 2])
def test_10000_steps_allocate_nothing_on_32bit(arm_fw, cal, cal_v2, version):
    # one long run is enough for what does not depend on the calibration (free space, sweep, manual duty,
    # fault, button): version 2's, the superset (estx and the _native_est kernels in the step); version 1
    # (no "est" block) runs the grasp and force-control part, where the two calibrations' numbers differ
    if version == 1:
        r = run(arm_fw, cal, ALLOC.replace("%s", _alloc_phases(grasp_only=True)), 1100)
        print("ARM heap_lock run (grasp part):", r)
        assert r["locked_steps"] >= 5000 and r["steps"] >= 5000
        assert {0, 1, 2, 3} <= set(r["states"])  # IDLE, APPROACH, FORCE, RELEASE
        return
    r = run(arm_fw, cal_v2, ALLOC.replace("%s", _alloc_phases()), 1100)
    print("ARM heap_lock run:", r)
    assert r["locked_steps"] >= 10000 and r["steps"] >= 10000
    assert {0, 1, 2, 3, 4, 5, 6} <= set(r["states"])
    assert {1, 2, 3, 4, 6} <= set(r["statuses"])
    assert r["presses"] == 2  # the bouncy press counted once, plus the long press
    assert r["preset"] == 1  # long press advanced plastic_cup -> paper_cup


FUZZ = r"""
rig = armbench.Rig("/calib.json", "esp32s3", True)
smp = armbench.Sampled(rig.m)
ctl = rig.ctl
plant = rig.plant
for c in (b"set kp 20000", b"set ki 10000", b"set ceiling 50000", b"set max_duty 65535",
          b"set max_closure 65535", b"set max_inflate_ms 600000", b"set max_pressure 500000", b"set est 2"):
    r = ctl.handle_line(c)
    assert r.startswith(b"OK"), (c, r)
X = [12345]
def rnd(n):        # a 16-bit LCG: small ints only
    X[0] = (X[0] * 75 + 74) % 65537
    return X[0] % n
PICK_B = (-1, -2, 0, 65535, 1, 65534)     # -2: a random count
PICK_F = (-1, -2, 0, 65535, 65534)
PICK_P = (-1, -2, 0, 65535)
CMDS = (b"grasp 1000 20000 30000", b"sweep all 2", b"duty 2 65535", b"release")
def pick(t):
    v = t[rnd(len(t))]
    return rnd(65536) if v == -2 else v
def watch():
    for f in plant.fingers:
        f.bend_override = pick(PICK_B)
        f.force_override = pick(PICK_F)
        f.press_override = pick(PICK_P)
    plant.button_level = 0 if rnd(4) == 0 else 1
ctl.handle_line(b"grasp 1000 20000 30000")
n = 0
for k in range(10):
    ctl.handle_line(b"clear")
    ctl.handle_line(CMDS[k % 4])
    ctl.drain_events()
    gc.collect()
    n += armbench.locked_steps(rig, smp, 300, watch)
print("ARM " + json.dumps({"locked_steps": n, "states": rig.states()}))
"""


@pytest.mark.timeout(900)
@pytest.mark.parametrize("version", [1, 2])
def test_whole_step_fuzz_stays_small_int(arm_fw, cal, cal_v2, version):
    """Any count on any channel with the largest gains and limits: no allocation, so no value past +-2**30."""
    r = run(arm_fw, cal if version == 1 else cal_v2, FUZZ, 800)
    print("ARM fuzz:", r)
    assert r["locked_steps"] == 3000


@pytest.mark.timeout(600)
def test_heap_after_boot_and_peak_with_calibration_commit(arm_fw, cal):
    r = bench_arm.run_mem(arm_fw, cal, warm=400, timeout=500, icount_shift=None)
    print(
        "ARM heap (bytes above the test plant): boot %d, peak %d at %s, before upload %d, free %d"
        % (r["boot_bytes"], r["peak_bytes"], r["peak_what"], r["peak_run_bytes"], r["free_bytes"])
    )
    assert r["commit"].startswith("OK calib"), r
    assert r["calib_source"] == "main"
    assert {"calib.json", "calib.json.bak", "calib.json.good"} <= set(r["files"])
    assert 0 < r["boot_bytes"] <= r["peak_run_bytes"] <= r["peak_bytes"] < BUDGET_BYTES


GRASP = r"""
rig = armbench.Rig("/calib.json", "pico", True)
plant = rig.plant
for f in plant.fingers:
    f.obj_cdeg = 3000
R = {"reply": rig.cmd(b"grasp 2000 2000 4000").decode()[:2]}
rig.live(1600, collect_every=100, tele=True)        # 8 s
R["states"] = rig.states()
R["statuses"] = [f.status for f in rig.fingers]
R["targets"] = [f.target_mN for f in rig.fingers]
R["true_fc"] = [f.fc_mN for f in plant.fingers]
R["est_fc"] = [f.est.fc_mN for f in rig.fingers]
rig.cmd(b"release")
rig.live(300, collect_every=100)
R["after_release"] = rig.states()
R["duties"] = rig.m.duties()
print("ARM " + json.dumps(R))
"""


@pytest.mark.timeout(600)
def test_closed_loop_grasp_on_32bit(arm_fw, cal):
    r = run(arm_fw, cal, GRASP, 500)
    print("ARM grasp:", r)
    assert r["reply"] == "OK"
    assert r["states"] == [2, 2, 2]  # FORCE: contact detected on every finger
    assert r["statuses"][:2] == [3, 3]  # HOLDING
    for tgt, fc in zip(r["targets"], r["true_fc"]):
        assert abs(fc - tgt) <= 0.2 * tgt, r  # the plant's true force near the target
    assert r["after_release"] == [0, 0, 0] and r["duties"] == [0, 0, 0]


@pytest.mark.timeout(60)
def test_missing_source_or_tools_named():
    why = arm_build.missing("/nonexistent/micropython.tar.gz")
    assert why is not None and ("MICROPY_SRC" in why or "apt-get install" in why)


@pytest.mark.timeout(120)
def test_board_manifest_freezes_every_firmware_module(arm_fw):
    """board/manifest.py, read by MicroPython's own manifest tool (as a port's build does), freezes every
    module of softhand_fw and softhand_shared under its import name."""
    sys.path.insert(0, str(Path(arm_fw["mp_tree"]) / "tools"))
    try:
        import manifestfile
    finally:
        sys.path.pop(0)
    m = manifestfile.ManifestFile(
        manifestfile.MODE_FREEZE,
        {
            "MPY_DIR": arm_fw["mp_tree"],
            "PORT_DIR": arm_fw["mp_tree"] + "/ports/qemu",
            "BOARD_DIR": "",
            "MPY_LIB_DIR": "",
        },
    )
    m.execute(str(ROOT / "board" / "manifest.py"))
    frozen = {r.target_path for r in m.files()}
    want = {"softhand_fw/" + p.name for p in (ROOT / "board" / "softhand_fw").glob("*.py")}
    want |= {"softhand_shared/" + p.name for p in (ROOT / "shared" / "softhand_shared").glob("*.py")}
    assert frozen == want


@pytest.mark.timeout(120)
def test_build_cache_key_follows_frozen_sources(arm_fw, tmp_path):
    """Same sources -> same build (reused); one changed frozen byte -> a different key (a rebuild)."""
    import shutil

    assert arm_build.build()["key"] == arm_fw["key"]
    src_id = arm_fw["src_id"]
    for d in ("board", "shared"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    k0 = arm_build.cache_keys(tmp_path, src_id)
    p = tmp_path / "board" / "softhand_fw" / "pi.py"
    p.write_text(p.read_text() + "\n# changed\n")
    k1 = arm_build.cache_keys(tmp_path, src_id)
    assert k1[0] == k0[0] and k1[1] != k0[1]  # same objects, new firmware


@pytest.mark.timeout(600)
def test_bench_arm_runs_at_quick_size(arm_fw):
    """tools/bench_arm.py's code paths at small sizes (the figures are the bench's, not judged here)."""
    fig, md = bench_arm.measure(quick=True, overrun_seconds=1.0, log=print)
    print(md)
    c = fig["cost"]
    assert 2 * 1000 > c["instr_per_tick"] > 500  # QEMU's clock: measured, not assumed
    ins = c["instr"]
    assert 0 < ins["sensing"] and 0 < ins["estimation"] and 0 < ins["control"] and 0 < ins["encode"]
    assert ins["step"] < ins["total"]
    assert c["states"] == [2, 2, 2] and fig["cost_issue"]["states"] == [2, 2, 1]
    assert fig["memory"]["boot_bytes"] > 0 and fig["overruns"]["steps"] > 0
    assert "| **whole-hand step** |" in md and "overruns" in md
