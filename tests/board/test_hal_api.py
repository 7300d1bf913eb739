# SPDX-License-Identifier: MIT
"""Both HAL backends fill in hal_api.py's contract: the same names, with the same signatures.

On CPython with ``inspect`` (the backends import their port modules only inside functions, so both
import here); on the real MicroPython VM, that hal.backend() picks hal_machine where ``machine``
imports and hal_circuitpy where it does not (tests/cpfake), and that each has every contract name.
"""

import inspect
import json
from pathlib import Path

import pytest

from softhand_fw import hal, hal_api, hal_circuitpy, hal_machine
from vmrun import run_vm

CPFAKE = Path(__file__).resolve().parents[1] / "cpfake"
BACKENDS = (hal_machine, hal_circuitpy)
# Public names a backend has beyond the contract, each for a reason: CircuitPython's pin lookup (used by
# boot.py/code.py) and the machine stand-in's parts. A new one must be added here on purpose.
EXTRAS = {"softhand_fw.hal_machine": set(), "softhand_fw.hal_circuitpy": {"gpio", "Machine", "Timer"}}


def _own_public(mod):
    return {
        n
        for n, v in vars(mod).items()
        if not n.startswith("_")
        and n != "const"
        and (inspect.isclass(v) or inspect.isfunction(v))
        and getattr(v, "__module__", None) == mod.__name__
    }


def _params(fn):
    return [(p.name, p.default) for p in inspect.signature(fn).parameters.values()]


def _methods(cls):
    return {n for n, v in vars(cls).items() if inspect.isfunction(v) and (not n.startswith("_") or n == "__init__")}


class _FakeTime:
    def ticks_us(self):
        return 0

    ticks_ms = ticks_us

    def ticks_diff(self, a, b):
        return a - b

    def ticks_add(self, a, d):
        return a + d

    def sleep_us(self, n):
        pass

    sleep_ms = sleep_us


def test_contract_lists_what_it_defines():
    assert set(hal_api.NAMES) == _own_public(hal_api)


@pytest.mark.parametrize("be", BACKENDS, ids=lambda m: m.__name__)
def test_backend_has_exactly_the_contract_names(be):
    assert _own_public(be) == set(hal_api.NAMES) | EXTRAS[be.__name__]


@pytest.mark.parametrize("be", BACKENDS, ids=lambda m: m.__name__)
@pytest.mark.parametrize("name", hal_api.NAMES)
def test_same_signatures(be, name):
    want = getattr(hal_api, name)
    got = getattr(be, name)
    if inspect.isfunction(want):
        assert _params(got) == _params(want)
        return
    bound = _methods(want) - _methods(got)
    if bound:
        # hal_machine.Clock binds the ``time`` functions as attributes (no call layer in the step): they
        # must be there on an instance, with MicroPython's time signatures (theirs to define)
        assert name == "Clock" and be is hal_machine, "%s.%s lacks %s" % (be.__name__, name, sorted(bound))
        inst = got(_FakeTime())
        assert all(callable(getattr(inst, m, None)) for m in bound), sorted(bound)
    assert _methods(got) - bound == _methods(want) - bound, "%s.%s: public methods differ" % (be.__name__, name)
    for m in _methods(want) - bound:
        w = _params(getattr(want, m))
        g = _params(getattr(got, m))
        if m == "__init__":
            # the contract's parameters first; after them only defaulted ones (test injection points)
            assert g[: len(w)] == w, "%s.%s(): %s, contract %s" % (name, m, g, w)
            assert all(d is not inspect.Parameter.empty for _, d in g[len(w) :]), (name, g)
        else:
            assert g == w, "%s.%s(): %s, contract %s" % (name, m, g, w)


def test_backend_on_cpython_is_machine():
    # host tests inject fake machines: CPython never takes the CircuitPython path
    assert hal.circuitpython() is False
    assert hal.backend() is hal_machine


_VM = r"""
import json
from softhand_fw import hal
be = hal.backend()
NAMES = %r
print("R " + json.dumps({"backend": be.__name__, "missing": [n for n in NAMES if not hasattr(be, n)],
                         "cp": hal.circuitpython()}))
"""


def _vm(path):
    out = run_vm(_VM % (hal_api.NAMES,), path=path, timeout=60)
    return json.loads([ln for ln in out.splitlines() if ln.startswith("R ")][-1][2:])


@pytest.mark.vm
@pytest.mark.timeout(120)
def test_vm_picks_machine_backend():
    r = _vm(())
    assert r == {"backend": "softhand_fw.hal_machine", "missing": [], "cp": False}


@pytest.mark.vm
@pytest.mark.timeout(120)
def test_vm_without_machine_picks_circuitpython_backend():
    r = _vm((CPFAKE,))
    assert r == {"backend": "softhand_fw.hal_circuitpy", "missing": [], "cp": True}
