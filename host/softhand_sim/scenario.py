# SPDX-License-Identifier: MIT
"""Headless scenarios: the unmodified firmware on the MicroPython VM in virtual time (``softhand sim run``).

``run_scenario(scenario, flash_dir=None, timeout_s=None, ..., build_flash=None, calibrate=None) -> result
dict``; the formats are in DESIGN.md "Simulator". The runner starts the VM (softhand_sim.vmproc) on a flash
folder with the scenario's events, restarts it on resets (the world resumes from its state file) and
collects what the board printed (replies, EV lines, telemetry decoded with softhand_shared) and what the
world knows (true forces, the object's fate).

The simulator knows nothing of the host's deploy or calibration code (issue 18, tests/test_layers.py): the
flash folder (``flash_dir``, or made by ``build_flash``) and the "auto"/"workflow" calibrations (made by
``calibrate``) come from the caller. softhand.scenario_runner.run_scenario passes the host's own (the
firmware laid out as ``softhand deploy`` does, the calibration a user runs); use that one unless the
scenario brings its flash and its calibration.

``host`` events reach the firmware's stdin at exactly their virtual time: the world prints
``#SIMHOST <id>`` and blocks on an ack FIFO; the runner writes the line to the VM's stdin, then acks.
"""

import json
import os
import resource
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from softhand_sim import vmproc

OBJECT_KINDS = ("none", "rigid", "soft", "plastic_cup", "paper_cup", "egg")
EVENT_KINDS = (
    "press_button",
    "lift",
    "rotate",
    "host",
    "fault",
    "stall",
    "place",
    "remove",
    "jig",
    "load",
    "power_cut",
    "log",
)
FINAL_STATUS_S = 0.3  # the runner's closing `status` is sent this long before the end
DEFAULT_TIMEOUT_S = 600.0


class ScenarioError(ValueError):
    pass


# ----------------------------------------------------------------------------------------- scenario file
def lift_rotate_events(start, rotate=True):
    """The grasp-trial protocol of thesis tables 5.1/5.2 after the ``start`` event (at 0.5 s): lift 30 cm
    at 6 s, then (``rotate``) +90 deg at 8 s, -90 deg at 10 s, back at 12 s; run it for 14 s."""
    ev = [dict(start, t=0.5), {"t": 6.0, "do": "lift", "height_m": 0.3}]
    if rotate:
        ev += [
            {"t": 8.0, "do": "rotate", "deg": 90},
            {"t": 10.0, "do": "rotate", "deg": -90},
            {"t": 12.0, "do": "rotate", "deg": 0},
        ]
    return ev


def load_scenario(scenario):
    """A scenario dict from a dict, a JSON file path or JSON text; checks the keys (ScenarioError)."""
    if isinstance(scenario, (str, os.PathLike)) and not str(scenario).lstrip().startswith("{"):
        try:
            sc = json.loads(Path(scenario).read_text())
        except OSError as e:
            raise ScenarioError("cannot read scenario %s: %s" % (scenario, e))
        except ValueError as e:
            raise ScenarioError("scenario %s is not JSON: %s" % (scenario, e))
    elif isinstance(scenario, str):
        sc = json.loads(scenario)
    else:
        sc = json.loads(json.dumps(scenario))
    if not isinstance(sc, dict):
        raise ScenarioError("a scenario is a JSON object")
    obj = sc.get("object", {"kind": "none"})
    if isinstance(obj, str):
        obj = {"kind": obj}
    if obj.get("kind", "none") not in OBJECT_KINDS:
        raise ScenarioError("object kind must be one of %s" % ", ".join(OBJECT_KINDS))
    sc["object"] = obj
    try:
        sc["duration_s"] = float(sc.get("duration_s", 10.0))
    except (TypeError, ValueError):
        raise ScenarioError("duration_s must be a number")
    if not 0 < sc["duration_s"] <= 36000:
        raise ScenarioError("duration_s must be in (0, 36000]")
    evs = sc.get("events", [])
    if not isinstance(evs, list):
        raise ScenarioError("events must be a list")
    for i, ev in enumerate(evs):
        if not isinstance(ev, dict) or ev.get("do") not in EVENT_KINDS:
            raise ScenarioError("event %d: 'do' must be one of %s" % (i, ", ".join(EVENT_KINDS)))
        try:
            t = float(ev.get("t", 0.0))
        except (TypeError, ValueError):
            raise ScenarioError("event %d: t must be a number (seconds)" % i)
        if t < 0:
            raise ScenarioError("event %d: t must be >= 0" % i)
        if ev["do"] == "host" and not isinstance(_host_line(ev), str):
            raise ScenarioError("event %d: host needs 'line' (one protocol command)" % i)
    for k in ("plant_seed", "seed"):
        sc[k] = int(sc.get(k, 1))
    return sc


