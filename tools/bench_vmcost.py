# SPDX-License-Identifier: MIT
"""Board-side benchmarks on the real MicroPython VM: instruction counts, allocation, heap (tools/bench.py).

- ``run_live(...)``: bench_vm/ctlbench.py task "live" (the simulator's plant running, a grasp held):
  bytes allocated per control step (fixed point and the float baseline), a heap_lock() run, and the
  plant's ADC state at the hold for the instruction counts.
- ``callgrind_costs(...)``: bench_vm/ctlbench.py task "cost" under ``valgrind --tool=callgrind
  --toggle-collect=micropython_unix_main`` (micropython-notes.md: the VM is run as ``python -c "import
  micropython_run; micropython_run.run_main([...])"``; counts are exactly repeatable with a pinned
  environment and working directory, so both are fixed here). Each stage runs for n and 2n iterations;
  the difference cancels start-up, imports and the warm-up, and the same difference of the "empty"
  loop is subtracted, so a figure is instructions per control step of that stage alone.
- ``run_mem(...)``: task "mem": heap after boot and the peak during a simulated grasp.

Every function returns plain dicts; tools/bench.py formats them.
"""

import json
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH_VM = ROOT / "tools" / "bench_vm"
SIMVM = ROOT / "host" / "softhand_sim" / "vm"
BOARD = ROOT / "board"
SHARED = ROOT / "shared"
PY = sys.executable
MICROPYTHON = str(Path(PY).with_name("micropython"))
VALGRIND = shutil.which("valgrind") or "/usr/bin/valgrind"

STAGES_FIXED = ("empty", "adc", "sensing", "estimation", "control", "stubs", "fill", "encode", "step", "total")
STAGES_FLOAT = ("sensing", "estimation", "control", "stubs", "fill", "step", "total")


REPO_BOARD_SRC = BOARD  # where the simulator's world reads profiles.py (source) from
SIMVM_MPY = None  # the simulator's .mpy cache (softhand_sim.vmproc.mpy_cache()), if the caller sets it


def micropypath():
    parts = [BENCH_VM] + ([SIMVM_MPY] if SIMVM_MPY else []) + [SIMVM, BOARD, SHARED]
    return ":".join(str(p) for p in parts) + ":.frozen"


def pinned_env():
    """A fixed environment (callgrind counts shift with the environment's size)."""
    return {
        "PATH": "/usr/bin:/bin",
        "LANG": "C",
        "HOME": "/nonexistent",
        "MICROPYPATH": micropypath(),
        "PYTHONHASHSEED": "0",
    }


def _bench_json(stdout):
    for line in stdout.splitlines():
        if line.startswith("BENCH "):
            return json.loads(line[6:])
    return None


