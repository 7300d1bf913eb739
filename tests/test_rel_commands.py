# SPDX-License-Identifier: MIT
"""Reliability, bad input into the firmware's command path (issue 7 "Bad input: Commands").

The REAL firmware controller (softhand_fw.app.build via tests/fwplant.Rig: the integer plant and fake
machine of the closed-loop tests) is fed garbage three ways:

1. CPython + hypothesis, through ``Controller.handle_line`` (what the main loop calls per line) and through
   ``Controller.poll_serial`` (the byte path: LineReader, overlong and truncated lines), in three hand
   states: idle (calibrated), holding an object at target, and with a fault latched;
2. the same checks on the MicroPython VM (a few hundred seeded random inputs, on the VM's own ints/strings);
3. (test_rel_vboard.py) a random byte stream into the virtual board's serial port while it holds a cup.

After every invalid input: the reply is ``ERR <cmd|?> <code> <message>`` with a code from the protocol's
list and a non-empty message naming what was wrong; the hand's state, targets, parameters, latched fault,
valve requests and the PWM duties actually written are exactly what they were (a "state snapshot"); no
exception escapes (an escape would end the main loop = a reboot to the REPL); ``status`` still answers OK.
Only one documented exception to "nothing changes": a ``calib commit`` that is refused discards the open
upload (the host must start again with ``calib begin``), so the upload buffer is left out of the snapshot
for that one command.
"""

import copy
import json
import sys

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from softhand_shared import protocol as P

from vmrun import run_vm

