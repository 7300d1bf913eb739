# SPDX-License-Identifier: MIT
"""Fake ``storage``: remount("/", readonly) and getmount("/").readonly over the mounted CIRCUITPY folder.

CircuitPython only allows remount in boot.py; here any time (tests call it where boot.py would).
"""

import _cpworld as W


class _Mount:
    @property
    def readonly(self):
        return W.readonly


def remount(mount_path, readonly=False, *, disable_concurrent_write_protection=False):
    if mount_path != "/":
        raise OSError(19)  # ENODEV
    if W.flash_dir is not None:
        W.mount(W.flash_dir, readonly)
    else:
        W.readonly = readonly


def getmount(mount_path):
    return _Mount()


def disable_usb_drive():
    pass


def enable_usb_drive():
    pass
