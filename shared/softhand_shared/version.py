# SPDX-License-Identifier: MIT
"""Versions the board reports in its ``hello`` reply (DESIGN "Wire protocol")."""
from .protocol import PROTOCOL_VERSION  # noqa: F401  (re-export)

FW_VERSION = "0.1.0"  # firmware version string; bump with every release flashed to boards