FUZZ = settings(
    max_examples=1500,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
COUNTS = {}


# ------------------------------------------------------------------------------------------- rigs
def _snapshot(rig):
    """Everything an invalid command must not change (CPython and VM agree on this code)."""
    from softhand_fw.params import KEYS

    c = rig.ctl
    h = c.hand
    s = [
        h.state,
        h.fault_code,
        h.fault_finger,
        h.fault_channel,
        h.preset_idx,
        h.last_preset,
        list(h.targets),
        h.calib_ok,
        h.calib_checksum,
        c.tele_hz,
    ]
    for f in h.fingers:
        s += [f.state, f.status, f.target_mN, f.req_u16, f.valve.out_u16, f.manual_u16, f.cycles, f.fault_code]
    p = c.params
    s += [getattr(p, k[1]) for k in KEYS]
    s += rig.duties()
    return s


def _upload(rig):
    u = rig.ctl.cmds
    if u is None:  # commands.py not loaded yet (lazy: loaded at the first host line)
        return [True, 0, ""]
    return [u.up is None, u.up_n, u.up_crc]


def _make_rigs(tmp):
    import fwplant
    from softhand_shared import calib

    path = str(tmp / "calib.json")
    with open(path, "w") as f:
        f.write(calib.dumps(fwplant.test_calibration()))
    idle = fwplant.Rig(path)
    hold = fwplant.Rig(path)
    for f in hold.plant.fingers:
        f.obj_cdeg = 3000
    assert hold.cmd("grasp plastic_cup").startswith("OK grasp")
    hold.run_ms(12000)
    assert [f.status for f in hold.ctl.hand.fingers] == [P.STATUS_HOLDING] * 3, "the holding rig must hold"
    fault = fwplant.Rig(path)
    for f in fault.plant.fingers:
        f.obj_cdeg = 3000
    fault.cmd("grasp plastic_cup")
    fault.run_ms(3000)
    fault.plant.fingers[1].bend_override = 0  # open bend divider on finger 2 -> ADC_RAIL
    fault.run_ms(200)
    assert fault.ctl.hand.fault_code == P.FAULT_ADC_RAIL
    for r in (idle, hold, fault):
        r.ctl.drain_events()
    return {"idle": idle, "hold": hold, "fault": fault}


@pytest.fixture(scope="module")
def rigs(tmp_path_factory):
    return _make_rigs(tmp_path_factory.mktemp("relcmd"))


def _copy(rig):
    """deepcopy of a rig; modules it refers to (os, calib) are shared, not copied."""
    memo = {id(m): m for m in list(sys.modules.values()) if m is not None}
    return copy.deepcopy(rig, memo)


class _Work:
    """A working copy of a base rig; re-copied after a valid command may have changed it."""

    def __init__(self, base):
        self.base = base
        self.rig = _copy(base)
        self.dirty = False

    def get(self):
        if self.dirty:
            self.rig = _copy(self.base)
            self.dirty = False
        return self.rig


def _check_err(reply, line, expect=None):
    assert reply.endswith(b"\n") and reply.count(b"\n") == 1, (line, reply)
    parts = reply.decode("ascii").rstrip("\n").split(" ", 3)
    assert parts[0] == "ERR" and len(parts) == 4, (line, reply)
    assert parts[2] in P.ERR_CODES, (line, reply)
    assert len(parts[3]) >= 5, ("the message must say what was wrong", line, reply)
    if expect is not None:
        assert parts[2] in expect, ("wrong error code", line, reply, expect)
    return parts[2]


def _feed(work, line, expect=None, must_fail=True):
    """One line into handle_line; checks the no-change contract for an ERR; returns the reply bytes."""
    rig = work.get()
    before = _snapshot(rig)
    up_before = _upload(rig)
    try:
        reply = rig.ctl.handle_line(line)
    except Exception as e:  # noqa: BLE001  an escape ends the main loop on a board
        raise AssertionError("exception escaped handle_line(%r): %r" % (line, e))
    assert isinstance(reply, (bytes, bytearray)), reply
    if reply.startswith(b"OK "):
        assert not must_fail, ("accepted an invalid command", line, reply)
        work.dirty = True
        return reply
    code = _check_err(reply, line, expect)
    assert _snapshot(rig) == before, ("an invalid command changed the hand", line, reply)
    if not (line.startswith(b"calib commit") and code in (P.ERR_CALIB, P.ERR_IO, P.ERR_RANGE)):
        assert _upload(rig) == up_before, ("an invalid command changed the upload", line, reply)
    st_reply = rig.ctl.handle_line(b"status")
    assert st_reply.startswith(b"OK status "), st_reply
    json.loads(st_reply[10:])
    return reply


def _count(name, n=1):
    COUNTS[name] = COUNTS.get(name, 0) + n


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    print("\nreliability command fuzz, inputs tried:", json.dumps(COUNTS, sort_keys=True))


# ------------------------------------------------------------------------------------------- strategies
NAMES = sorted(P.COMMANDS)
BAD_NUMS = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "Infinity",
    "1e3",
    "1.5",
    "0x10",
    "+5",
    "1_000",
    "--1",
    "-",
    "",
    "5 ",
    "\u00b5",
    "99999999999",
    "12345678901",
    str(2**31),
    str(-(2**31)),
    str(10**30),
    "0.0",
    "1,5",
    "abc",
    "\x00",
    "\t1",
]
INTS = st.integers(-(2**40), 2**40).map(str)
TOKEN = st.one_of(
    st.sampled_from(BAD_NUMS),
    INTS,
    st.text(st.characters(min_codepoint=33, max_codepoint=126), min_size=1, max_size=12),
    st.sampled_from(
        list(P.PRESET_NAMES) + ["all", "begin", "data", "commit", "abort", "show", "kp", "ceiling", "tele"]
    ),
)


def _enc(s):
    return s.encode("utf-8", "surrogatepass") if isinstance(s, str) else s


# ------------------------------------------------------------------------------------------- 1. random bytes
@FUZZ
@given(data=st.binary(min_size=0, max_size=400), state=st.sampled_from(["idle", "hold", "fault"]))
def test_random_bytes_lines(rigs, data, state):
    """1500 random byte strings (0..400 bytes, any value) as one line each, in idle/hold/fault."""
    w = _WORK[state](rigs)
    _count("random_bytes_lines")
    r = _feed(w, data, must_fail=False)
    if r.startswith(b"OK"):
        _count("random_bytes_lines_valid_by_chance")


