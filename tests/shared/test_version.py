# SPDX-License-Identifier: MIT
"""One version source (shared/softhand_shared/version.py): board, host, pyproject and package.json agree.

Tests softhand_shared/version.py: FW_VERSION is what the firmware reports (``hello``'s ``fw``, on the
real VM), the host package's ``__version__``, the installed distribution's version (pyproject reads it
dynamically from FW_VERSION), package.json's ``version`` and what the deploy tools read from the source.
"""

import json
import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import softhand
from softhand import circuitpy, deploy
from softhand_shared import version
from vmrun import run_vm

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "tests"


def test_fw_version_is_a_release_string():
    assert re.fullmatch(r"\d+\.\d+\.\d+([.-][0-9A-Za-z.]+)?", version.FW_VERSION), version.FW_VERSION
    assert isinstance(version.PROTOCOL_VERSION, int) and version.PROTOCOL_VERSION >= 1


def test_host_package_and_distribution_agree():
    assert softhand.__version__ == version.FW_VERSION
    assert metadata.version("softhand") == version.FW_VERSION


def test_pyproject_reads_the_one_source():
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in py["project"] and "version" in py["project"]["dynamic"]
    assert py["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "softhand_shared.version.FW_VERSION"}


def test_package_json_and_deploy_tools_agree():
    assert json.loads((ROOT / "package.json").read_text())["version"] == version.FW_VERSION
    assert circuitpy.fw_version(ROOT) == version.FW_VERSION
    assert deploy.local_fw_version(ROOT / "board", ROOT / "shared") == version.FW_VERSION


def test_no_other_copy_of_the_version_in_the_source():
    # the string itself appears once in board/, shared/, host/ (a second copy is how they drift apart)
    hits = [
        str(p.relative_to(ROOT))
        for top in ("board", "shared", "host")
        for p in (ROOT / top).rglob("*.py")
        if version.FW_VERSION in p.read_text()
    ]
    assert hits == ["shared/softhand_shared/version.py"]


@pytest.mark.vm
@pytest.mark.timeout(180)
def test_board_reports_it_on_the_vm():
    code = (
        "import json, fwplant\n"
        "r = fwplant.Rig('/nonexistent/calib.json')\n"
        "h = r.cmd('hello')\n"
        "print('R ' + json.dumps({'hello': json.loads(h[h.index('{'):]), 'boot': r.ctl.boot_event().decode()}))\n"
    )
    out = run_vm(code, path=[TESTS], heapsize="1m", timeout=150)
    got = json.loads([ln for ln in out.splitlines() if ln.startswith("R ")][-1][2:])
    assert got["hello"]["fw"] == version.FW_VERSION
    assert got["hello"]["proto"] == version.PROTOCOL_VERSION
    boot = json.loads(got["boot"][got["boot"].index("{") :])
    assert boot["fw"] == version.FW_VERSION
