# SPDX-License-Identifier: MIT
"""The ``softhand`` commands' exit codes (softhand.cli), also what library runs report (monitor.run_monitor).

- 0: done (for ``grasp --wait``: the hand is holding the object);
- 1: the board refused the request (``ERR`` reply: wrong state, out of range, bad calibration...) or the
  outcome was a failure (no object, fault, wait timed out, recording stopped by a full disk or a board reset);
- 2: usage error (bad options or values; nothing was sent);
- 3: board or protocol error (no port, port failed/unplugged, no answer, board at the REPL without the
  firmware running, protocol version mismatch, deploy failed).
"""

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_BOARD = 0, 1, 2, 3
