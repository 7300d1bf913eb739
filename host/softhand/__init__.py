"""softhand host package: the ``softhand`` CLI, calibration fitting and the simulated hand."""
__version__ = "0.1.0"
