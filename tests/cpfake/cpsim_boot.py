# SPDX-License-Identifier: MIT
"""Start the simulated hand with CircuitPython's boot sequence: ``micropython cpsim_boot.py CFG.json``.

The CircuitPython twin of host/softhand_sim/vm/simvm_boot.py, for the scenario runner
(softhand_sim.scenario) in tests: the same World (simvm_world.setup(cfg): plant, virtual clock, events,
host hand-off, result file), but the firmware sees CircuitPython: this folder's fake modules backed by the
World's ``machine``/``time`` (_cpworld.use_sim), the flash mounted as a read-only CIRCUITPY drive, and
/boot.py then /code.py run (CircuitPython's names), not main.py.

Environment: MICROPYPATH = this folder first (its machine.py and time.py shadow the simulator's), then
the simulator's folder; CPSIM_VM_DIR = the folder the simulator's machine.py/time.py come from;
CPFAKE_DIR = this folder.
"""

import sys


def _main():
    import io
    import json
    import os

    with open(sys.argv[1]) as f:
        cfg = json.load(f)
    cfg.setdefault("interactive", False)
    import simvm_world

    W = simvm_world.setup(cfg)
    import _cpworld
    import cprig

    sim_machine, sim_time = _cpworld.use_sim(os.getenv("CPSIM_VM_DIR"))
    for name in (
        "array",
        "binascii",
        "errno",
        "hashlib",
        "math",
        "micropython",
        "select",
        "struct",
        "collections",
        "random",
        "re",
    ):
        try:
            __import__(name)
        except ImportError:
            pass
    host_vfs = os.VfsPosix("/")

    def keep(v):
        W.flash_vfs = v  # the World swaps the host filesystem in for its cold imports

    _cpworld.on_mount = keep
    # microcontroller.watchdog on the World's watchdog (its expiry resets the board: EXIT_WATCHDOG),
    # and the World's reset cause under CircuitPython's names
    _cpworld.wdt_start = lambda ms: sim_machine.WDT(timeout=ms)

    def wdt_stop():
        W.wdt_timeout = 0
        W._due()

    _cpworld.wdt_stop = wdt_stop
    _cpworld.reset_reason = {
        simvm_world.PWRON_RESET: "POWER_ON",
        simvm_world.HARD_RESET: "RESET_PIN",
        simvm_world.WDT_RESET: "WATCHDOG",
        simvm_world.SOFT_RESET: "SOFTWARE",
    }.get(W.reset_cause, "UNKNOWN")
    cprig.boot(cfg["flash_dir"], sim_machine, sim_time, os.getenv("CPFAKE_DIR"))
    d = cfg.get("simvm_path") or cfg.get("vm_dir")
    if d:
        W.host_vfs = host_vfs
        simvm_world.COLD_PATH = d
    os.chdir("/")
    sys.atexit(W.at_exit)

    def run(name):
        try:
            with open(name) as f:
                src = f.read()
        except OSError:
            return
        try:
            exec(compile(src, name, "exec"), {"__name__": "__main__"})
        except SystemExit:
            if not W.exiting:
                W.exit_vm(simvm_world.EXIT_SOFT_RESET, "soft")
            raise
        except BaseException as e:
            if W.exiting:
                raise SystemExit(W.exiting)
            buf = io.StringIO()
            sys.print_exception(e, buf)
            sys.stdout.write(buf.getvalue())

    W.in_script = True
    run("boot.py")
    import microcontroller

    microcontroller.release_all()  # CircuitPython resets every pin between boot.py and code.py
    if cfg.get("run_main", True):
        run("code.py")
    W.in_script = False
    if W.end_us < simvm_world.NEVER:
        while True:
            W.sleep_us(10000)


_main()
