# SPDX-License-Identifier: MIT
"""Calibration and bench commands: ``params``, ``sweep <1|2|3|all> <cycles>``, ``raw``, ``duty <finger> <u16>``
(DESIGN "Wire protocol"). Loaded by commands.py for one of these commands and dropped after it, so a
working hand's heap does not hold them. All of them work without a valid calibration (the thesis ran its
sweep before any model existed); they are open loop and bounded by the same limits as everything else.

``run(cmds, name, args)`` -> the reply's JSON object, or raises protocol.ProtocolError
(commands.py turns it into the ``ERR`` reply).
"""
from softhand_shared import protocol as P

from . import config
from .finger import IDLE, MANUAL
from .params import KEYS


def run(cmds, name, args):
    if name == "params":
        return cmd_params(cmds, args)
    if name == "sweep":
        return cmd_sweep(cmds, args)
    if name == "raw":
        return cmd_raw(cmds, args)
    return cmd_duty(cmds, args)


def cmd_params(cmds, args):
    p = cmds.ctl.params
    return {e[0]: [getattr(p, e[1]), e[2], e[3]] for e in KEYS}


def cmd_sweep(cmds, args):
    h = cmds.ctl.hand
    if args[0] == "all":
        which = (0, 1, 2)
    else:
        which = (P.parse_int(args[0], 1, 3, "finger") - 1,)
    cycles = P.parse_int(args[1], 1, 100, "cycles")
    if h.fault_code:
        raise P.ProtocolError(P.ERR_STATE, "fault %s latched; send clear" % P.FAULT_NAMES[h.fault_code])
    if not h.idle():
        raise P.ProtocolError(P.ERR_STATE, "hand is %s; release first" % P.STATE_NAMES[h.state])
    for i in which:
        h.fingers[i].sweep(cycles)
    p = cmds.ctl.params
    per_cycle_ms = (2 * ((p.sweep_max_u16 - 1) // p.ramp_step_u16 + 1) + 1) * p.ramp_period_ms + config.SWEEP_REST_MS
    return {"fingers": [i + 1 for i in which], "cycles": cycles, "duration_ms": cycles * per_cycle_ms,
            "calib": bool(h.calib_ok)}


def cmd_raw(cmds, args):
    b = cmds.ctl.board
    n = 16
    out = {}
    for name, chans in (("bend", b.bend), ("force", b.force), ("press", b.press)):
        if chans is None:
            out[name] = [-1, -1, -1]
            continue
        vals = []
        for ch in chans:
            s = 0
            for _ in range(n):
                s += ch.read_u16()
            vals.append((s + n // 2) // n)
        out[name] = vals
    out["samples"] = n
    return out


def cmd_duty(cmds, args):
    h = cmds.ctl.hand
    i = P.parse_int(args[0], 1, 3, "finger") - 1
    d = P.parse_int(args[1], 0, cmds.ctl.params.max_closure_u16, "duty_u16")
    if h.fault_code:
        raise P.ProtocolError(P.ERR_STATE, "fault %s latched; send clear" % P.FAULT_NAMES[h.fault_code])
    f = h.fingers[i]
    if f.state != IDLE and f.state != MANUAL or h.grasping():
        raise P.ProtocolError(P.ERR_STATE, "finger %d is %s; release first" % (i + 1, P.STATE_NAMES[f.state]))
    f.manual(d)
    return {"finger": i + 1, "duty_u16": d}
