# SPDX-License-Identifier: MIT
"""Reliability: power cut while a calibration is written (issue 7 "Faults").

The real firmware on the MicroPython VM stores a calibration the way a host flashes one (``calib begin``,
``calib data``..., ``calib commit`` -> commands.py -> calstore.store). Every file operation the store makes
(open, each 64-byte piece of a write, close, stat, read, remove, rename) is a numbered *kill point*: a
wrapper around ``builtins.open`` and the controller's ``fs`` counts them and, at point K, SIGKILLs the VM
process itself (``kill -9 $PPID`` from os.system: no exception handler, no ``finally``, no flush, as a
power cut). Data written before the kill point is on the (host) disk exactly, as on a flash that completed
those writes. The board is then "powered up" again: a fresh VM builds the controller (calstore.load and its
recovery rules) and reports what calibration it has. For EVERY kill point, in two situations:

- replace: a good calibration OLD is installed (by the same path) and NEW is being flashed;
- first: the board had no calibration and NEW is being flashed;

the board after the restart has exactly OLD or NEW (checksums compared) -- or, in "first", no calibration
-- never a broken one, never a refusal to boot; and a second boot gives the same answer (the recovery
is stable). A further pass kills the *recovery itself* at every one of its file operations, for the
commit point and the two operations before it (where recovery has to finish the write: rename .new into
place, refresh /calib.json.good), the last operation (.good written) and one cut mid-write (the partial
.new is removed), and boots once more.
"""

import json
import os
import subprocess
from concurrent.futures import ThreadPoolExecutor

import pytest

from vmrun import BOARD, MICROPYTHON, ROOT, SHARED

pytestmark = [pytest.mark.vm, pytest.mark.timeout(240)]

HARNESS = r"""
import builtins, os, sys, json
import fwplant
from softhand_shared import calib
DIR = %(dir)r
KILL = %(kill)d          # kill at this file operation (1-based); 0 = never
MODE = %(mode)r          # "store" NEW, or "boot" (power-up only)
N = [0]
OPS = []
def point(what):
    N[0] += 1
    OPS.append(what)
    if N[0] == KILL:
        print("KILLPOINT %%d %%s" %% (N[0], what))
        os.system("kill -9 $PPID")
        while True:
            pass
_open = builtins.open
class KFile:
    def __init__(self, f):
        self.f = f
    def write(self, data):
        mv = memoryview(data)
        i = 0
        while i < len(mv):
            point("write@%%d" %% i)
            self.f.write(mv[i:i + 64])
            i += 64
        return len(mv)
    def read(self, *a):
        point("read")
        return self.f.read(*a)
    def close(self):
        point("close")
        self.f.close()
    def __enter__(self):
        return self
    def __exit__(self, *e):
        self.close()
def kopen(p, mode="r", *a):
    point("open " + p + " " + mode)
    return KFile(_open(p, mode, *a))
class KFs:
    def stat(self, p):
        point("stat " + p)
        return os.stat(p)
    def remove(self, p):
        point("remove " + p)
        return os.remove(p)
    def rename(self, a, b):
        point("rename %%s %%s" %% (a, b))
        return os.rename(a, b)
    def __getattr__(self, k):
        return getattr(os, k)
os.chdir(DIR)
builtins.open = kopen
from softhand_fw import app, profiles
prof = profiles.PROFILES["pico"]
plant = fwplant.Plant(fwplant.PLANT_DEFAULT)
m = fwplant.FakeMachine(plant, prof)
clk = fwplant.FakeClock(plant, m)
ctl = app.build(prof, clk, "calib.json", m, KFs())
h = ctl.hand
print("BOOT " + json.dumps({"ok": h.calib_ok, "checksum": h.calib_checksum, "source": h.calib_source,
                           "reason": h.calib_reason, "ops": N[0]}))
if MODE == "store":
    builtins.open = _open
    text = _open(%(new)r, "rb").read()
    builtins.open = kopen
    crc = calib.crc32_hex(text)
    N0 = N[0]
    r = ctl.handle_line(b"calib begin %%d %%s" %% (len(text), crc.encode()))
    assert r.startswith(b"OK"), r
    hx = "".join("%%02x" %% b for b in text)
    for i in range(0, len(hx), 128):
        r = ctl.handle_line(b"calib data " + hx[i:i + 128].encode())
        assert r.startswith(b"OK"), r
    r = ctl.handle_line(b"calib commit")
    print("COMMIT " + json.dumps({"reply": r.decode().strip(), "ops": N[0] - N0, "total": N[0],
                                 "names": OPS[N0:]}))
"""


def _env(lib):
    return dict(os.environ, MICROPYPATH=":".join([str(lib), str(BOARD), str(SHARED), ".frozen"]))


