# SPDX-License-Identifier: MIT
"""MicroPython packaging: package.json for ``mpremote mip install``, and the version the board reports.

- package.json must list every firmware file (a module missing from it would install a firmware that
  fails at import on the board) and nothing that does not exist; its version must be FW_VERSION.
- The version the firmware reports in ``hello`` (run on the real MicroPython VM) is that same string.
- The real mpremote's ``mip install`` of the local package.json onto a virtual board puts every file at
  its place, byte for byte, and (with the simulator's VM side) the firmware then runs and answers
  ``hello`` with the package's version.
"""

import hashlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from softhand import circuitpy
from vmrun import run_vm

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "package.json"
MPREMOTE = str(Path(sys.executable).with_name("mpremote"))


def _pkg():
    return json.loads(PKG.read_text())


def _expected_dests():
    """Every destination the firmware needs, from the source tree (independently of circuitpy.py)."""
    want = {"main.py", "boot.py"}
    for p in (ROOT / "board" / "softhand_fw").glob("*.py"):
        if p.name not in ("hal_circuitpy.py", "calstore_nvm.py"):  # CircuitPython only
            want.add("lib/softhand_fw/" + p.name)
    for p in (ROOT / "shared" / "softhand_shared").glob("*.py"):
        want.add("lib/softhand_shared/" + p.name)
    return want


def test_package_json_lists_exactly_the_firmware():
    pkg = _pkg()
    dests = [d for d, _ in pkg["urls"]]
    assert len(dests) == len(set(dests)), "duplicate destinations"
    missing = _expected_dests() - set(dests)
    extra = set(dests) - _expected_dests()
    assert not missing and not extra, (
        "package.json is stale (missing %s, extra %s): run  .venv/bin/python -m softhand.circuitpy package-json"
        % (sorted(missing), sorted(extra))
    )
    for dest, src in pkg["urls"]:
        assert not src.startswith(("/", "http")), src  # relative: resolved against package.json's folder
        assert (ROOT / src).is_file(), src
        assert Path(dest).name == Path(src).name
    assert pkg.get("deps") == []
    assert circuitpy.check_package_json(ROOT) is None


def test_package_version_is_fw_version():
    from softhand_shared.version import FW_VERSION

    assert _pkg()["version"] == FW_VERSION
    assert circuitpy.fw_version(ROOT) == FW_VERSION


def test_board_reports_package_version_in_hello():
    """The firmware on the real MicroPython VM (fake machine from tests/fwplant) answers ``hello``."""
    code = (
        "import json, fwplant\n"
        "from softhand_fw import app, profiles\n"
        "prof = profiles.PROFILES['pico']\n"
        "plant = fwplant.Plant(fwplant.test_calibration())\n"
        "m = fwplant.FakeMachine(plant, prof)\n"
        "ctl = app.build(prof, clock=fwplant.FakeClock(plant, m), calib_path='/nonexistent/calib.json', machine=m)\n"
        "print(ctl.handle_line(b'hello').decode().strip())\n"
    )
    out = run_vm(code, path=[ROOT / "tests"], heapsize="512k", timeout=60).strip().splitlines()[-1]
    assert out.startswith("OK hello "), out
    hello = json.loads(out[len("OK hello ") :])
    assert hello["fw"] == _pkg()["version"]
    assert circuitpy.check_fw_version(hello, ROOT) is None


def test_version_check_catches_mismatch(tmp_path):
    assert "expects" in circuitpy.check_fw_version({"fw": "0.0.0-other"}, ROOT)
    assert circuitpy.check_fw_version({}, ROOT) is not None
    # a checkout whose package.json lags behind its FW_VERSION, or lacks a module, is reported
    root = tmp_path / "repo"
    for sub in ("board", "shared"):
        shutil.copytree(ROOT / sub, root / sub, ignore=shutil.ignore_patterns("__pycache__"))
    pkg = _pkg()
    pkg["version"] = "0.0.1"
    (root / "package.json").write_text(json.dumps(pkg))
    assert "version" in circuitpy.check_package_json(root)
    pkg["version"] = circuitpy.fw_version(root)
    pkg["urls"] = [u for u in pkg["urls"] if u[0] != "lib/softhand_fw/pi.py"]
    (root / "package.json").write_text(json.dumps(pkg))
    assert "lib/softhand_fw/pi.py" in circuitpy.check_package_json(root)