def _host_line(ev):
    for k in ("line", "cmd", "command"):
        if k in ev:
            return ev[k]
    return None


# ----------------------------------------------------------------------------------------- flash
_MPY = None


def vm_mpy_version():
    """The .mpy format version of the simulator's MicroPython VM (what a flash for it is compiled to)."""
    global _MPY
    if _MPY is None:
        p = subprocess.run(
            [vmproc.micropython_path(), "-c", "import sys; print(sys.implementation._mpy)"],
            capture_output=True,
            text=True,
            timeout=30,
        )
        _MPY = int(p.stdout.strip())
    return _MPY


# ----------------------------------------------------------------------------------------- one run
class _Run:
    """One scenario execution across VM restarts: stdout parsing, host-event hand-off, bookkeeping."""

    def __init__(self, host_lines, keep_telemetry):
        self.host_lines = host_lines
        self.keep_tele = keep_telemetry
        self.host = []  # [{"id", "line", "reply"}]
        self.pending = []  # host entries waiting for their OK/ERR
        self.events = []
        self.faults = []
        self.console = []
        self.tele_n = 0
        self.tele_bad = 0
        self.tele_last = None
        self.telemetry = []
        self.boot_lines = 0
        self.lock = threading.Lock()

    def reader(self, proc, ack_fd):
        from softhand_shared import teledecode

        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\r\n")
            if line.startswith("#SIMHOST "):
                try:
                    idx = int(line.split()[1])
                except (IndexError, ValueError):
                    idx = -1
                text = self.host_lines.get(idx, "")
                entry = {"id": idx, "line": text, "reply": None}
                with self.lock:
                    self.host.append(entry)
                    self.pending.append(entry)
                try:
                    proc.stdin.write(text.encode() + b"\n")
                    proc.stdin.flush()
                except (BrokenPipeError, OSError):
                    pass
                os.write(ack_fd, b"k\n")
                continue
            if line.startswith("T,"):
                try:
                    rec = teledecode.decode_telemetry(raw)
                except ValueError:
                    self.tele_bad += 1
                    continue
                self.tele_n += 1
                self.tele_last = rec
                if self.keep_tele:
                    self.telemetry.append(rec)
                continue
            if line.startswith("OK ") or line.startswith("ERR "):
                with self.lock:
                    if self.pending:
                        self.pending.pop(0)["reply"] = _parse_reply(line)
                    else:
                        self.console.append(line)
                continue
            if line.startswith("EV "):
                try:
                    ev = json.loads(line[3:])
                except ValueError:
                    ev = {"raw": line[3:]}
                self.events.append(ev)
                if isinstance(ev, dict) and (ev.get("ev") == "fault" or "fault" in ev):
                    self.faults.append(ev)
                continue
            self.console.append(line)
            if len(self.console) > 400:
                del self.console[:100]


def _parse_reply(line):
    parts = line.split(" ", 2)
    if parts[0] == "OK":
        body = parts[2] if len(parts) > 2 else "{}"
        try:
            data = json.loads(body)
        except ValueError:
            data = body
        return {"ok": True, "cmd": parts[1] if len(parts) > 1 else "", "data": data, "line": line}
    err = line.split(" ", 3)
    return {
        "ok": False,
        "cmd": err[1] if len(err) > 1 else "?",
        "code": err[2] if len(err) > 2 else "",
        "message": err[3] if len(err) > 3 else "",
        "line": line,
    }


