# SPDX-License-Identifier: MIT
"""Fake ``watchdog``: WatchDogMode and WatchDogTimeout (the timer itself is microcontroller.watchdog)."""


class WatchDogMode:
    RAISE = "RAISE"
    RESET = "RESET"


class WatchDogTimeout(Exception):
    pass
