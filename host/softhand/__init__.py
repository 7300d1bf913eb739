# SPDX-License-Identifier: MIT
"""softhand host package: the ``softhand`` CLI, calibration fitting and the simulated hand.

Python API: ``softhand.Hand(port)`` (softhand.api; ``softhand.Hand.sim()`` for a simulated hand).
"""

from softhand_shared.version import FW_VERSION as __version__  # noqa: F401  (the one version source)


def __getattr__(name):
    # lazy: `import softhand` stays cheap for the CLI and the VM-side tools
    if name == "Hand":
        from softhand.api import Hand

        return Hand
    raise AttributeError("module 'softhand' has no attribute %r" % name)
