# SPDX-License-Identifier: MIT
"""softhand firmware: contact-force estimation and PI force control for a 3-finger soft hand.

One file per stage on the path from ADC counts to valve duty; see board/README.md "Following a sample".
"""


def forget(name):
    """MicroPython: drop module ``name`` (e.g. "softhand_fw.calstore") that is no longer needed, so its code
    can be collected (128 KB heap); it is imported again if ever needed. CPython keeps its modules (tests
    share one process). Here, not in app.py, so that app (which builds the controller) and controller (which
    drops its plug-ins) do not import each other."""
    import sys
    if sys.implementation.name == "cpython":   # (CircuitPython needs the RAM as much: issue 8)
        return
    sys.modules.pop(name, None)
    pkg, _, attr = name.rpartition(".")
    p = sys.modules.get(pkg)
    if p is not None and attr in p.__dict__:
        try:
            delattr(p, attr)
        except (AttributeError, TypeError):
            pass
