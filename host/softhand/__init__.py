"""softhand host package: the ``softhand`` CLI, calibration fitting and the simulated hand.

Python API: ``softhand.Hand(port)`` (softhand.api; ``softhand.Hand.sim()`` for a simulated hand).
"""
__version__ = "0.1.0"


def __getattr__(name):
    # lazy: `import softhand` stays cheap for the CLI and the VM-side tools
    if name == "Hand":
        from softhand.api import Hand
        return Hand
    raise AttributeError("module 'softhand' has no attribute %r" % name)
