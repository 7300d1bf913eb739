# SPDX-License-Identifier: MIT
"""Start a simulated board: ``micropython [-i] -X heapsize=... simvm_boot.py CFG.json`` (MICROPYPATH = vm/).

Reads the JSON config (keys: DESIGN.md "Simulator"), sets up the world (simvm_world) while the host
filesystem is still visible (state/truth/result/FIFO files are opened now), preloads every module the
firmware and mpremote may import (after the mount MICROPYPATH's folder is out of reach), mounts the flash
folder as "/" (simvm_flashfs.FlashVfs over os.VfsPosix: files are confined to it), sets sys.path = ["", "/lib", ".frozen"], runs
/boot.py and, if "run_main", /main.py, printing errors the MicroPython way. With -i the VM then falls
into its REPL; without -i (headless scenarios) virtual time runs on to the scenario's end.
A SystemExit from main.py (sys.exit(), as on a board) is a soft reset.
"""
import micropython as _mp
_mp.kbd_intr(-1)     # no KeyboardInterrupt inside the simulator's set-up (C on a board): the supervisor holds
#                      a Ctrl-C while the VM has no SIGINT handler, and this makes it SIG_DFL until boot.py
import sys


SIM_BUDGET = 120 * 1024      # heap the simulator's set-up may use (its resident share is ~70 KB)


def _setup():
    import gc
    import json
    import os

    # the VM puts this script's folder first on sys.path: drop it so the simulator's modules come from
    # MICROPYPATH (the .mpy cache first: no compiler memory, see softhand_sim.vmproc.mpy_cache)
    here = sys.argv[0].rsplit("/", 1)[0] if "/" in sys.argv[0] else ""
    if sys.path and sys.path[0] == here:
        sys.path.pop(0)

    # Keep the firmware's heap in one piece: a placeholder takes the low end of the heap while the
    # simulator sets itself up (its modules, tables and set-up garbage then all live at the top), and is
    # freed before boot.py, so the firmware allocates from one large contiguous region as on a board
    # (without it the set-up's scattered survivors leave no free block above a few KB).
    cfg_path = sys.argv[1] if len(sys.argv) > 1 else "simvm.json"
    try:
        cfg_bytes = os.stat(cfg_path)[6]
    except OSError:
        cfg_bytes = 0
    gc.collect()
    total = gc.mem_free() + gc.mem_alloc()
    budget = SIM_BUDGET + 4 * cfg_bytes          # the parsed config (scenario events) lives up there too
    hold = None
    if total > budget + 32 * 1024:
        try:
            hold = bytearray(total - gc.mem_alloc() - budget)
        except MemoryError:
            hold = None

    with open(cfg_path) as f:
        cfg = json.load(f)
    cfg.setdefault("interactive", "-i" in sys.argv or bool(cfg.get("interactive")))
    import simvm_world
    try:
        W = simvm_world.setup(cfg)
    except MemoryError:
        # the set-up did not fit its budget (a big scenario): give it the whole heap and start over
        # (nothing irreversible happens before the last step of the set-up: the state file is read
        # first and rewritten only at the end)
        hold = None
        gc.collect()
        W = simvm_world.setup(cfg)
    # preload: the fakes, and builtins/stdlib the firmware, the REPL helpers and mpremote use
    import machine   # noqa: F401  (the fake, via MICROPYPATH)
    import time      # noqa: F401
    import simvm_flashfs   # the flash mount keeping ".." inside the folder (vboard's change)
    for name in ("array", "binascii", "errno", "hashlib", "math", "micropython", "select", "struct",
                 "collections", "deflate", "random", "re", "platform"):
        try:
            __import__(name)
        except ImportError:
            pass
    # issue 19: the simulator's modules keep the builtins they use, bound before any user code runs
    # (vmproc.pin_builtins); cold modules get them when imported; the reset path's other dependencies
    # are bound in simvm_world itself
    import builtins
    pins = cfg.pop("pin_builtins", None) or {}
    bi = simvm_world.BUILTINS
    for names in pins.values():
        for n in names:
            if n not in bi and hasattr(builtins, n):
                bi[n] = getattr(builtins, n)
    for mod, names in pins.items():
        m = sys.modules.get(mod)
        if m is not None:
            simvm_world.pin_builtins(m, names)
        else:
            simvm_world.COLD_PINS[mod] = names
    del builtins, pins, bi
    W.main_globals = globals()       # what a soft reset frees (World._free_user, a snapshot's last resort)
    W.boot_modules = set(sys.modules)
    gc.collect()
    flash = cfg.get("flash_dir")
    vm_dir = cfg.get("vm_dir", "")
    if not flash:
        raise ValueError("the config names no flash_dir: refusing to run on the host's filesystem")
    if flash:
        host_vfs = os.VfsPosix("/")
        v = simvm_flashfs.FlashVfs(flash)
        os.umount("/")
        os.mount(v, "/")
        os.chdir("/")
        # the simulator's cold modules (simvm_cold, simvm_params) are imported on demand and dropped
        # again (heap for the firmware): simvm_world briefly swaps the host filesystem in for that, since
        # any extra mount point would show in the flash's root listing
        d = cfg.get("simvm_path") or vm_dir
        if d:
            W.flash_vfs = v
            W.host_vfs = host_vfs
            simvm_world.COLD_PATH = d
    sys.path[:] = ["", "/lib", ".frozen"]
    sys.atexit(W.at_exit)
    hold = None  # noqa: F841  (drops the placeholder's last reference, so gc frees it)
    gc.collect()        # the set-up's garbage and the placeholder go before the firmware allocates

    W.sim_frames = bool(cfg.get("sim_frames"))
    W.run_main = bool(cfg.get("run_main", True))
    return W


