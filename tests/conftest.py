# SPDX-License-Identifier: MIT
import fcntl
import json
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


def pytest_configure(config):
    """Ctrl-C as on a terminal, in this process and every child it starts.

    A shell without job control starts `cmd &` with SIGINT and SIGQUIT ignored (POSIX), nohup adds SIGHUP,
    and an ignored signal stays ignored across fork and exec: a `make test` started that way (CI scripts,
    `(make test > log &)`) gave every `softhand monitor` subprocess an ignored SIGINT, so Python never
    raised KeyboardInterrupt and the tests that stop it with Ctrl-C hung. A handled signal is reset to the
    default at exec, so restoring Python's handler here gives every child the SIGINT a terminal gives it.
    Runs in the xdist controller and in each worker (conftest is loaded in both)."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _tools():
    tools = str(Path(__file__).resolve().parents[1] / "tools")
    if tools not in sys.path:
        sys.path.insert(0, tools)


def _json_default(o):
    if hasattr(o, "tolist"):  # numpy scalars and arrays
        return o.tolist()
    raise TypeError("%r is not JSON serialisable" % (o,))


def session_shared(tmp_path_factory, name, make):
    """``make(folder)`` once per test session, whichever xdist worker asks first; its JSON-able result is
    read back by every other worker (and returned to the first as read back, so all see the same).

    xdist runs a session fixture once per worker; for a real-time calibration that is minutes of wall time
    spent twice. The first worker takes an exclusive lock on a file in the session's shared base folder
    (the parent of the workers' base folders) and writes ``<name>.json``; a worker asking meanwhile waits on
    the lock. A ``make`` that raises writes nothing, so the next worker to ask tries again."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    out = base / (name + ".json")
    with open(base / (name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not out.exists():
            folder = base / name
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            text = json.dumps(make(folder), default=_json_default)
            tmp = out.with_suffix(".tmp")
            tmp.write_text(text)
            tmp.replace(out)
        return json.loads(out.read_text())


@pytest.fixture(scope="session")
def workflow_plant1(tmp_path_factory):
    """Hand 1 calibrated once by the user's workflow (softhand.workflow.calibrate_virtual_hand: deploy with
    mpremote, bend two-point, FSR with known weights and the timed hold, 2-cycle sweep, fit, flash) with the
    bench's settings (tools/bench_sim.SimBench's defaults and noise seed), shared by every xdist worker
    (session_shared): {"res": calibrate_virtual_hand's result, "failed": failed attempts, "dir": its files
    (sweep.csv, calib.json)}. Used by test_bench_sim, test_sim_freespace and the scenario runner's
    "calibration": "workflow" test (tests/sim/test_scenario.py)."""
    _tools()
    import bench_sim

    def make(folder):
        sb = bench_sim.SimBench(folder, timeout_s=300)
        res, failed = sb.run_calibration(1)
        return {"res": res, "failed": failed, "dir": str(sb.cal_dir(1))}

    return session_shared(tmp_path_factory, "workflow_plant1", make)


@pytest.fixture(scope="session")
def simbench_plant1(tmp_path_factory, workflow_plant1):
    """tools/bench_sim.SimBench with plant 1 calibrated by the user's workflow (workflow_plant1, the bench's
    settings): one real-time calibration for test_sim_freespace and test_bench_sim, which share the xdist
    group "bench_sim" (one worker, so this SimBench is made once)."""
    _tools()
    import bench_sim

    sb = bench_sim.SimBench(tmp_path_factory.mktemp("simbench1"), timeout_s=300)
    shutil.copytree(workflow_plant1["dir"], sb.cal_dir(1))
    sb.adopt(1, workflow_plant1["res"], workflow_plant1["failed"])
    return sb


# SOFTHAND_TEST_TIMELINE=FILE: every test's start and end (wall clock), worker and xdist group, one JSON line
# each, for tools/test_timeline.py (where a `make test` spends its time: per worker, per group, the tail).
_TIMELINE = os.environ.get("SOFTHAND_TEST_TIMELINE")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    t0 = time.time()
    yield
    if _TIMELINE:
        m = item.get_closest_marker("xdist_group")
        row = {"id": item.nodeid, "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"), "start": t0}
        row.update(end=time.time(), group=(m.args[0] if m and m.args else m.kwargs.get("name")) if m else None)
        with open(_TIMELINE, "a") as f:
            f.write(json.dumps(row) + "\n")


def pytest_collection_modifyitems(config, items):
    """A test module whose tests share a module-scoped fixture defined in it (a virtual board, a VM, a
    calibration) runs on one xdist worker, in file order, unless it names its own xdist group.

    Otherwise xdist's load scheduling spreads its tests over the workers in an order that depends on
    timing: every worker builds the fixture again, and a test meets whatever state the test before it on
    that worker left (test_vboard_boot's killed-VM test failed so on a busy machine). The module-level
    group keeps the file order the tests were written and reviewed in."""
    for item in items:
        if item.get_closest_marker("xdist_group"):
            continue
        info = getattr(item, "_fixtureinfo", None)
        mod = item.nodeid.split("::")[0]
        for defs in info.name2fixturedefs.values() if info else ():
            fd = defs[-1]
            if fd.scope in ("module", "class") and fd.baseid.split("::")[0] == mod:
                item.add_marker(pytest.mark.xdist_group(mod))
                break
