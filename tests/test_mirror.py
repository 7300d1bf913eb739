# SPDX-License-Identifier: MIT
"""Tests mirror the source (issue 18): every firmware module has a test file of its own name.

``board/softhand_fw/<m>.py`` is tested by ``tests/board/test_<m>.py`` (new files; their checks run on CPython
and on the MicroPython VM) or, until the flat files move into the mirror tree, ``tests/test_fw_<m>.py`` (``_native.py``:
``tests/test_fw_native.py``; ``_native_ff.py``, reached only through ``pi.PI.update``: ``tests/test_fw_native_ctl.py``).
The package's ``__init__.py`` (one helper, ``forget``) is tested in tests/board/test_app.py.

The host and the simulator mirror the same way where their tests have moved: ``tests/host/test_<m>[_<aspect>].py``
tests ``host/softhand/<m>.py``, ``tests/sim/test_<m>[_<aspect>].py`` tests ``host/softhand_sim/<m>.py`` (or its
``vm/<m>.py``); whole-hand scenarios (firmware + simulated hand + host) are in ``tests/system/``.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FW = ROOT / "board" / "softhand_fw"


# viper kernels proven bit-identical in another module's kernel test (module -> tests/test_fw_<name>.py)
_KERNEL_TESTS = {"_native_ff": "native_ctl"}


def _test_files(m):
    # a private module (_native.py, the viper kernels) may be tested by tests/test_fw_native.py
    return [
        p
        for p in (
            ROOT / "tests" / "board" / ("test_%s.py" % m),
            ROOT / "tests" / ("test_fw_%s.py" % m),
            ROOT / "tests" / ("test_fw_%s.py" % m.lstrip("_")),
            ROOT / "tests" / ("test_fw_%s.py" % _KERNEL_TESTS.get(m, m)),
        )
        if p.exists()
    ]


def test_every_firmware_module_has_its_test_file():
    mods = sorted(p.stem for p in FW.glob("*.py") if p.stem != "__init__")
    assert len(mods) >= 25
    assert [m for m in mods if not _test_files(m)] == []


def test_every_test_file_of_the_mirror_tree_names_a_module():
    # and the other way round: no tests/board/test_x.py for a module that is gone or renamed
    mods = {p.stem for p in FW.glob("*.py")}
    orphans = [p.name for p in (ROOT / "tests" / "board").glob("test_*.py") if p.stem[5:] not in mods]
    assert orphans == []


def test_mirror_test_files_run_on_the_vm_too():
    # a firmware test that never runs on the real VM tests CPython, not the firmware (GUIDE "Tests that matter")
    for p in (ROOT / "tests" / "board").glob("test_*.py"):
        text = p.read_text()
        assert "pytest.mark.vm" in text or "dual.tests(" in text, p.name


def test_every_source_file_carries_the_licence_tag():
    # LICENSE is MIT; each file says so in its first lines (after a #! line), as SPDX asks
    missing = []
    for top in ("board", "shared", "host", "tests", "tools", "examples"):
        for p in (ROOT / top).rglob("*.py"):
            if "__pycache__" in p.parts or ".egg-info" in str(p):
                continue
            if "SPDX-License-Identifier: MIT" not in "".join(p.read_text().splitlines(True)[:2]):
                missing.append(str(p.relative_to(ROOT)))
    assert missing == []


def _stems(folder):
    return {p.stem for p in folder.rglob("*.py") if "__pycache__" not in p.parts}


def test_host_and_sim_test_files_name_their_module():
    for folder, mods in (("host", _stems(ROOT / "host" / "softhand")), ("sim", _stems(ROOT / "host" / "softhand_sim"))):
        files = sorted((ROOT / "tests" / folder).glob("test_*.py"))
        assert files, folder
        orphans = [p.name for p in files if not any(p.stem[5:] == m or p.stem[5:].startswith(m + "_") for m in mods)]
        assert orphans == [], folder


def test_test_file_names_are_unique():
    # pytest imports test files by their base name (no __init__.py in tests/): two of a name would clash
    names = [p.name for p in (ROOT / "tests").rglob("test_*.py")]
    assert sorted({n for n in names if names.count(n) > 1}) == []
