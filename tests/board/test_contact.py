# SPDX-License-Identifier: MIT
"""Contact detection (board/softhand_fw/contact.py): the threshold on F_c, measured from the lowest F_c since
the approach began, so an FSR still reading a load it has just shed is not contact. The same script runs on
CPython and on the MicroPython VM (integer inputs from an integer PRNG, so both see the same samples) and
must give the same step numbers, under heap_lock on the VM."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vmrun import BOARD, ROOT, SHARED, run_vm

SCRIPT_PATH = Path(__file__).resolve().parent / "vm" / "cases_contact.py"  # the VM script, a real file
SCRIPT = SCRIPT_PATH.read_text()
SCRIPT_BANDS = (SCRIPT_PATH.parent / "cases_contact_bands.py").read_text()


def _parse(text):
    return json.loads(text.split("RESULT ", 1)[1])


def _cpython(script=SCRIPT):
    env = {"PYTHONPATH": "%s:%s" % (BOARD, SHARED)}
    p = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        env=dict(__import__("os").environ, **env),
    )
    assert p.returncode == 0, p.stderr
    return _parse(p.stdout)


@pytest.mark.vm
def test_contact_base_on_vm_and_cpython():
    vm = _parse(run_vm(SCRIPT, timeout=60))
    cp = _cpython()
    print("\nVM %s\nCPython %s" % (vm, cp))
    assert vm == cp
    # rested: exactly the thesis threshold rule, 3 consecutive samples above it
    k, base = vm["rested"]
    assert base <= 0 and k == vm["rested_first_over"] + 2, vm  # (a base below 0 is not subtracted)
    # a decaying offset above the threshold is never taken for contact
    assert vm["decaying"][0] == -1 and vm["decaying"][1] > 0, vm
    # an object on top of the offset is found, one threshold above the lowest reading so far
    k, base = vm["offset_then_object"]
    assert k > 400 and base > 0, vm
    rise = (k - 400) * 20
    assert 300 - 60 <= rise - (vm["offset_at_400"] - base) <= 300 + 80, (rise, base, vm)


@pytest.mark.vm
def test_band_thresholds_and_cusum_on_vm_and_cpython():
    """det 1 (issue 14): the angle band picks the threshold; the CUSUM catches a sustained force below it."""
    vm = _parse(run_vm(SCRIPT_BANDS, timeout=60))
    cp = _cpython(SCRIPT_BANDS)
    print("\nVM %s\nCPython %s" % (vm, cp))
    assert vm == cp
    assert vm["nbands"] == 3
    assert vm["free"] == [-1, 0], vm
    # 450 mN: above the 200 and 400 mN bands' thresholds at once (3 samples), not the 600 mN band's
    assert vm["step1000"] == [102, 2] and vm["step4500"] == [102, 2], vm
    k, fired = vm["step9000"]
    assert fired == 3 and 101 <= k <= 104, vm  # the CUSUM, not the 600 mN band: (450 - 100) * 5 ms per step
    k, fired = vm["cusum"]
    assert fired == 3 and 100 < k < 200, vm  # 80 mN/step over k: 5000 / (80 * 5) ~ 13 steps
