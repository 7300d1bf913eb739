# SPDX-License-Identifier: MIT
"""``softhand deploy`` with the real mpremote against a VirtualBoard (fresh flash, an older firmware, --mpy).

The board is the product's virtual board (softhand_sim.vboard.VirtualBoard on the MicroPython VM).
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from softhand import deploy, link
from softhand_shared import protocol, version
from softhand.demo import check_flash_confined
from softhand_sim.vboard import VirtualBoard

pytestmark = pytest.mark.timeout(240)
ROOT = Path(__file__).resolve().parents[2]
# Firmware shipped as .py source is compiled by the board at import time, which needs more heap than the
# board's budget (a real Pico has ~190 KB free, the simulator's VM 192 KB shared with its own world);
# tests deploying source give the VM room (as test_vboard_firmware does), the .mpy test runs at the budget.
SOURCE_HEAP = "512k"


def _old_tree(tmp, proto=None):
    """A copy of board/ and shared/ that reports an older firmware version (and, with ``proto``, an older
    protocol version) and ships one extra module."""
    src = tmp / "old"
    shutil.copytree(ROOT / "board", src / "board", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "shared", src / "shared", ignore=shutil.ignore_patterns("__pycache__"))
    v = src / "shared" / "softhand_shared" / "version.py"
    v.write_text(v.read_text().replace('FW_VERSION = "%s"' % version.FW_VERSION, 'FW_VERSION = "0.0.1-old"'))
    assert "0.0.1-old" in v.read_text()
    if proto is not None:
        pf = src / "shared" / "softhand_shared" / "protocol.py"
        old = "PROTOCOL_VERSION = %d" % protocol.PROTOCOL_VERSION
        assert old in pf.read_text()
        pf.write_text(pf.read_text().replace(old, "PROTOCOL_VERSION = %d" % proto))
    (src / "board" / "softhand_fw" / "obsolete.py").write_text("X = 1\n")
    return src / "board", src / "shared"


@pytest.fixture
def vboard(tmp_path):
    flash = tmp_path / "flash"
    flash.mkdir()
    b = VirtualBoard(flash, object="none", heapsize=SOURCE_HEAP)
    b.start()
    check_flash_confined(b.device, flash)  # never deploy into the host's own root
    yield b
    b.stop()


@pytest.fixture
def vboard_budget(tmp_path):
    flash = tmp_path / "flash"
    flash.mkdir()
    b = VirtualBoard(flash, object="none")  # the simulator's board-sized heap
    b.start()
    check_flash_confined(b.device, flash)
    yield b
    b.stop()


def _flash_files(flash):
    return sorted(p.relative_to(flash).as_posix() for p in flash.rglob("*") if p.is_file())


def test_copy_skip_unchanged_remove_stale_and_twins(vboard, tmp_path):
    """File level (no restart): older tree -> current tree -> current again -> --mpy."""
    flash = vboard.flash_dir
    old = _old_tree(tmp_path)
    s1 = deploy.deploy(vboard.device, reset="none", sources=old)
    assert s1["verified"] and s1["skipped"] == 0 and "/lib/softhand_fw/obsolete.py" in s1["copied"]
    assert (flash / "lib/softhand_fw/obsolete.py").exists()

    s2 = deploy.deploy(vboard.device, reset="none")
    # only what differs is copied: the version file; the module no longer shipped is removed
    assert s2["copied"] == ["/lib/softhand_shared/version.py"]
    assert s2["skipped"] > 10 and s2["removed"] == ["/lib/softhand_fw/obsolete.py"]
    assert not (flash / "lib/softhand_fw/obsolete.py").exists()
    assert (flash / "lib/softhand_shared/version.py").read_bytes() == (
        ROOT / "shared/softhand_shared/version.py"
    ).read_bytes()
    s3 = deploy.deploy(vboard.device, reset="none")
    assert s3["copied"] == [] and s3["removed"] == []

    s4 = deploy.deploy(vboard.device, reset="none", mpy=True, profile="esp32s3", sources=old)
    files = _flash_files(flash)
    assert s4["arch"] == "x64" and s4["mpy_version"] == "6.3"
    assert "lib/softhand_fw/hal.mpy" in files and "lib/softhand_fw/hal.py" not in files
    assert not [f for f in files if f.startswith("lib/") and f.endswith(".py")]  # no .py twins left
    assert "main.py" in files and (flash / "softhand_profile").read_text() == "esp32s3\n"
    # the compiled modules import on the board's VM (right .mpy version and arch)
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "mpremote",
            "connect",
            vboard.device,
            "exec",
            "import softhand_shared.version as v; print('V', v.FW_VERSION)",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "V 0.0.1-old" in p.stdout, p.stdout + p.stderr


def test_probe_failure_is_a_clear_error(tmp_path):
    with pytest.raises(deploy.DeployError) as ei:
        deploy.deploy("/dev/does-not-exist-softhand", reset="none", sources=_old_tree(tmp_path))
    assert "probing the board" in str(ei.value)


def test_mpy_options_decode_sys_implementation_mpy():
    assert deploy.mpy_options(2822) == {"version": "6.3", "march": "x64"}  # this VM
    assert deploy.mpy_options(6 | 3 << 8 | 4 << 10)["march"] == "armv6m"  # RP2040
    assert deploy.mpy_options(6 | 3 << 8 | 10 << 10)["march"] == "xtensawin"  # ESP32-S3
    assert deploy.mpy_options(6 | 1 << 8 | 4 << 10)["bytecode"] == "6.1"  # older board
    with pytest.raises(deploy.DeployError):
        deploy.mpy_options(0)


def test_fresh_board_then_older_board_end_up_running_this_firmware(vboard, tmp_path):
    # an older firmware with an older protocol first (what a lab board might still run): deploy puts it
    # there and then refuses to call it running, naming both protocol versions
    old_proto = protocol.PROTOCOL_VERSION - 1
    with pytest.raises(link.ProtocolMismatch) as ei:
        deploy.deploy(vboard.device, sources=_old_tree(tmp_path, proto=old_proto))
    assert "version %d" % old_proto in str(ei.value) and "version %d" % protocol.PROTOCOL_VERSION in str(ei.value)
    p = subprocess.run(
        [sys.executable, "-m", "softhand", "status", "--port", vboard.device],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 3 and "protocol mismatch" in p.stderr
    # ... then the CLI deploys this checkout's: stale module removed, the new version answers hello
    p = subprocess.run(
        [sys.executable, "-m", "softhand", "deploy", "--port", vboard.device, "--json"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["hello"]["fw"] == version.FW_VERSION and s["hello"]["proto"] == protocol.PROTOCOL_VERSION
    assert "/lib/softhand_fw/obsolete.py" in s["removed"] and s["skipped"] > 0
    assert "/lib/softhand_shared/protocol.py" in s["copied"] and "deploy: verifying" in p.stderr
    with link.Board.open(vboard.device) as b:
        assert b.hello()["fw"] == version.FW_VERSION


def test_fresh_board_with_mpy_runs_within_the_heap_budget(vboard_budget):
    s = deploy.deploy(vboard_budget.device, mpy=True, profile="pico")
    assert s["hello"]["fw"] == version.FW_VERSION and s["hello"]["board"] == "pico"
    assert not (vboard_budget.flash_dir / "lib/softhand_fw/hand.py").exists()
    # a second deploy finds everything in place: nothing copied, still running
    s2 = deploy.deploy(vboard_budget.device, mpy=True, profile="pico")
    assert s2["copied"] == [] and s2["hello"]["fw"] == version.FW_VERSION
