# SPDX-License-Identifier: MIT
"""A recording by its file name: MCAP (softhand.mcaplog) or CSV (softhand.recorder).

Its own module so that neither format's module imports the other (mcaplog uses recorder's file helpers).
"""

from softhand import mcaplog
from softhand.recorder import TelemetryRecorder


def open_recorder(path, meta=None, board=None, **kw):
    """The recorder for ``path`` by its file name: ``*.mcap`` -> softhand.mcaplog.McapRecorder (ROS 2
    messages; with ``board``, a link.Board, its calibration, params and hello go in as attachments),
    anything else -> TelemetryRecorder (CSV). Both have the same write/event/note/poll/flush/close
    interface and durability rules."""
    if str(path).lower().endswith(".mcap"):
        att = mcaplog.board_attachments(board) if board is not None else None
        return mcaplog.McapRecorder(path, meta=meta, attachments=att, **kw)
    return TelemetryRecorder(path, meta=meta, **kw)