def _sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def _board(flash, heapsize=None):
    from softhand_sim.vboard import VirtualBoard

    return VirtualBoard(flash, profile="pico", object="none", heapsize=heapsize)


def _mip(dev, pkg_json, timeout=120):
    t0 = time.monotonic()
    p = subprocess.run(
        [MPREMOTE, "connect", dev, "mip", "install", "--target", "/", str(pkg_json)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Done" in p.stdout
    return time.monotonic() - t0


def _power_up_hello(flash, heapsize, timeout=60.0):
    """Power the board on again (a new VirtualBoard on the same flash: main.py runs at power-up) and ask
    ``hello`` until the firmware answers. A power cycle, not Ctrl-D from whatever REPL mip left: this
    tests what got installed, not the REPL hand-over."""
    from softhand import link

    board = _board(flash, heapsize)
    dev = board.start()
    try:
        with link.Board.open(dev, timeout=10.0) as b:
            deadline = time.monotonic() + timeout
            while True:
                try:
                    return b.hello(timeout=2.0)
                except link.BoardTimeout:  # still starting (compiling, on a loaded machine)
                    if time.monotonic() > deadline:
                        raise
    finally:
        board.stop()


@pytest.mark.timeout(180)
def test_mip_install_source_package_onto_virtual_board(tmp_path):
    """The repository's package.json (what ``mip install github:OWNER/REPO`` reads), from a local path.

    Its .py sources compile on the board at import, which needs more than the 128 KB budget (README): the
    VM gets 512 KB here, to show the installed package is complete and runs."""
    flash = tmp_path / "flash"
    board = _board(flash, heapsize="512k")
    dev = board.start()
    try:
        took = _mip(dev, PKG)
    finally:
        board.stop()
    for dest, src in _pkg()["urls"]:
        assert (flash / dest).is_file(), dest
        assert _sha(flash / dest) == _sha(ROOT / src), dest
    hello = _power_up_hello(flash, "512k")
    assert hello["fw"] == _pkg()["version"]
    print("mip install (source): %d files in %.1f s; hello fw %s" % (len(_pkg()["urls"]), took, hello["fw"]))


@pytest.mark.timeout(240)
def test_mip_installed_compiled_package_runs(tmp_path):
    """``python -m softhand.circuitpy mip-build`` output installed by mip: the firmware starts and its
    ``hello`` reports the package's version (the check ``softhand deploy`` makes too).

    The VM gets the simulator's default 512 KB: this tests the package, not the heap budget
    (tests/test_fw_heap.py on this VM and tests/test_arm_fw.py on the 32-bit build do that). At 256 KB the
    virtual board (simulator ~75 KB + firmware + a command's garbage on a 64-bit VM) no longer answers
    `hello` with either installer since the auto grasp, presets and 2-DOF PI were added."""
    from softhand import deploy

    out = tmp_path / "pkg"
    flash = tmp_path / "flash"
    board = _board(flash, heapsize="512k")
    dev = board.start()
    try:
        # compiled for the board it goes to, as `softhand deploy --mpy` does: its .mpy version and arch
        p = subprocess.run(
            [MPREMOTE, "connect", dev, "eval", "__import__('sys').implementation._mpy"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert p.returncode == 0, p.stderr
        opts = deploy.mpy_options(int(p.stdout.strip()))
        manifest = circuitpy.build_mip_package(out, march=opts["march"], bytecode=opts.get("bytecode"))
        assert manifest["version"] == _pkg()["version"]
        assert sum(1 for d, _ in manifest["urls"] if d.endswith(".mpy")) == len(manifest["urls"]) - 2
        took = _mip(dev, out / "package.json")
    finally:
        board.stop()
    for dest, _ in manifest["urls"]:
        assert _sha(flash / dest) == _sha(out / dest), dest
    hello = _power_up_hello(flash, "512k")
    print("mip install (compiled): %d files in %.1f s; hello %s" % (len(manifest["urls"]), took, hello))
    assert hello["fw"] == _pkg()["version"]
    assert circuitpy.check_fw_version(hello, ROOT) is None
