# SPDX-License-Identifier: MIT
"""CircuitPython deployment on the host: ``softhand deploy --circuitpy`` and ``calibrate flash --circuitpy``.

A CIRCUITPY drive is a folder with boot_out.txt (what CircuitPython writes at every start); the firmware
must land in CircuitPython's layout (code.py, boot.py, lib/...) byte for byte, stale modules must go,
an unchanged firmware must not be rewritten (each write restarts the board and wears its flash), and a
calibration the shared validator refuses must never reach the drive.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from softhand import circuitpy
from softhand_shared import calib

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(60)


def _drive(tmp_path):
    d = tmp_path / "CIRCUITPY"
    d.mkdir()
    (d / "boot_out.txt").write_text("Adafruit CircuitPython 9.2.1 on 2024-11-20; Raspberry Pi Pico with rp2040\n")
    return d


def _softhand(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "softhand", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_deploy_lays_out_circuitpython_files(tmp_path):
    d = _drive(tmp_path)
    written = circuitpy.deploy_circuitpy(d, profile="pico")
    assert (d / "code.py").read_bytes() == (ROOT / "board" / "code.py").read_bytes()
    assert (d / "boot.py").read_bytes() == (ROOT / "board" / "boot_circuitpy.py").read_bytes()
    assert (d / "softhand_profile").read_text() == "pico\n"
    for pkg, src in (
        ("softhand_fw", ROOT / "board" / "softhand_fw"),
        ("softhand_shared", ROOT / "shared" / "softhand_shared"),
    ):
        names = sorted(p.name for p in src.glob("*.py"))
        assert names, pkg
        assert sorted(p.name for p in (d / "lib" / pkg).iterdir()) == names
        for n in names:
            assert (d / "lib" / pkg / n).read_bytes() == (src / n).read_bytes(), n
    # the CircuitPython backend itself is on the drive; MicroPython's main.py is not (code.py wins anyway)
    assert (d / "lib" / "softhand_fw" / "hal_circuitpy.py").exists()
    assert not (d / "main.py").exists()
    # code.py is written last: CircuitPython reloads shortly after a write and must find a whole library
    assert written[-1] == "code.py"
    assert not list(d.rglob("*.tmp"))


def test_redeploy_writes_only_changes_and_removes_stale(tmp_path):
    d = _drive(tmp_path)
    circuitpy.deploy_circuitpy(d)
    assert circuitpy.deploy_circuitpy(d) == []  # nothing changed: nothing rewritten
    stale = d / "lib" / "softhand_fw" / "old_module.py"
    stale.write_text("x = 1\n")
    shadow = d / "lib" / "softhand_fw" / "app.mpy"  # a .mpy twin would be imported instead
    shadow.write_bytes(b"M\x06")
    (d / "lib" / "softhand_fw" / "pi.py").write_text("# damaged\n")
    written = circuitpy.deploy_circuitpy(d)
    assert written == ["lib/softhand_fw/pi.py"]
    assert not stale.exists() and not shadow.exists()
    assert (d / "lib" / "softhand_fw" / "pi.py").read_bytes() == (ROOT / "board/softhand_fw/pi.py").read_bytes()


def test_deploy_refuses_a_folder_that_is_not_circuitpy(tmp_path):
    d = tmp_path / "not_a_board"
    d.mkdir()
    with pytest.raises(circuitpy.DeployError, match="boot_out.txt"):
        circuitpy.deploy_circuitpy(d)
    assert list(d.iterdir()) == []
    with pytest.raises(circuitpy.DeployError, match="not a folder"):
        circuitpy.deploy_circuitpy(tmp_path / "missing")
    with pytest.raises(circuitpy.DeployError, match="unknown board profile"):
        circuitpy.deploy_circuitpy(_drive(tmp_path), profile="arduino")


def test_boot_out_checks_version_and_chip(tmp_path):
    d = _drive(tmp_path)
    info = circuitpy.read_boot_out(d)
    assert info == {"version": (9, 2, 1), "board": "Raspberry Pi Pico with rp2040", "chip": "rp2040"}
    with pytest.raises(circuitpy.DeployError, match="not wired for this board"):
        circuitpy.deploy_circuitpy(d, profile="esp32s3")
    assert not (d / "code.py").exists()
    (d / "boot_out.txt").write_text("Adafruit CircuitPython 6.3.0 on 2021-06-01; Raspberry Pi Pico with rp2040\n")
    with pytest.raises(circuitpy.DeployError, match="7.0 or newer"):
        circuitpy.deploy_circuitpy(d)
    assert circuitpy.deploy_circuitpy(d, force=True)  # --force copies anyway


def test_flash_calibration_valid_and_invalid(tmp_path):
    d = _drive(tmp_path)
    good = calib.example_calibration()
    assert circuitpy.flash_calibration_circuitpy(d, good) == ["calib.json"]
    text = (d / "calib.json").read_text()
    obj, reason = calib.loads(text)
    assert reason is None and obj == good
    # a tampered calibration (checksum no longer matches) is refused and the drive keeps the good one
    bad = json.loads(json.dumps(good))
    bad["fingers"][0]["threshold_mN"] += 1
    with pytest.raises(circuitpy.DeployError, match="invalid calibration"):
        circuitpy.flash_calibration_circuitpy(d, bad)
    assert (d / "calib.json").read_text() == text
    with pytest.raises(circuitpy.DeployError, match="not JSON"):
        circuitpy.flash_calibration_circuitpy(d, "{not json")


def test_cli_deploy_and_calibrate_flash_circuitpy(tmp_path):
    d = _drive(tmp_path)
    (d / "boot_out.txt").write_text("Adafruit CircuitPython 9.2.1 on 2024-11-20; ESP32-S3-DevKitC-1-N8 with ESP32S3\n")
    p = _softhand("deploy", "--circuitpy", str(d), "--profile", "esp32s3", "--json")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["firmware"] == circuitpy.fw_version()
    assert "code.py" in summary["written"] and (d / "softhand_profile").read_text() == "esp32s3\n"
    cal = tmp_path / "cal.json"
    cal.write_text(calib.dumps(calib.example_calibration()))
    p = _softhand("calibrate", "flash", "--circuitpy", str(d), str(cal))
    assert p.returncode == 0, p.stderr
    assert calib.loads((d / "calib.json").read_bytes())[1] is None
    p = _softhand("deploy", "--circuitpy", str(d), "--mpy")
    assert p.returncode == 2 and "--mpy" in p.stderr
    # not a CIRCUITPY drive: a clear error, exit 3 (README "Exit codes": deploy failed), nothing written
    other = tmp_path / "empty"
    other.mkdir()
    p = _softhand("deploy", "--circuitpy", str(other))
    assert p.returncode == 3 and "boot_out.txt" in p.stderr
    assert list(other.iterdir()) == []