def run_scenario(
    scenario,
    flash_dir=None,
    timeout_s=None,
    heapsize=None,
    workdir=None,
    keep_files=False,
    build_flash=None,
    calibrate=None,
):
    """Run a scenario headless in virtual time; returns the result dict (DESIGN.md "Simulator").

    scenario: dict, JSON path or JSON text. flash_dir: the board's flash folder (used as is, and it keeps
    what the firmware writes); without it ``build_flash(dest, mpy=, profile=) -> Path`` lays out a fresh
    temporary one. timeout_s: wall-clock limit for the whole run (the VM is killed when it is exceeded;
    the result then has "error"). calibrate(kind, sc, workdir, heapsize=, timeout_s=) -> (calibration
    dict, info) makes the scenario's "auto" / "workflow" calibration. softhand.scenario_runner.run_scenario
    passes the host's build_flash and calibrate.
    """
    sc = load_scenario(scenario)
    timeout_s = float(timeout_s or sc.get("timeout_s", DEFAULT_TIMEOUT_S))
    t_wall0 = time.monotonic()
    tmp = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="softhand-scn-"))
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        if flash_dir is None:
            if build_flash is None:
                raise ScenarioError(
                    "no flash: pass flash_dir, or build_flash (softhand.scenario_runner lays "
                    "the firmware out as softhand deploy does)"
                )
            flash = build_flash(tmp / "flash", mpy=sc.get("mpy", True), profile=sc.get("flash_profile"))
        else:
            flash = Path(flash_dir)
            flash.mkdir(parents=True, exist_ok=True)
        cal_info = _install_calibration(sc, flash, tmp, heapsize, t_wall0 + timeout_s, calibrate)
        left = timeout_s - (time.monotonic() - t_wall0)
        res = _execute(sc, flash, tmp, heapsize, left)
        res["calibration"] = cal_info
        res["timing"]["wall_s"] = round(time.monotonic() - t_wall0, 3)
        return res
    finally:
        if not keep_files and not workdir:
            shutil.rmtree(tmp, ignore_errors=True)


def _vm_events(sc):
    """Stable-sorted events for the VM (host lines stay in the runner; the VM sees only an id)."""
    evs = sorted(sc.get("events", []), key=lambda e: float(e.get("t", 0.0)))
    out, lines = [], {}
    for ev in evs:
        e = dict(ev)
        if e["do"] == "host":
            hid = len(lines)
            lines[hid] = _host_line(e)
            e = {"t": e.get("t", 0.0), "do": "host", "id": hid}
        out.append(e)
    if sc.get("final_status", True) and sc.get("run_main", True):
        hid = len(lines)
        lines[hid] = "status"
        out.append({"t": sc["duration_s"], "do": "host", "id": hid, "final": True})
    return out, lines