def run_vm_task(cfg, workdir, heapsize="512k", timeout=300, name="cfg"):
    """Run ctlbench.py with ``cfg`` on the plain VM; returns (result dict, stdout)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    cp = workdir / (name + ".json")
    cp.write_text(json.dumps(cfg, sort_keys=True))
    p = subprocess.run(
        [MICROPYTHON, "-X", "heapsize=" + heapsize, str(BENCH_VM / "ctlbench.py"), str(cp)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=str(workdir),
        env=pinned_env(),
    )
    res = _bench_json(p.stdout)
    if p.returncode != 0 or res is None or res.get("error"):
        raise RuntimeError(
            "ctlbench %s failed (exit %s): %s %s"
            % (cfg.get("task"), p.returncode, (res or {}).get("error", ""), (p.stdout + p.stderr)[-1500:])
        )
    return res, p.stdout


def base_cfg(calib_path, **kw):
    c = {
        "calib": str(calib_path),
        "repo_board": str(REPO_BOARD_SRC),
        "profile": "esp32s3",
        "plant_seed": 1,
        "seed": 1,
        "object": "rigid",
        "targets_mN": [2000, 2000, 4000],
    }
    c.update(kw)
    return c


def run_live(calib_path, workdir, n=2000, warm_steps=600, heap_lock_steps=10000, **kw):
    """Bytes per step (fixed and float) with the plant running; the fixed run also returns the ADC state."""
    out = {}
    for mode in ("fixed", "float"):
        cfg = base_cfg(
            calib_path,
            task="live",
            mode=mode,
            n=n,
            warm_steps=warm_steps,
            heap_lock_steps=heap_lock_steps if mode == "fixed" else 0,
            **kw,
        )
        out[mode], _ = run_vm_task(cfg, workdir, name="live_" + mode)
    return out


def run_mem(calib_path, workdir, heapsize="512k", n=1000, warm_steps=600, **kw):
    cfg = base_cfg(calib_path, task="mem", mode="fixed", n=n, warm_steps=warm_steps, **kw)
    res, stdout = run_vm_task(cfg, workdir, heapsize=heapsize, name="mem")
    m = re.search(r"mem: total=(\d+), current=(\d+), peak=(\d+)", stdout)
    if m:
        res["meminfo_peak"] = int(m.group(3))
    m = re.search(r"GC: total: (\d+), used: (\d+), free: (\d+)", stdout)
    if m:
        res["gc_total"] = int(m.group(1))
    return res


def _callgrind_one(cfg, workdir, tag, heapsize, timeout):
    """Instructions collected inside micropython_unix_main for one ctlbench run."""
    wd = Path(workdir)
    cp = wd / ("c_%s.json" % tag)
    cp.write_text(json.dumps(cfg, sort_keys=True))
    out = wd / ("cg_%s.out" % tag)
    code = "import micropython_run; micropython_run.run_main(['micropython', '-X', 'heapsize=%s', %r, %r])" % (
        heapsize,
        str(BENCH_VM / "ctlbench.py"),
        cp.name,
    )
    argv = [
        VALGRIND,
        "--tool=callgrind",
        "--toggle-collect=micropython_unix_main",
        "--callgrind-out-file=" + str(out),
        PY,
        "-c",
        code,
    ]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=str(wd), env=pinned_env())
    res = _bench_json(p.stdout)
    if p.returncode != 0 or res is None:
        raise RuntimeError("callgrind run %s failed (exit %s): %s" % (tag, p.returncode, (p.stdout + p.stderr)[-1500:]))
    total = None
    for line in out.read_text().splitlines():
        if line.startswith("totals:") or line.startswith("summary:"):
            total = int(line.split()[1])
    if total is None:
        raise RuntimeError("no totals in %s" % out)
    out.unlink()
    return total, res


def callgrind_costs(
    calib_path,
    live_fixed,
    workdir,
    n=1000,
    heapsize="512k",
    jobs=2,
    timeout=900,
    stages_fixed=STAGES_FIXED,
    stages_float=STAGES_FLOAT,
):
    """{"fixed": {stage: instr/step}, "float": {...}, "n", "empty_per_iter", "states"}: see the module
    docstring. "control" (step - sensing - estimation - fill) is added when those stages were run."""
    wd = Path(workdir)
    if wd.exists():
        shutil.rmtree(wd)
    wd.mkdir(parents=True)
    runs = []
    plan = (("fixed", tuple(stages_fixed)), ("float", tuple(stages_float)))
    for mode, stages in plan:
        for st in stages:
            for k in (1, 2):
                cfg = base_cfg(
                    calib_path,
                    task="cost",
                    mode=mode,
                    stage=st,
                    n=n * k,
                    warm_steps=200,
                    codes=live_fixed["codes"],
                    ns=live_fixed["ns"],
                )
                runs.append(((mode, st, k), cfg))
    with ThreadPoolExecutor(max_workers=jobs) as ex:
        futs = {
            key: ex.submit(_callgrind_one, cfg, wd, "%s_%s_%d" % (key[0], key[1], key[2]), heapsize, timeout)
            for key, cfg in runs
        }
        raw = {key: f.result() for key, f in futs.items()}
    counts = {key: v[0] for key, v in raw.items()}
    states = {"%s/%s" % (key[0], key[1]): v[1]["states"] for key, v in raw.items() if key[2] == 2}
    empty = counts[("fixed", "empty", 2)] - counts[("fixed", "empty", 1)]
    out = {"n": n, "empty_per_iter": empty / n, "states": states, "fixed": {}, "float": {}}
    for mode, stages in plan:
        for st in stages:
            if st == "empty":
                continue
            d = counts[(mode, st, 2)] - counts[(mode, st, 1)] - empty
            out[mode][st] = d / n
    # control = the step with sensing and estimation stubbed out, minus the stub calls and the record fill
    # (contact, PI, valve, limits, diagnostics, state machine, button, LED); "rest" = what the separately
    # measured stages leave of the whole step (interactions, e.g. GC work triggered in another stage)
    for mode in ("fixed", "float"):
        m = out[mode]
        if all(k in m for k in ("control", "stubs", "fill")):
            m["control"] = m["control"] - m["stubs"] - m["fill"]
        if all(k in m for k in ("step", "sensing", "estimation", "control", "fill")):
            m["rest"] = m["step"] - m["sensing"] - m["estimation"] - m["control"] - m["fill"]
    for k in ("encode", "adc"):  # the same encoder / fake ADC in both
        if k in out["fixed"]:
            out["float"][k] = out["fixed"][k]
    return out
