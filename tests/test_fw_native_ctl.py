# SPDX-License-Identifier: MIT
"""softhand_fw/_native_ctl.py (the control step's machine-code kernels) against the pure-Python references, on
the real MicroPython VM (x64 native emitter).

- the PI: ``pi_update`` against ``PI.update_py`` over random runs of the three parameterisations (ctl 0, the
  thesis PI, which must stay bit-identical, ctl 1 and ctl 2, the feedforward with its re-identification and
  controller switches while holding), random gains, integral times, setpoint weights, hold
  gains, output ceilings, bumpless and plain starts, target steps and forces anywhere in and past the +-50 N
  clamp: every output and every field of the controller after every step;
- the finger, hand, controller and LED kernels run inside whole control steps in
  tests/test_fw_native.py::test_vm_whole_step_native_identical_to_reference (both sides, all fields).
"""

import pytest

from vmrun import VM_RNG, run_vm, vm_available

pytestmark = [
    pytest.mark.vm,
    pytest.mark.timeout(300),
    pytest.mark.skipif(not vm_available(), reason="MicroPython VM not installed"),
]

_PI_CODE = r"""
from softhand_fw import _native as _fwn
_fwn.KEEP_REFERENCES = True
from softhand_fw import pi, _native_ctl
print(pi.PI.update is _native_ctl.pi_update)

%(rng)s
FIELDS = ("u", "e", "ef", "qn", "quiet", "r", "i_q10", "kp_now", "ki_now", "ctl", "kp", "ki_step",
          "kp_hold", "ki_hold")
def fields(c):
    return [getattr(c, k) for k in FIELDS] + (list(c.ff) if c.ff is not None else [])

rng = Rng(%(seed)d)
steps = 0
diff = 0
first = None
quiet = 0
sat = 0
learned = 0
for run in range(%(runs)d):
    a = pi.PI(rng.next(65536))
    b = pi.PI(a.u_max)
    ctl = run %% 3
    if ctl == 2:
        g = (rng.next(20001), 20 + rng.next(9981), 1 + rng.next(100), 1 + rng.next(20000), 5 + rng.next(1996),
             rng.next(401))
        if run %% 6 == 2:
            g = (6554, 120, 10, 4500, 60, 40)    # the defaults (quiet phase, learning)
        a.set_ff(*g)
        b.set_ff(*g)
    elif ctl:
        g = (rng.next(20001), 20 + rng.next(9981), rng.next(101), 1 + rng.next(100))
        if run %% 4 == 1:
            g = (6554, 120, 50, 10)          # the defaults (quiet phase)
        a.set_2dof(*g)
        b.set_2dof(*g)
    else:
        g = (rng.next(20001), rng.next(10001))
        if run %% 4 == 0:
            g = (6554, 983)                  # the thesis's gains
        a.set_thesis(*g)
        b.set_thesis(*g)
    u0 = rng.pm(70000)
    r = rng.next(20000)
    y = rng.pm(20000)
    if run %% 3:
        a.reset(u0)
        b.reset(u0)
    else:
        a.reset_bumpless(max(0, min(u0, a.u_max)), r, y)
        b.reset_bumpless(max(0, min(u0, a.u_max)), r, y)
    for k in range(%(nsteps)d):
        m = rng.next(100)
        if m < 3:
            r = rng.next(50001)              # a new target
        if m < 10:
            y = rng.pm(120000)               # a jump, past the +-50 N clamp too
        elif m < 60:
            y = r + rng.pm(150)              # near the target: the quiet phase
        else:
            y += rng.pm(400)
        if k == 150 and ctl == 1:            # a parameter change while holding (bumpless)
            g = (rng.next(20001), 20 + rng.next(9981), rng.next(101), 1 + rng.next(100))
            a.set_2dof(*g)
            b.set_2dof(*g)
        if k == 150 and ctl == 2:            # a switch ctl 2 -> 1 -> 2 while holding
            a.set_2dof(6554, 120, 50, 10)
            b.set_2dof(6554, 120, 50, 10)
        if k == 200 and ctl == 2:
            a.set_ff(*g)
            b.set_ff(*g)
        ua = a.update(r, y)
        ub = b.update_py(r, y)
        steps += 1
        quiet += a.quiet
        sat += ua == a.u_max or ua == 0
        if ua != ub or fields(a) != fields(b):
            diff += 1
            if first is None:
                first = (run, k, r, y, fields(a), fields(b))
        learned += ctl == 2 and a.ff[4] != a.ff[5]   # pi._FF_H, _FF_HNOM
print(steps, diff, quiet, sat, learned)
print(first)
"""


def test_vm_pi_kernel_identical_to_reference():
    out = (
        run_vm(_PI_CODE % {"seed": 20261218, "runs": 400, "nsteps": 300, "rng": VM_RNG}, heapsize="2m", timeout=280)
        .rstrip("\n")
        .split("\n")
    )
    assert out[0] == "True"  # the kernel is what PI.update runs on this port
    steps, diff, quiet, sat, learned = (int(x) for x in out[1].split())
    print(out)
    assert steps == 400 * 300
    assert diff == 0, out[2]
    assert quiet > 200 and sat > 1000  # the quiet phase and saturation were exercised
    assert learned > 100  # ctl 2 re-identified its plant slope in some runs
