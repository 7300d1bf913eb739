"""softhand host package: the ``softhand`` CLI, calibration fitting and the simulated hand."""
from softhand_shared.version import FW_VERSION as __version__  # noqa: F401  (the one version source)
