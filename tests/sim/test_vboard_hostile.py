# SPDX-License-Identifier: MIT
"""Hostile user scripts against the virtual board (issue 19): whatever a script does to the VM's builtins,
sys.modules, heap or console, a soft reset brings back a board whose firmware answers ``hello``.

Each script runs through the raw REPL (as mpremote and MicroPython's pyboard.py run code), then the host
soft-resets the way pyboard.py does (Ctrl-C, Ctrl-A, Ctrl-D, waiting for ``soft reboot`` and the raw
banner, each step with a deadline), checks the REPL, and starts the firmware (friendly Ctrl-D runs main.py)
to ask it ``hello`` and ``status``. One board for the module; every step is bounded.

The last test drives the board with pyboard.py itself, as MicroPython's tests/run-tests.py does (raw REPL
and a soft reset before every script); it is skipped when the vendor source (../shared/vendor) is absent.
"""

import json
import re
import shutil
import sys
import tarfile
import time

import pytest

from softhand_shared import protocol
from test_vboard_common import ROOT, Probe, make_board

pytestmark = [pytest.mark.timeout(90), pytest.mark.xdist_group("vboard_hostile")]  # one board for the module

RAW_BANNER = b"raw REPL; CTRL-B to exit\r\n"
LOST = b"simulated world starts fresh"  # the console line of a board whose world state was lost
# MicroPython's source (its tools/pyboard.py): ../shared/vendor from the repository root in CI; a worktree
# one level deeper (wt/N) finds it one more level up
VENDOR_SRC = next(
    (
        d / "shared" / "vendor" / "micropython-1.29-preview-src.tar.gz"
        for d in ROOT.parents[:2]
        if (d / "shared" / "vendor" / "micropython-1.29-preview-src.tar.gz").exists()
    ),
    ROOT.parent / "shared" / "vendor" / "micropython-1.29-preview-src.tar.gz",
)


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vb_hostile")
    flash = tmp / "flash"
    (flash / "lib").mkdir(parents=True)
    # the firmware as `softhand deploy` lays it out (copied straight into the flash folder: the deploy
    # itself is test_vboard_firmware's subject)
    shutil.copytree(ROOT / "board" / "softhand_fw", flash / "lib" / "softhand_fw")
    shutil.copytree(ROOT / "shared" / "softhand_shared", flash / "lib" / "softhand_shared")
    for name in ("boot.py", "main.py"):
        shutil.copy(ROOT / "board" / name, flash / name)
    b = make_board(flash, tmp, heapsize="512k")
    b.start()
    p = Probe(b.device)
    try:
        p.read_until(b'"boot"', 60)  # power-up: main.py started the firmware
    finally:
        p.close()
    yield b
    b.stop()


@pytest.fixture
def probe(board):
    p = Probe(board.device)
    yield p
    p.close()


def soft_reset_raw(p, timeout=15.0):
    """pyboard.py's enter_raw_repl(soft_reset=True), with a deadline on every wait. Returns what the
    board printed on the way (console lines before the raw banner included)."""
    p.write(b"\r\x03\x03")
    time.sleep(0.1)
    seen = p.read_for(0.1)
    p.write(b"\r\x01")
    seen += p.read_until(RAW_BANNER + b">", timeout)
    p.write(b"\x04")
    seen += p.read_until(b"soft reboot\r\n", timeout)
    seen += p.read_until(RAW_BANNER, timeout)
    p.read_until(b">", timeout)
    return seen


def raw_exec(p, code, timeout=10.0):
    """Run ``code`` in the raw REPL (at its ``>`` prompt); returns (stdout, stderr) as bytes."""
    p.write(code.encode() + b"\x04")
    p.read_until(b"OK", timeout)
    out = p.read_until(b"\x04", timeout)[:-1]
    err = p.read_until(b"\x04", timeout)[:-1]
    p.read_until(b">", timeout)
    return out, err


def firmware_answers(p, timeout=30.0):
    """From the raw REPL: to the friendly REPL, soft reset (main.py starts the firmware), ``hello`` and
    ``status`` answered, then Ctrl-C stops it. Returns the hello reply's data."""
    p.write(b"\x02")
    p.read_until(b">>> ", timeout)
    p.write(b"\x04")
    p.read_until(b"MPY: soft reboot\r\n", timeout)
    p.read_until(b'"boot"', timeout)
    p.read_until(b"\r\n", timeout)
    p.write(b"hello\n")
    m = re.search(rb"OK hello (\{.*\})\r\n", p.read_until(b"}\r\n", timeout))
    assert m, "no hello reply"
    hello = json.loads(m.group(1))
    assert hello["proto"] == protocol.PROTOCOL_VERSION
    p.write(b"status\n")
    p.read_until(b"OK status", timeout)
    p.write(b"\x03")
    p.read_until(b">>> ", timeout)
    return hello