def _report(e):
    import io
    W = _W
    buf = io.StringIO()
    sys.print_exception(e, buf)
    out = []
    vm_dir = W.cfg.get("vm_dir", "")
    for line in buf.getvalue().split("\n"):
        # hide the simulator's own frames: on a board machine/time are C code
        if line.startswith("  File ") and ("simvm_" in line or (vm_dir and vm_dir in line)) and not W.sim_frames:
            continue
        out.append(line)
    sys.stdout.write("\n".join(out))


def _run(name):
    W = _W
    try:
        with open(name) as f:
            src = f.read()
    except OSError:
        return
    try:
        # in this script's globals (__main__): the REPL afterwards sees main.py's names, as on a board
        exec(compile(src, name, "exec"), globals())
    except SystemExit:
        if not W.exiting:
            W.exit_vm(W.EXIT_SOFT_RESET, "soft")
        raise
    except BaseException as e:          # KeyboardInterrupt too: printed, then the REPL
        if W.exiting:
            raise SystemExit(W.exiting)
        _report(e)


def _refuse(e):
    """A set-up that failed must never leave a VM running on the host's own filesystem (a deploy would
    write the firmware into the host's root): say why and end the process, even under -i."""
    import os
    sys.stdout.write("softhand sim: simulator set-up failed, not starting the board:\n")
    sys.print_exception(e)
    interactive = True                 # unknown: assume -i, where a SystemExit would land in the REPL
    try:
        import json
        with open(sys.argv[1]) as f:
            interactive = bool(json.load(f).get("interactive", True))
    except BaseException:
        pass
    if interactive:
        os.system("kill -9 $PPID")     # the VM process itself (the shell's parent)
    sys.exit(95)                       # vmproc.EXIT_ERROR


# the set-up function's code is freed before the firmware runs (only _report/_run stay resident)
try:
    _W = _setup()
except BaseException as _e:
    _refuse(_e)
del _setup, _refuse
import gc as _gc
_gc.collect()
_W.sim_heap_bytes = _gc.mem_alloc()     # the simulator's own share of the heap (not the firmware's)
del _gc
_W.in_script = True
_mp.kbd_intr(3)      # from boot.py on, Ctrl-C interrupts as on a board
del _mp
_run("boot.py")
if _W.run_main:
    _run("main.py")
_W.in_script = False
if not _W.cfg["interactive"] and _W.end_us < _W.NEVER:
    # headless: the board sits idle (valves keep their last duty) until the scenario ends
    while True:
        _W.sleep_us(10000)
