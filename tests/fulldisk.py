# SPDX-License-Identifier: MIT
"""A file that fails like a full disk, for recorder tests where no tmpfs can be mounted."""

import errno
import os


class FullDisk:
    """Accepts ``limit`` bytes, then a partial write and OSError(ENOSPC), as a full disk does."""

    def __init__(self, path, limit):
        self.f = open(path, "wb", buffering=0)
        self.left = limit

    def write(self, data):
        if self.left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = min(len(data), self.left)
        self.left -= n
        return self.f.write(data[:n])

    def truncate(self, n):
        return self.f.truncate(n)

    def close(self):
        self.f.close()