HOSTILE = {
    "import_replaced": "import builtins\n"
    "def imp(name, *a):\n    raise ImportError('no imports: ' + name)\n"
    "builtins.__import__ = imp\n",
    "print_replaced": "import builtins\nbuiltins.print = None\n",
    "open_replaced": "import builtins\ndef no_open(*a, **k):\n    raise OSError(5)\nbuiltins.open = no_open\n",
    "abs_replaced": "import builtins\nbuiltins.abs = lambda x: x + 1\nbuiltins.len = lambda x: 0\n",
    "sys_modules_deleted": "import sys\nfor k in list(sys.modules):\n    del sys.modules[k]\n",
    "heap_left_locked": "import micropython\nmicropython.heap_lock()\nmicropython.heap_lock()\n",
    "heap_filled": "keep = []\ntry:\n    while True:\n        keep.append(bytearray(256))\n"
    "except MemoryError:\n    pass\n",
    "deep_recursion": "def f(n):\n    return f(n + 1)\ntry:\n    f(0)\nexcept RuntimeError:\n    pass\n"
    "def g(n):\n    return g(n + 1)\ng(0)\n",
    "stdout_closed": "import sys\nsys.stdout.close()\n",
    "stdin_closed": "import sys\nsys.stdin.close()\n",
    "stdio_closed": "import sys\nsys.stdin.close()\nsys.stdout.close()\n",
    # beyond the list: the simulator's own exit path patched to hang, or its atexit hook replaced
    "sim_exit_hangs": "import simvm_world\ndef hang(*a):\n    while True:\n        pass\n"
    "simvm_world.World._snapshot = hang\n",
    "atexit_replaced": "import sys\nsys.atexit(None)\n",
}
# where the script leaves the VM unable to take a snapshot, the board restarts fresh and says so
WORLD_LOST = {"stdout_closed", "stdin_closed", "stdio_closed", "sim_exit_hangs", "atexit_replaced"}


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_script_then_soft_reset_firmware_answers(board, probe, name):
    soft_reset_raw(probe)
    clock = "import time\nprint(time.ticks_ms())"
    out, err = raw_exec(probe, clock)
    assert err == b"", err
    before_ms = int(out)
    t0 = time.monotonic()
    probe.write(HOSTILE[name].encode() + b"\x04")
    probe.read_until(b"OK", 10)
    time.sleep(0.3)
    seen = probe.read_for(0.2)  # the script's end marks (if its console still works)
    seen += soft_reset_raw(probe)
    print("%s: back in raw REPL after %.2f s" % (name, time.monotonic() - t0))
    if name in WORLD_LOST:
        assert LOST in seen, seen
    else:
        assert LOST not in seen, seen  # the world's state survived the script:
        assert int(raw_exec(probe, clock)[0]) >= before_ms  # its virtual clock went on
    # the new VM has pristine builtins and modules
    assert raw_exec(probe, "import sys\nprint(abs(-3), len('ab'), 'machine' in sys.modules)") == (b"3 2 True\r\n", b"")
    firmware_answers(probe)


def test_ctrl_c_interrupts_a_busy_loop_then_soft_reset(board, probe):
    soft_reset_raw(probe)
    probe.write(b"while True:\n    pass\n\x04")
    probe.read_until(b"OK", 10)
    time.sleep(0.5)
    probe.write(b"\x03")
    err = probe.read_until(b"\x04>", 10)
    assert b"KeyboardInterrupt" in err
    soft_reset_raw(probe)
    firmware_answers(probe)


def test_hostile_script_then_machine_reset(board, probe):
    # a hard reset (mpremote reset's machine.reset()) from a VM whose builtins and heap are broken
    soft_reset_raw(probe)
    probe.write(
        b"import builtins, machine, micropython, sys\nreset = machine.reset\n"
        b"for k in list(sys.modules):\n    del sys.modules[k]\nmachine._W = None\n"
        b"builtins.__import__ = None\nbuiltins.abs = None\nmicropython.heap_lock()\nreset()\n\x04"
    )
    probe.read_until(b"OK", 10)
    seen = probe.read_until(b'"boot"', 30)  # power-up: main.py starts the firmware again
    seen += probe.read_until(b"\r\n", 10)
    assert LOST not in seen, seen
    assert b'"reset_cause": 2' in seen, seen  # machine.HARD_RESET: the world resumed after the reset
    soft_reset_raw(probe)
    firmware_answers(probe)


@pytest.fixture(scope="module")
def pyboard_mod(tmp_path_factory):
    if not VENDOR_SRC.exists():
        pytest.skip("MicroPython source (%s) not present: pyboard.py client not tested" % VENDOR_SRC)
    d = tmp_path_factory.mktemp("pyboard")
    with tarfile.open(VENDOR_SRC) as t:
        m = t.getmember("micropython/tools/pyboard.py")
        m.name = "pyboard.py"
        t.extract(m, d)
    sys.path.insert(0, str(d))
    try:
        import pyboard
    finally:
        sys.path.remove(str(d))
    return pyboard


def test_pyboard_py_runs_scripts_in_a_row_like_run_tests(board, pyboard_mod):
    """run-tests.py -t PORT: raw REPL and a soft reset before every test; basics/builtin_override.py
    replaced builtins.abs and builtins.__import__, and the next test never started (issue 19)."""
    override = (
        "import builtins\n"
        "builtins.abs = lambda x: x + 1\n"
        "print(abs(1))\n"
        "def custom_import(name, globals, locals, fromlist, level):\n"
        "    print('import', name, fromlist, level)\n"
        "    class M:\n        a = 1\n        b = 2\n"
        "    return M\n"
        "builtins.__import__ = custom_import\n"
        "import a\n"
        "from a import b\n"
    )
    scripts = [
        ("print('first')", b"first\r\n"),
        (override, b"2\r\nimport a None 0\r\nimport a ('b',) 0\r\n"),
        ("print(abs(-5))", b"5\r\n"),
        ("import sys\nprint(sys.implementation.name)", b"micropython\r\n"),
    ]
    for script, expect in scripts:
        pyb = pyboard_mod.Pyboard(board.device, 115200)
        try:
            t0 = time.monotonic()
            pyb.enter_raw_repl()  # Ctrl-C, Ctrl-A, Ctrl-D (soft reset)
            out = pyb.exec_(script, timeout=10)
            print("pyboard.py: soft reset + script %.2f s" % (time.monotonic() - t0))
            assert out == expect
            pyb.exit_raw_repl()
        finally:
            pyb.close()
