# SPDX-License-Identifier: MIT
"""One-way layers (issue 18): no import cycle among the project's modules, and the layer rules.

The imports of every module under board/, shared/ and host/ are read with ``ast`` (function-level imports
included: a lazy import still couples two modules), resolved to the project's own modules, and checked:

- no cycle (Tarjan's strongly connected components; a cycle is printed with its modules);
- shared/ (softhand_shared) imports nothing from board/ or host/; board/ nothing from host/;
- the simulator (host/softhand_sim, the package softhand_sim and its VM half) imports nothing of the host's
  softhand package (calibrate, deploy, workflow, ...), directly or through another module: the sim runs
  firmware, the host drives it; what needs both (softhand sim run, the demo, the bench, scenarios with
  "calibration": "auto" / "workflow") sits in softhand (softhand.scenario_runner) above both.

The documented exception: the simulator's VM half (host/softhand_sim/vm) provides the fake ``machine`` and
``time`` modules the firmware imports on the virtual board; those two names are the port's own modules
(on a board, and on CPython for the sim's fallback), so an ``import machine``/``import time`` is never an
edge, in any layer. The fakes' own imports (of simvm_world) are.
Names imported by string (``__import__``, importlib) are not seen; the project has none in board/shared.
"""

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "host" / "softhand_sim"
SIM_VM = SIM / "vm"
PORT_MODULES = {"machine", "time"}  # the sim's fakes of them are not edges into host/


def _module_name(path):
    """Import name of a source file: packages from board/, shared/, host/; the sim's VM files (on the
    VM's path, no package) and board/'s top-level scripts by their own name."""
    if path.parent == SIM_VM:
        return path.stem
    for top in ("board", "shared", "host"):
        base = ROOT / top
        if base in path.parents:
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            return ".".join(parts)
    raise ValueError(path)


def _layer(path):
    """board, shared, host, or sim (host/softhand_sim: a layer of its own between board and host)."""
    return "sim" if SIM in path.parents else path.relative_to(ROOT).parts[0]


def _modules():
    mods = {}
    for top in ("board", "shared", "host"):
        for p in sorted((ROOT / top).rglob("*.py")):
            if "__pycache__" in p.parts or ".egg-info" in str(p):
                continue
            mods[_module_name(p)] = p
    return mods


def _imports(path, name, mods):
    """Project modules that ``path`` (module ``name``) imports, anywhere in the file."""
    tree = ast.parse(path.read_text(), str(path))
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            for a in n.names:
                parts = a.name.split(".")
                for i in range(len(parts), 0, -1):  # import a.b.c also imports a.b and a
                    if ".".join(parts[:i]) in mods:
                        out.add(".".join(parts[:i]))
        elif isinstance(n, ast.ImportFrom):
            if n.level:
                b = pkg.split(".") if pkg else []
                b = b[: len(b) - (n.level - 1)] if n.level > 1 else b
                base = ".".join(b + ([n.module] if n.module else []))
            else:
                base = n.module
            if base in mods:
                out.add(base)
            for a in n.names:
                if base and base + "." + a.name in mods:
                    out.add(base + "." + a.name)
    out -= PORT_MODULES  # the port's machine/time (on the virtual board: the sim's fakes of them)
    out.discard(name)
    # a module's own enclosing packages are imported before it whatever it says (`from softhand import x`
    # inside softhand.commands names the package it lives in): not an edge, or every package __init__ that
    # offers a submodule lazily (softhand.Hand -> softhand.api) would close a "cycle" with its children
    return {m for m in out if not name.startswith(m + ".")}


MODS = _modules()
GRAPH = {m: _imports(p, m, MODS) for m, p in MODS.items()}


def _cycles(graph):
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    idx, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        idx[v] = low[v] = len(idx)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in idx:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], idx[w])
        if low[v] == idx[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in idx:
            visit(v)
    return out


def _reach(graph, start):
    """Every module the modules ``start`` import, directly or through a chain of imports."""
    seen, todo = set(), list(start)
    while todo:
        m = todo.pop()
        for w in graph[m]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def test_the_walk_sees_the_layers():
    # guards the walker itself: known edges of each kind are found (a function-level one included)
    assert "softhand_fw.hal" in GRAPH["softhand_fw.app"]
    assert "softhand_shared.protocol" in GRAPH["softhand_fw.commands"]
    assert "softhand_fw.caltools" in GRAPH["softhand_fw.commands"]  # imported inside dispatch()
    assert "softhand.link" in GRAPH["softhand.deploy"]
    assert "machine" not in GRAPH["softhand_fw.hal_machine"]  # the port exception
    assert len([m for m in MODS if m.startswith("softhand_fw.")]) >= 20


def test_a_cycle_is_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    assert _cycles(GRAPH) == []


# host may import all four; the sim runs the firmware (board, shared) and knows nothing of the host
ALLOWED = {"shared": {"shared"}, "board": {"board", "shared"}, "sim": {"sim", "board", "shared"}}


def _layer_violations(graph, layer):
    """(module, imported module) pairs where a module of ``layer`` imports one of a layer it may not."""
    return sorted(
        (m, w) for m in graph if _layer(MODS[m]) == layer for w in graph[m] if _layer(MODS[w]) not in ALLOWED[layer]
    )


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_lower_layers_import_nothing_above(layer):
    assert _layer_violations(GRAPH, layer) == []


def _sim_reaches_host(graph):
    """Host modules (softhand.*) the simulator reaches, directly or through any chain of imports."""
    reached = _reach(graph, [m for m in graph if _layer(MODS[m]) == "sim"])
    return sorted(w for w in reached if _layer(MODS[w]) == "host")


def test_the_simulator_is_a_layer_of_its_own():
    sim = sorted(m for m, p in MODS.items() if _layer(p) == "sim")
    assert {
        "softhand_sim.scenario",
        "softhand_sim.vboard",
        "softhand_sim.vmproc",
        "simvm_world",
        "machine",
        "time",
    } <= set(sim)
    assert "softhand.scenario_runner" in MODS and _layer(MODS["softhand.scenario_runner"]) == "host"
    # the layer above both: the host's runner gives the sim its flash and its calibration
    assert {"softhand_sim.scenario", "softhand.deploy", "softhand.calibrate"} <= GRAPH["softhand.scenario_runner"]


def test_simulator_imports_no_calibration_or_deploy():
    assert _sim_reaches_host(GRAPH) == []


def test_a_lazy_sim_to_calibrate_import_is_an_edge(tmp_path):
    f = tmp_path / "scenario.py"
    f.write_text("def auto():\n    from softhand import calibrate\n    import softhand.deploy\n")
    assert {"softhand.calibrate", "softhand.deploy"} <= _imports(f, "softhand_sim.scenario", MODS)


def test_a_sim_to_calibrate_import_would_be_caught():
    # the checks above see a re-added edge, direct or through a chain of imports
    g = {m: set(ws) for m, ws in GRAPH.items()}
    g["softhand_sim.scenario"].add("softhand.calibrate")
    assert ("softhand_sim.scenario", "softhand.calibrate") in _layer_violations(g, "sim")
    assert "softhand.calibrate" in _sim_reaches_host(g)
    g = {m: set(ws) for m, ws in GRAPH.items()}
    g["softhand_sim.vmproc"].add("softhand.workflow")
    assert "softhand.deploy" in _sim_reaches_host(g)  # workflow imports deploy: reached through it