def _vm(lib, d, kill, mode, new):
    code = HARNESS % {"dir": str(d), "kill": kill, "mode": mode, "new": str(new)}
    p = subprocess.run(
        [MICROPYTHON, "-X", "heapsize=256k", "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        env=_env(lib),
        cwd=str(ROOT),
    )
    out = {"rc": p.returncode, "killed": None, "boot": None, "commit": None, "err": p.stderr[-800:]}
    for line in p.stdout.splitlines():
        if line.startswith("KILLPOINT "):
            out["killed"] = line[10:]
        elif line.startswith("BOOT "):
            out["boot"] = json.loads(line[5:])
        elif line.startswith("COMMIT "):
            out["commit"] = json.loads(line[7:])
    return out


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    import fwplant
    from softhand_shared import calib

    base = tmp_path_factory.mktemp("powercut")
    lib = fwplant.compile_mpy(base / "lib")
    old = fwplant.test_calibration(thresholds=(300, 300, 300))
    new = fwplant.test_calibration(thresholds=(350, 360, 370), preset="paper_cup")
    (base / "old.json").write_text(calib.dumps(old))
    (base / "new.json").write_text(calib.dumps(new))
    return {"lib": lib, "base": base, "old": old["checksum"], "new": new["checksum"]}


def _prepare(env, d, situation):
    d.mkdir(parents=True, exist_ok=True)
    for f in d.iterdir():
        f.unlink()
    if situation == "replace":
        r = _vm(env["lib"], d, 0, "store", env["base"] / "old.json")
        assert r["rc"] == 0 and r["commit"]["reply"].startswith("OK calib"), r
        assert sorted(p.name for p in d.iterdir()) == ["calib.json", "calib.json.good"]


def _allowed(env, situation):
    ok = {env["old"], env["new"]} if situation == "replace" else {env["new"], ""}
    return ok


MID = set()  # (kill point, situation) whose boot recovery is cut too (mid-write and the last three)


def _one(env, situation, k):
    d = env["base"] / ("%s-%03d" % (situation, k))
    _prepare(env, d, situation)
    r = _vm(env["lib"], d, k, "store", env["base"] / "new.json")
    assert r["rc"] == -9 and r["killed"], ("kill point %d not reached" % k, r)
    files = sorted(p.name for p in d.iterdir())
    boots = []
    for _ in range(2):
        b = _vm(env["lib"], d, 0, "boot", None)
        assert b["rc"] == 0 and b["boot"] is not None, b
        boots.append(b["boot"])
    got = boots[0]
    assert got["checksum"] in _allowed(env, situation), ("broken calibration after a cut", k, r["killed"], got)
    assert bool(got["ok"]) == (got["checksum"] != ""), got
    assert boots[1]["checksum"] == got["checksum"], ("recovery not stable", boots)
    if got["ok"]:  # the boot left the last-good copy equal to the calibration in use, whatever the cut tore
        assert (d / "calib.json.good").read_bytes() == (d / "calib.json").read_bytes(), (k, r["killed"])
    # kill the recovery itself at each of its file operations (only where a second boot did work)
    rec = []
    n_rec = boots[0]["ops"]
    if (k, situation) in MID:
        for j in range(1, n_rec + 1):
            d2 = env["base"] / ("%s-%03d-r%02d" % (situation, k, j))
            _prepare(env, d2, situation)
            assert _vm(env["lib"], d2, k, "store", env["base"] / "new.json")["rc"] == -9
            rr = _vm(env["lib"], d2, j, "boot", None)
            if rr["rc"] != -9:
                continue
            b = _vm(env["lib"], d2, 0, "boot", None)
            assert b["boot"]["checksum"] in _allowed(env, situation), ("recovery cut broke it", k, j, b)
            rec.append(j)
    return {
        "k": k,
        "at": r["killed"],
        "files": files,
        "result": got["source"] or "none",
        "checksum": "new" if got["checksum"] == env["new"] else ("old" if got["checksum"] else "none"),
        "recovery_cuts": len(rec),
    }


@pytest.mark.parametrize("situation", ["replace", "first"])
def test_power_cut_at_every_file_operation(env, situation):
    """Every kill point of one calibration store (about 30-40 per situation, counted and printed), each
    followed by two power-ups; plus every file operation of the recovery for cuts that leave work."""
    d = env["base"] / ("%s-full" % situation)
    _prepare(env, d, situation)
    full = _vm(env["lib"], d, 0, "store", env["base"] / "new.json")
    assert full["rc"] == 0 and full["commit"]["reply"].startswith("OK calib"), full
    n_ops = full["commit"]["ops"]
    first_op = full["commit"]["total"] - n_ops + 1
    assert n_ops >= 10, full
    ks = list(range(first_op, full["commit"]["total"] + 1))
    names = full["commit"]["names"]
    # the commit point (rename .new -> calib.json) and the two operations before it leave recovery work
    # (finish the rename); the last one (closing .good) leaves .good to check at boot
    commit_at = [i for i, w in enumerate(names) if w.startswith("rename calib.json.new ")]
    assert len(commit_at) == 1 and names[-1] == "close", names
    c = ks[commit_at[0]]
    for k in (ks[len(ks) // 2], c - 2, c - 1, c, ks[-1]):
        MID.add((k, situation))
    with ThreadPoolExecutor(2) as ex:
        res = list(ex.map(lambda k: _one(env, situation, k), ks))
    seen = {}
    for r in res:
        seen[r["checksum"]] = seen.get(r["checksum"], 0) + 1
    n_rec = sum(r["recovery_cuts"] for r in res)
    print(
        "\npower cut (%s): %d kill points in the store, %d more inside boot recovery; after restart: %s"
        % (situation, len(res), n_rec, json.dumps(seen, sort_keys=True))
    )
    for r in res:
        print("  cut at %-40s -> %s (%s), files then %s" % (r["at"], r["checksum"], r["result"], r["files"]))
    assert len(res) == n_ops
    # both outcomes really happen (a cut before the commit point keeps OLD, after it gives NEW)
    assert seen.get("new", 0) >= 1 and seen.get("old" if situation == "replace" else "none", 0) >= 1