def _execute(sc, flash, tmp, heapsize, timeout_s):
    events, lines = _vm_events(sc)
    total_s = sc["duration_s"] + (FINAL_STATUS_S if sc.get("final_status", True) else 0.0)
    ack = tmp / "ack.fifo"
    if ack.exists():
        ack.unlink()
    os.mkfifo(ack)
    truth = tmp / "truth.jsonl" if sc.get("record_truth") else None
    if truth is not None and truth.exists():
        truth.unlink()
    plant = dict(sc.get("plant", {}))
    for k in ("lpf_ml", "supply_kpa", "pressure_sensor", "pipe_cleaner_cm", "substep_us"):
        if k in sc:
            plant[k] = sc[k]
    state = tmp / "state.json"
    if state.exists():
        state.unlink()
    result_path = tmp / "result.json"
    cfg = vmproc.make_config(
        flash,
        profile=sc.get("profile", "pico"),
        plant_seed=sc["plant_seed"],
        seed=sc["seed"],
        object=sc["object"],
        run_main=sc.get("run_main", True),
        state=state,
        result=result_path,
        ack_fifo=ack,
        truth=truth,
        events=events,
        duration_s=total_s,
        plant=plant,
        truth_period_ms=int(sc.get("truth_period_ms", 10)),
        sim_frames=bool(sc.get("sim_frames", False)),
    )
    env = vmproc.vm_env()
    cfg["simvm_path"] = vmproc.simvm_path(env)
    run = _Run(lines, bool(sc.get("record_telemetry")))
    ack_fd = os.open(str(ack), os.O_RDWR)  # O_RDWR never blocks on a FIFO
    deadline = time.monotonic() + timeout_s
    exits = []
    error = None
    t_vm = 0.0
    cpu_vm = 0.0
    try:
        while True:
            if result_path.exists():
                result_path.unlink()
            cfg_path = vmproc.write_config(cfg, tmp / "vm-config.json")
            argv = vmproc.vm_argv(cfg_path, interactive=False, heapsize=heapsize or sc.get("heapsize"))
            t0 = time.monotonic()
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            proc = subprocess.Popen(
                argv, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=str(tmp)
            )
            th = threading.Thread(target=run.reader, args=(proc, ack_fd), daemon=True)
            th.start()
            err_chunks = []
            te = threading.Thread(target=lambda: err_chunks.append(proc.stderr.read()), daemon=True)
            te.start()
            try:
                code = proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
                error = "timeout: the run took longer than %.0f s of wall time" % timeout_s
                code = None
            th.join(10)
            te.join(5)
            t_vm += time.monotonic() - t0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu_vm += (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
            try:
                proc.stdin.close()
            except OSError:
                pass
            stderr = b"".join(c for c in err_chunks if c).decode("utf-8", "replace")
            kind = vmproc.exit_kind(code) if code is not None else None
            exits.append({"code": code, "kind": kind, "stderr": stderr[-2000:]})
            if error:
                break
            nxt = vmproc.next_config(cfg, code, run_main=sc.get("run_main", True))
            if nxt is None:
                if kind != "done":
                    error = "the VM ended with status %s (%s) before the scenario's end" % (code, kind or "crash")
                break
            if len(exits) > int(sc.get("max_boots", 200)):
                error = "too many resets (%d)" % len(exits)
                break
            cfg = nxt
    finally:
        os.close(ack_fd)
    world = {}
    if result_path.exists():
        try:
            world = json.loads(result_path.read_text())
        except ValueError:
            error = error or "the world's result file is not JSON"
    return _assemble(sc, run, world, exits, error, truth, t_vm, cpu_vm)


def _assemble(sc, run, world, exits, error, truth_path, t_vm, cpu_vm=0.0):
    kind = sc["object"].get("kind", "none")
    ostate = world.get("object_state", "none")
    # a crushed cup that is then lost counts as deformed (the damage came first; thesis tables 5.1/5.2
    # count both, and the result's "object" keeps both flags)
    if kind == "none":
        outcome = "no_object"
    elif world.get("deformed"):
        outcome = "deformed"
    elif world.get("dropped"):
        outcome = "dropped"
    elif ostate == "held":
        outcome = "held"
    elif world.get("was_gripped") or world.get("released"):
        outcome = "released"
    else:
        outcome = "untouched"
    final = [h for h in run.host if h["id"] == max(run.host_lines)] if run.host_lines else []
    final_status = None
    if final and final[-1]["reply"] and final[-1]["reply"].get("ok"):
        final_status = final[-1]["reply"]["data"]
    user_host = [
        h
        for h in run.host
        if not (sc.get("final_status", True) and sc.get("run_main", True) and h["id"] == max(run.host_lines))
    ]
    virtual_s = world.get("virtual_s", 0.0)
    res = {
        "outcome": outcome if not error else (outcome if world else "error"),
        "error": error,
        "object": {
            "kind": kind,
            "state": ostate,
            "dropped": bool(world.get("dropped")),
            "deformed": bool(world.get("deformed")),
            "released": bool(world.get("released")),
            "params": world.get("object"),
        },
        "max_true_force_n": [round(v, 4) for v in world.get("max_true_force_n", [0.0, 0.0, 0.0])],
        "final_true_force_n": [round(v, 4) for v in world.get("final_true_force_n", [0.0, 0.0, 0.0])],
        "final_angle_deg": [round(v, 2) for v in world.get("final_angle_deg", [0.0, 0.0, 0.0])],
        "final_pressure_kpa": [round(v, 3) for v in world.get("final_pressure_kpa", [0.0, 0.0, 0.0])],
        "lift_m": world.get("lift_m"),
        "rotation_deg": world.get("rotation_deg"),
        "board": {"final_status": final_status, "last_telemetry": run.tele_last},
        "faults": run.faults,
        "events": run.events,
        "host": user_host,
        "telemetry": {"records": run.tele_n, "bad": run.tele_bad},
        "plant_events": world.get("plant_events", []),
        "led": world.get("led", []),
        "boots": len(exits),
        "sim_heap_bytes": world.get("sim_heap_bytes"),
        "exits": [{"code": e["code"], "kind": e["kind"]} for e in exits],
        "console": run.console[-100:],
        # speed-up over real time: by the VM processes' wall time, and by their CPU time (what an idle
        # machine gives; the wall figure drops when other work shares the 2 cores)
        "timing": {
            "virtual_s": round(virtual_s, 4),
            "vm_wall_s": round(t_vm, 3),
            "vm_cpu_s": round(cpu_vm, 3),
            "speedup": round(virtual_s / t_vm, 2) if t_vm > 0 else None,
            "speedup_cpu": round(virtual_s / cpu_vm, 2) if cpu_vm > 0 else None,
            "plant_s": round(world.get("sim_s", 0.0), 3),
        },
        "seeds": {"plant_seed": sc["plant_seed"], "seed": sc["seed"]},
    }
    if error and exits and exits[-1]["stderr"]:
        res["stderr"] = exits[-1]["stderr"]
    if sc.get("record_telemetry"):
        res["telemetry"]["list"] = run.telemetry
    if truth_path is not None and truth_path.exists():
        res["truth"] = [json.loads(l) for l in truth_path.read_text().splitlines() if l.strip()]
    return res


# ----------------------------------------------------------------------------------------- calibration
def _install_calibration(sc, flash, tmp, heapsize, deadline, calibrate=None):
    cal = sc.get("calibration")
    if cal is None:
        return None
    if isinstance(cal, dict):
        (flash / "calib.json").write_text(json.dumps(cal))
        return {"source": "inline", "checksum": cal.get("checksum")}
    if cal in ("workflow", "auto"):
        if calibrate is None:
            raise ScenarioError(
                "calibration %r is the host's calibration: run the scenario through "
                "softhand.scenario_runner.run_scenario" % cal
            )
        obj, info = calibrate(
            cal,
            sc,
            tmp / ("wfcal" if cal == "workflow" else "autocal"),
            heapsize=heapsize,
            timeout_s=max(30.0, deadline - time.monotonic()),
        )
        from softhand_shared import calib as calibmod

        (flash / "calib.json").write_text(calibmod.dumps(obj))
        return info
    src = Path(cal)
    shutil.copyfile(src, flash / "calib.json")
    return {"source": str(src)}


def sweep_scenario(sc, cycles=2):
    """The free-space sweep (thesis 4.3: +2 % duty every 200 ms to the top and back) of sc's hand."""
    try:
        from softhand_fw import config as fwc

        steps = -(-fwc.SWEEP_MAX_U16 // fwc.RAMP_STEP_U16)
        cyc_s = (2 * (steps + 1) * fwc.RAMP_PERIOD_MS + fwc.SWEEP_REST_MS) / 1000.0
    except (ImportError, AttributeError):
        cyc_s = 20.0
    return {
        "plant_seed": sc["plant_seed"],
        "seed": sc["seed"] + 1000003,
        "object": {"kind": "none"},
        "profile": sc.get("profile", "pico"),
        "plant": sc.get("plant", {}),
        "lpf_ml": sc.get("lpf_ml", sc.get("plant", {}).get("lpf_ml", 30)),
        "duration_s": 1.5 + cycles * cyc_s * 1.15 + 2.0,
        "record_telemetry": True,
        "final_status": False,
        "events": [
            {"t": 0.5, "do": "host", "line": "tele 100"},
            {"t": 1.0, "do": "host", "line": "sweep all %d" % cycles},
        ],
    }
