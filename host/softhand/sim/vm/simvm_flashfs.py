"""The virtual board's flash filesystem: a host folder mounted as "/" with every path kept inside it.

A bare ``os.VfsPosix(folder)`` joins the folder and the path as given, so ``open("/../x")`` or
``open("../x")`` at "/" reaches the folder's parent: not a board. ``FlashVfs`` resolves "." and ".."
itself (".." at the root stays at the root, as on littlefs/FAT) and hands VfsPosix only normalised
absolute paths. ``ilistdir`` yields 4-tuples (name, type, inode, size) as a board's littlefs/FAT does
(VfsPosix gives 3-tuples, so ``mpremote fs ls`` would show every size as 0). Files opened are VfsPosix's
own file objects: reads and writes cost the same as without the wrapper.
Limit: a symlink inside the folder that points outside is followed (the flash folder is the user's own).
"""
import os

_S_IFDIR = 0x4000
_S_IFREG = 0x8000
_EROFS = 30
_ENOTDIR = 20


class FlashVfs:
    def __init__(self, folder):
        self._v = os.VfsPosix(folder)
        self._cwd = "/"
        self._ro = False

    def _p(self, path):
        """Normalised absolute path inside the flash ("/a/b"), from an absolute or cwd-relative one."""
        if not path.startswith("/"):
            path = self._cwd + "/" + path
        parts = []
        for s in path.split("/"):
            if s == "" or s == ".":
                continue
            if s == "..":
                if parts:
                    parts.pop()
            else:
                parts.append(s)
        return "/" + "/".join(parts)

    def _w(self):
        if self._ro:
            raise OSError(_EROFS)

    # the VFS protocol MicroPython's os module calls
    def mount(self, readonly, mkfs):
        self._ro = bool(readonly)

    def umount(self):
        pass

    def open(self, path, mode):
        if self._ro and ("w" in mode or "a" in mode or "+" in mode):
            raise OSError(_EROFS)
        return self._v.open(self._p(path), mode)

    def ilistdir(self, path):
        p = self._p(path)
        base = p if p.endswith("/") else p + "/"
        for e in self._v.ilistdir(p):
            size = 0
            if e[1] == _S_IFREG:
                try:
                    size = self._v.stat(base + e[0])[6]
                except OSError:
                    pass
            yield (e[0], e[1], e[2], size)

    def stat(self, path):
        return self._v.stat(self._p(path))

    def statvfs(self, path):
        return self._v.statvfs(self._p(path))

    def mkdir(self, path):
        self._w()
        self._v.mkdir(self._p(path))

    def rmdir(self, path):
        self._w()
        self._v.rmdir(self._p(path))

    def remove(self, path):
        self._w()
        self._v.remove(self._p(path))

    def rename(self, old, new):
        self._w()
        # The unix port's VfsPosix.rename roots both paths in one shared buffer, so two absolute paths
        # collide (ENOENT; the firmware's atomic calibration write renames). A rooted old path and a new
        # path relative to the real working directory, set to the flash root here, are both correct.
        self._v.chdir("/")
        self._v.rename(self._p(old), self._p(new)[1:])

    def chdir(self, path):
        p = self._p(path)
        if not self._v.stat(p)[0] & _S_IFDIR:
            raise OSError(_ENOTDIR)
        self._cwd = p

    def getcwd(self):
        return self._cwd
