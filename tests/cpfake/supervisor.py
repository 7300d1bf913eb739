# SPDX-License-Identifier: MIT
"""Fake ``supervisor``: ticks_ms() wrapping at 2**29 (started near the wrap), runtime, reload."""

import _cpworld as W


def ticks_ms():
    return W.cp_ticks_ms()


class _Runtime:
    autoreload = True

    @property
    def usb_connected(self):
        return True

    @property
    def serial_connected(self):
        return True

    @property
    def serial_bytes_available(self):
        import usb_cdc

        return usb_cdc.console.in_waiting


runtime = _Runtime()


def reload():
    raise SystemExit("supervisor.reload()")


def disable_autoreload():
    runtime.autoreload = False
