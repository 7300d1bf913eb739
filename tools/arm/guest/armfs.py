# SPDX-License-Identifier: MIT
"""A littlefs v2 filesystem on a RAM block device for the QEMU reference board (frozen by tools/arm/build.py).

The qemu port has no flash filesystem; the firmware's calibration store needs one (write, read back,
rename). ``mount(addr, nbytes)`` formats littlefs (VfsLfs2, the rp2 port's filesystem) on RAM at ``addr``
(free SRAM above the firmware's .bss, given by the host from the ELF's symbols: uctypes.bytearray_at), so
the disk's bytes are not in the GC heap, as a board's flash is not; littlefs's own buffers are, as on a
board. Without ``addr`` the disk is a bytearray on the heap. Mounted at "/", the working directory "/".
"""
import os
import vfs


class RAMBlockDev:
    """The block protocol of MicroPython's docs (extended interface: offsets and erase)."""

    def __init__(self, block_size, num_blocks, addr=None):
        self.block_size = block_size
        self.num_blocks = num_blocks
        if addr is None:
            self.data = bytearray(block_size * num_blocks)
        else:
            import uctypes
            self.data = uctypes.bytearray_at(addr, block_size * num_blocks)
        self.mv = memoryview(self.data)

    def readblocks(self, block_num, buf, offset=0):
        a = block_num * self.block_size + offset
        buf[:] = self.mv[a:a + len(buf)]

    def writeblocks(self, block_num, buf, offset=None):
        a = block_num * self.block_size + (offset or 0)
        self.mv[a:a + len(buf)] = buf

    def ioctl(self, op, arg):
        if op == 4:    # block count
            return self.num_blocks
        if op == 5:    # block size
            return self.block_size
        if op == 6:    # erase
            return 0
        return None


def mount(addr=None, nbytes=32768, block_size=512):
    bdev = RAMBlockDev(block_size, nbytes // block_size, addr)
    vfs.VfsLfs2.mkfs(bdev)
    vfs.mount(vfs.VfsLfs2(bdev), "/")
    os.chdir("/")
    return bdev
