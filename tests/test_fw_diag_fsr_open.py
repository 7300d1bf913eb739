# SPDX-License-Identifier: MIT
"""diagnostics.py's open-FSR rule (ADC_RAIL on the force channel in FORCE), on the MicroPython VM.

An FSR at the bottom rail while the finger presses (valve open, or bent to where F_i >= 0.3 N) is an open
divider: fault within FSR_OPEN_MS. A vented finger at rest in FORCE (a PI output still below the valve's
minimum pulse, nothing touching) has an unloaded FSR that reads the bottom rail as well: no fault."""

import json

import pytest

from vmrun import run_vm

SCRIPT = r"""
import json
from softhand_shared import protocol
from softhand_fw import diagnostics
class O:
    pass
def finger(duty, fi):
    f = O(); s = O(); f.sense = s; f.valve = O(); f.est = O(); f.pi = O()
    s.bend_raw = 30000; s.force_raw = 100; s.press_raw = -1; s.fm_mN = 0; s.press_Pa = 0
    f.state = protocol.STATE_FORCE
    f.valve.out_u16 = duty
    f.est.fi_mN = fi
    f.pi.e = 0; f.pi.u = duty; f.pi.u_max = 58982
    f.hold_tol_mN = lambda: 100
    f.target_mN = 0                      # the native check inlines hold_tol_mN from it
    return f
out = {}
for name, duty, fi in (("vented_at_rest", 0, 5), ("valve_open", 20000, 150), ("vented_but_bent", 0, 800)):
    f = finger(duty, fi)
    v = diagnostics.new()
    t = -1
    for k in range(200):                 # 1 s at 5 ms
        if diagnostics.check(f, v, 5) == protocol.FAULT_ADC_RAIL:
            t = (k + 1) * 5
            break
    out[name] = t
print("RESULT " + json.dumps(out))
"""


@pytest.mark.vm
def test_open_fsr_rule_needs_a_pressing_finger():
    out = json.loads(run_vm(SCRIPT, timeout=60).split("RESULT ", 1)[1])
    print("\nms to ADC_RAIL (-1 = none in 1 s): %s" % out)
    assert out["vented_at_rest"] == -1
    assert 0 < out["valve_open"] <= 105 and 0 < out["vented_but_bent"] <= 105