_WORKS = {}


def _work_for(state):
    def get(rigs):
        if state not in _WORKS:
            _WORKS[state] = _Work(rigs[state])
        return _WORKS[state]

    return get


_WORK = {s: _work_for(s) for s in ("idle", "hold", "fault")}


# ------------------------------------------------------------------------------------------- 2. structured
@FUZZ
@given(
    name=st.one_of(st.sampled_from(NAMES), st.text(min_size=1, max_size=10)),
    args=st.lists(TOKEN, max_size=5),
    state=st.sampled_from(["idle", "hold", "fault"]),
)
def test_structured_garbage(rigs, name, args, state):
    """1500 known/unknown command names with 0..5 arguments drawn from numbers in and far out of range,
    non-numbers (NaN, inf, 1e3, 0x10, +5, 1.5, text, NUL, tab), presets and sub-commands. Valid ones may
    run (the copy is then refreshed); every refusal must change nothing and name the problem."""
    w = _WORK[state](rigs)
    line = " ".join([name] + args)
    _count("structured")
    _feed(w, _enc(line), must_fail=False)


@settings(
    max_examples=600,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(name=st.sampled_from(NAMES), extra=st.integers(1, 4), state=st.sampled_from(["idle", "hold", "fault"]))
def test_wrong_arity(rigs, name, extra, state):
    """600 commands with too many (or, for grasp, 2) arguments: ERR arity, nothing changes."""
    lo, hi = P.COMMANDS[name]
    n = hi + extra if extra < 4 or name != "grasp" else 2
    args = ["1"] * n
    if name == "calib":
        args = ["show"] + ["1"] * extra
    _count("wrong_arity")
    _feed(_WORK[state](rigs), _enc(" ".join([name] + args)), expect=(P.ERR_ARITY,))


@settings(
    max_examples=800,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    which=st.sampled_from(["grasp", "target"]),
    vals=st.lists(
        st.one_of(
            st.integers(-(2**31), -1),
            st.integers(5000, 2**31),
            st.sampled_from([-1, 5000, 5001, 50000, 999999999, 10**10, -(10**10)]),
        ),
        min_size=1,
        max_size=3,
    ),
    good=st.lists(st.integers(1, 4999), min_size=3, max_size=3),
    pos=st.permutations([0, 1, 2]),
    state=st.sampled_from(["idle", "hold"]),
)
def test_out_of_range_targets(rigs, which, vals, good, pos, state):
    """800 grasp/target commands with 1..3 forces negative or at/above the 5000 mN force ceiling (up to
    +-2**31 and beyond 10 digits): ERR range (or parse for > 10 digits), no actuation change.
    Refusals that come first for the state (target while idle, grasp while holding) are ERR state."""
    t = list(good)
    for k, v in zip(pos, vals):
        t[k] = v
    line = "%s %d %d %d" % (which, t[0], t[1], t[2])
    expect = (P.ERR_RANGE, P.ERR_PARSE)
    _count("out_of_range_targets")
    _feed(_WORK[state](rigs), line.encode(), expect=expect)


WRONG_STATE = {
    "idle": ["target 500 500 1000", "calib commit", "calib data 00"],
    "hold": [
        "grasp plastic_cup",
        "grasp 100 100 200",
        "sweep all 1",
        "sweep 2 3",
        "duty 1 20000",
        "duty 3 0",
        "calib data 00",
    ],
    "fault": ["grasp plastic_cup", "target 500 500 1000", "sweep 1 1", "duty 1 20000", "grasp 1 1 2"],
}


def test_commands_in_the_wrong_state(rigs):
    """Every command that the state forbids (target while idle, grasp/sweep/duty while holding, anything
    actuating with a fault latched, calib data/commit with no upload open): ERR state/calib/busy, nothing
    changes, and the holding hand keeps holding (checked by stepping 1 s afterwards)."""
    n = 0
    for state, lines in WRONG_STATE.items():
        w = _Work(rigs[state])
        for line in lines:
            _feed(w, line.encode(), expect=(P.ERR_STATE, P.ERR_BUSY, P.ERR_CALIB))
            n += 1
        if state == "hold":
            w.rig.run_ms(1000)
            assert [f.status for f in w.rig.ctl.hand.fingers] == [P.STATUS_HOLDING] * 3
    _count("wrong_state", n)
    print("wrong-state commands tried: %d" % n)


# ------------------------------------------------------------------------------------------- 3. serial bytes
class FakeSerial:
    """hal.Serial's interface: read_into from a byte script, write collects replies."""

    def __init__(self, data):
        self.data = bytes(data)
        self.i = 0
        self.out = bytearray()

    def read_into(self, buf):
        n = min(len(buf), len(self.data) - self.i)
        buf[:n] = self.data[self.i : self.i + n]
        self.i += n
        return n

    def write(self, buf, n):
        self.out += bytes(buf[:n])
        return True


@settings(
    max_examples=800,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    chunks=st.lists(
        st.one_of(
            st.binary(max_size=300),
            st.just(b"\n"),
            st.just(b"\r\n"),
            st.binary(min_size=161, max_size=600).map(lambda b: b.replace(b"\n", b"x")),
            st.sampled_from([b"gra", b"sp plas", b"tic_cup", b"target 1", b"tele 10"]),
        ),
        max_size=8,
    ),
    state=st.sampled_from(["idle", "hold", "fault"]),
)
def test_serial_byte_stream(rigs, chunks, state):
    """800 random byte streams (random bytes, overlong lines > 160 bytes, truncated command fragments,
    bare CR/LF) through Controller.poll_serial, the main loop's input path, with control steps in between.
    0x03 is excluded (Ctrl-C belongs to the REPL, DESIGN "Wire protocol"). One ERR per bad line, never a
    reply for a blank line, and when no reply was OK nothing changed."""
    w = _Work(rigs[state]) if state != "hold" else _WORK["hold"](rigs)
    rig = w.get()
    # the stream always ends with a newline so that the next example starts with an empty reader (a
    # truncated line merely waits for its newline and then joins what follows: one bad line, one ERR)
    data = b"".join(chunks).replace(b"\x03", b"") + b"\n"
    before = _snapshot(rig)
    ser = FakeSerial(data)
    _count("serial_streams")
    _count("serial_bytes", len(data))
    try:
        while ser.i < len(ser.data):
            rig.ctl.poll_serial(ser)
    except Exception as e:  # noqa: BLE001
        raise AssertionError("exception escaped poll_serial: %r on %r" % (e, data))
    replies = [l for l in bytes(ser.out).split(b"\n") if l]
    # count the lines the reader completed: non-empty (after dropping CR) lines ended by LF
    lines = data.split(b"\n")[:-1]
    expect = [l for l in lines if l.replace(b"\r", b"")]
    assert len(replies) == len(expect), (data, replies)
    if any(r.startswith(b"OK ") for r in replies):
        w.dirty = True
        return
    for r, l in zip(replies, expect):
        _check_err(r + b"\n", l)
    assert _snapshot(rig) == before, ("invalid serial input changed the hand", data)
    assert rig.ctl.handle_line(b"status").startswith(b"OK status")


# ------------------------------------------------------------------------------------------- 4. on the VM
VM_SCRIPT = r"""
import json, random
import fwplant
from softhand_shared import protocol as P, calib
from softhand_fw.params import KEYS
PATH = %(path)r
f = open(PATH, "w"); f.write(calib.dumps(fwplant.test_calibration())); f.close()

def snap(rig):
    c = rig.ctl; h = c.hand
    s = [h.state, h.fault_code, h.fault_finger, h.preset_idx, list(h.targets), h.calib_ok, c.tele_hz]
    for f in h.fingers:
        s += [f.state, f.status, f.target_mN, f.req_u16, f.valve.out_u16, f.manual_u16]
    s += [getattr(c.params, k[1]) for k in KEYS]
    s += rig.duties()
    return s

rig = fwplant.Rig(PATH)
for f in rig.plant.fingers:
    f.obj_cdeg = 3000
rig.cmd("grasp plastic_cup")
rig.run_ms(12000)
assert [f.status for f in rig.ctl.hand.fingers] == [3, 3, 3]
rig.ctl.drain_events()
random.seed(%(seed)d)
NAMES = ["grasp", "target", "tele", "set", "duty", "sweep", "calib", "get"]  # every command with arguments
BAD = ["nan", "inf", "-inf", "1e3", "1.5", "0x10", "+5", "-", "99999999999", "2147483648", "-2147483649",
       "5000", "-1", "abc", "1_0", "10000000000000000000000"]
counts = {"lines": 0, "err": 0, "ok": 0, "bytes_lines": 0}
codes = {}
for i in range(%(n)d):
    k = i %% 3
    if k == 0:      # random bytes, 0..300 long, any value but LF
        n = random.getrandbits(9) %% 301
        line = bytes(random.getrandbits(8) for _ in range(n)).replace(b"\n", b"")
        counts["bytes_lines"] += 1
    elif k == 1:    # a known name with bad numbers
        nm = NAMES[random.getrandbits(8) %% len(NAMES)]
        na = 1 + random.getrandbits(3) %% 4
        line = " ".join([nm] + [BAD[random.getrandbits(8) %% len(BAD)] for _ in range(na)]).encode()
    else:           # out-of-range targets while holding
        v = [500, 500, 1000]
        v[random.getrandbits(2) %% 3] = (-1, 5000, -2147483648, 2147483647, 9999999999)[random.getrandbits(3) %% 5]
        line = ("%%s %%d %%d %%d" %% ("grasp" if random.getrandbits(1) else "target", v[0], v[1], v[2])).encode()
    b = snap(rig)
    r = rig.ctl.handle_line(line)
    counts["lines"] += 1
    if r.startswith(b"OK "):
        counts["ok"] += 1
        raise SystemExit("VM accepted %%r -> %%r" %% (line, r))
    p = r.decode().rstrip("\n").split(" ", 3)
    assert p[0] == "ERR" and len(p) == 4 and p[2] in P.ERR_CODES and len(p[3]) >= 5, (line, r)
    if k == 2:
        assert p[2] in ("range", "parse"), (line, r)
    codes[p[2]] = codes.get(p[2], 0) + 1
    assert snap(rig) == b, (line, r)
    counts["err"] += 1
    if i %% 50 == 49:
        rig.run_ms(100)
assert rig.ctl.handle_line(b"status").startswith(b"OK status")
rig.run_ms(1000)
assert [f.status for f in rig.ctl.hand.fingers] == [3, 3, 3]
print("RESULT " + json.dumps({"counts": counts, "codes": codes}))
"""


@pytest.mark.vm
@pytest.mark.timeout(200)
def test_fuzz_on_the_vm(tmp_path):
    """600 seeded random inputs (200 random byte lines, 200 known names with bad numbers, 200 out-of-range
    targets) into handle_line of the firmware on the MicroPython VM while it holds an object; the same
    checks; then it still holds after 1 s more."""
    import fwplant

    lib = fwplant.compile_mpy(tmp_path / "lib")
    out = run_vm(
        VM_SCRIPT % {"path": str(tmp_path / "calib.json"), "seed": 7, "n": 600}, path=[lib], heapsize="1m", timeout=180
    )
    res = json.loads(out.split("RESULT ", 1)[1])
    print("VM fuzz:", res)
    assert res["counts"] == {"lines": 600, "err": 600, "ok": 0, "bytes_lines": 200}
    _count("vm_lines", res["counts"]["lines"])
