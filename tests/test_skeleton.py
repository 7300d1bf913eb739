# SPDX-License-Identifier: MIT
"""The skeleton itself: every package imports on CPython and the VM runs the shared code."""

from vmrun import run_vm


def test_packages_import_on_cpython():
    import softhand_shared  # noqa: F401


def test_vm_runs_and_sees_firmware():
    out = run_vm("import sys; import softhand_fw.profiles as p; print(sys.implementation.name, sorted(p.PROFILES))")
    assert out.split()[0] == "micropython"
    assert "pico" in out and "esp32s3" in out
