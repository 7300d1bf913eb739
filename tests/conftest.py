# SPDX-License-Identifier: MIT
import signal
import sys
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


@pytest.fixture(scope="session")
def simbench_plant1(tmp_path_factory):
    """tools/bench_sim.SimBench with plant 1 calibrated by the user's workflow (softhand.workflow, 2 sweep
    cycles, the bench's settings): one real-time calibration for test_sim_freespace and test_bench_sim,
    which share the xdist group "bench_sim" (one worker, so it is made once)."""
    tools = str(Path(__file__).resolve().parents[1] / "tools")
    if tools not in sys.path:
        sys.path.insert(0, tools)
    import bench_sim

    sb = bench_sim.SimBench(tmp_path_factory.mktemp("simbench1"), timeout_s=300)
    sb.calibrate(1)
    return sb
