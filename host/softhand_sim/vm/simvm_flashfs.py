# SPDX-License-Identifier: MIT
"""The virtual board's flash filesystem: a host folder mounted as "/" with every path kept inside it.

A bare ``os.VfsPosix(folder)`` joins the folder and the path as given, so ``open("/../x")`` or
``open("../x")`` at "/" reaches the folder's parent: not a board. ``FlashVfs`` resolves "." and ".."
itself (".." at the root stays at the root, as on littlefs/FAT) and hands VfsPosix only normalised
absolute paths. ``ilistdir`` yields 4-tuples (name, type, inode, size) as a board's littlefs/FAT does
(VfsPosix gives 3-tuples, so ``mpremote fs ls`` would show every size as 0). Files opened are VfsPosix's
own file objects: reads and writes cost the same as without the wrapper. Kept small (about 2 KB of heap)
and allocation-free on the common paths: the VM heap is shared with the firmware.
Limit: a symlink inside the folder that points outside is followed (the flash folder is the user's own).
"""
import os


class FlashVfs:
    def __init__(self, folder):
        self._v = os.VfsPosix(folder)
        self._cwd = "/"

    def _p(self, path):
        """Normalised absolute path inside the flash ("/a/b"), from an absolute or cwd-relative one.
        Paths without ".." (every import probe, every firmware file) allocate nothing or one string:
        the VFS calls this for each of them and the VM heap is the firmware's."""
        if ".." not in path:
            if path[:1] == "/":
                return path
            if self._cwd == "/":
                return "/" + path
        if path[:1] != "/":
            path = self._cwd + "/" + path
        parts = []
        for s in path.split("/"):
            if s == "..":
                if parts:
                    parts.pop()
            elif s and s != ".":
                parts.append(s)
        return "/" + "/".join(parts)

    def mount(self, readonly, mkfs):
        pass

    def umount(self):
        pass

    # the frequent calls as methods (no per-call closure)
    def stat(self, path):
        return self._v.stat(self._p(path))

    def open(self, path, mode):
        return self._v.open(self._p(path), mode)

    def __getattr__(self, name):
        # statvfs, mkdir, rmdir, remove: VfsPosix's, with the path normalised
        f = getattr(self._v, name)
        return lambda path, *a: f(self._p(path), *a)

    def rename(self, old, new):
        # VfsPosix.rename joins both paths in one shared buffer: with both absolute the old one is lost
        # (ENOENT); the new path relative to the root lands in the same place. VfsPosix hands a relative
        # path to the OS as is, so the process's working directory must be the root: chdir there first
        # (os.chdir on this mount moves only self._cwd, and the VM may have started anywhere).
        self._v.chdir("/")
        self._v.rename(self._p(old), self._p(new)[1:])

    def ilistdir(self, path):
        p = self._p(path).rstrip("/") + "/"
        for e in self._v.ilistdir(p):
            yield (e[0], e[1], e[2], self._v.stat(p + e[0])[6] if e[1] == 0x8000 else 0)

    def chdir(self, path):
        p = self._p(path)
        if not self._v.stat(p)[0] & 0x4000:
            raise OSError(20)   # ENOTDIR
        self._cwd = p

    def getcwd(self):
        return self._cwd
