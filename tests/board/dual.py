# SPDX-License-Identifier: MIT
"""The same checks on CPython and on the real MicroPython VM (openbricks style), from real .py files.

A module's checks live in ``tests/board/vm/check_<module>.py``: plain functions ``check_*()`` with bare
asserts, MicroPython-compatible, importing the firmware as a board does. ``tests/board/test_<module>.py``
runs each of them as its own pytest test on CPython (:func:`cpython_params`) and all of them in one VM
process (:func:`run_on_vm`), which must report every check "ok". ``TMP``: a scratch folder a check may
write (calibration files), set on the module before the checks run, on both sides.
"""

import importlib
import json
import sys
from pathlib import Path

from vmrun import run_vm

HERE = Path(__file__).resolve().parent
VM_DIR = HERE / "vm"
TESTS = HERE.parent
if str(VM_DIR) not in sys.path:
    sys.path.insert(0, str(VM_DIR))

_RUNNER = r"""
import json
import %(mod)s as C
C.TMP = %(tmp)r
out = {}
for n in sorted(dir(C)):
    if n.startswith("check_"):
        try:
            getattr(C, n)()
            out[n] = "ok"
        except Exception as e:
            out[n] = "%%s: %%s" %% (type(e).__name__, e)
print("DUAL " + json.dumps(out))
"""


def load(mod):
    """The check module (CPython import, from tests/board/vm)."""
    return importlib.import_module(mod)


def names(mod):
    return sorted(n for n in dir(load(mod)) if n.startswith("check_"))


def run_cpython(mod, name, tmp):
    m = load(mod)
    m.TMP = str(tmp)
    getattr(m, name)()


def run_on_vm(mod, tmp, heapsize="2m", timeout=240):
    """{check name: "ok" or the exception} of every check of ``mod`` run on the VM in one process."""
    out = run_vm(_RUNNER % {"mod": mod, "tmp": str(tmp)}, path=[VM_DIR, TESTS], heapsize=heapsize, timeout=timeout)
    line = [ln for ln in out.splitlines() if ln.startswith("DUAL ")][-1]
    return json.loads(line[5:])


def expect_all_ok(mod):
    return {n: "ok" for n in names(mod)}


def tests(mod):
    """The two tests of a mirror-tree file for check module ``mod``: ``test_cpython`` (one test per check)
    and ``test_vm`` (every check in one VM process). Usage: ``test_cpython, test_vm = dual.tests(MOD)``."""
    import pytest

    @pytest.mark.parametrize("name", names(mod))
    def test_cpython(name, tmp_path):
        run_cpython(mod, name, tmp_path)

    @pytest.mark.vm
    @pytest.mark.timeout(300)
    def test_vm(tmp_path):
        assert run_on_vm(mod, tmp_path) == expect_all_ok(mod)

    return test_cpython, test_vm
