# SPDX-License-Identifier: MIT
"""A virtual MicroPython board on a pseudo-terminal, driven by the real mpremote (issue 3, "The virtual board").

Two pseudo-terminals:

* pty A ("the USB port"): its slave path (``/dev/pts/N``) is what mpremote / pyserial open. The supervisor
  holds the master; it sets the slave raw once (Linux keeps a pty's settings while its master is open)
  and closes its own slave fd, so the master's hang-up flag tells whether a host has the port open.
* pty B ("the VM's console"): a fresh one for every VM process; it is the VM's controlling terminal. Its
  base settings are raw (no echo, no canonical mode, no output post-processing, so the VM's ``\\r\\n`` stays
  ``\\r\\n``) except ISIG: while code runs the unix port restores these settings, and 0x03 must then
  become SIGINT so that running code (main.py included) gets KeyboardInterrupt, as Ctrl-C does on a
  board. While its REPL waits for input the VM turns ISIG off itself and reads 0x03 as a character.

A relay thread moves bytes between the two masters with ``poll`` and fixes up what the unix port does
differently from a board:

* it writes a bare ``\\n``; a board's stdout writes ``\\r\\n``. Lone ``\\n`` becomes ``\\r\\n``.
* soft reset (Ctrl-D at either REPL, ``machine.soft_reset()``, ``sys.exit()``) makes the unix VM exit.
  The supervisor prints ``MPY: soft reboot\\r\\n`` and starts a new VM: boot.py always; main.py only if
  the soft reset came from the friendly REPL. After a raw-REPL soft reset the new VM is put back into
  raw REPL (its friendly banner is swallowed) and the host sees ``raw REPL; CTRL-B to exit\\r\\n>``,
  exactly what mpremote waits for.
* ``machine.reset()``, a watchdog expiry and a scripted power cut restart with power-up semantics
  (main.py runs); a VM that dies any other way is reported on stderr and restarted the same way (with a
  back-off if it keeps dying, so a broken firmware cannot spin the CPU). The raw REPL's two end marks
  (0x04 0x04) that a VM prints on its way out of a hard reset are dropped: a board resets at once.
* traceback lines of frames in the VM side's own files (softhand_sim/vm) are dropped: on a board
  ``machine`` and the boot sequence are C and never show.
* a Ctrl-C that reaches a VM still starting (no SIGINT handler yet) would be lost: it is held until
  MicroPython can raise KeyboardInterrupt, so mpremote gets in even while a board is restarting.
* user code shares the VM with the simulator, so the supervisor does not trust the VM to reset itself
  (issue 19): a Ctrl-D on an empty REPL line is a soft reset whatever status the VM exits with, a VM that
  has not exited SOFT_RESET_DEADLINE_S later is killed, a VM whose console fds were closed is replaced on
  the next Ctrl-C/Ctrl-D, and one that dies idle at its REPL is replaced in the same REPL mode. When the
  world's snapshot is missing the console says ``virtual board: <why>: simulated world starts fresh``.

Which REPL the VM is in is tracked from its output: ``raw REPL; CTRL-B to exit\\r\\n`` means raw,
the friendly banner's ``Type "help()" for more information.\\r\\n`` means friendly.

Output follows a board's USB serial: with no host attached it is dropped (a host that connects sees
fresh output, not a backlog); with a host attached and reading slowly the VM is made to wait
(back-pressure above ``OUT_HIGH_BYTES``); a host that holds the port open but reads nothing for
``OUT_STALL_S`` gets the oldest output dropped, so the firmware never stalls. Every wait is bounded.
Limitation: ``sys.stdout.buffer`` writes get the same ``\\n`` fix-up (the unix VM has no separate raw
stdout on a tty), so byte-exact binary output through stdout is not supported, except for
``mpremote mount``: once the host has sent its ``__mount()`` call, output passes untouched until the VM
restarts (its binary file protocol would otherwise be corrupted by any 0x0a byte).
"""

import errno
import fcntl
import os
import re
import select
import signal
import subprocess
import sys
import termios
import threading
import time
import tty
from pathlib import Path

SOFT_REBOOT = b"MPY: soft reboot\r\n"
RAW_BANNER = b"raw REPL; CTRL-B to exit\r\n"
FRIENDLY_MARK = b'Type "help()" for more information.\r\n'
_FRAME_HEAD = b'  File "'  # a traceback frame line starts so
_LONE_LF = re.compile(rb"(?<!\r)\n")
_MOUNT_CALL = b"__mount()"  # what mpremote execs to start its remote filesystem (mpremote mount)
# the unix VM's friendly banner, which a board back in raw REPL after a soft reset does not print
_BANNER_RE = re.compile(rb"MicroPython [^\r\n]*\r\n" + re.escape(FRIENDLY_MARK) + rb">>> ")

OUT_HIGH_BYTES = 1 << 16  # VM output queued for a connected host before the VM is made to wait
OUT_STALL_S = 2.0  # a connected host that reads nothing this long: drop instead of waiting
IN_LIMIT_BYTES = 1 << 16  # host input kept while the VM restarts
RAW_RESTART_TIMEOUT_S = 15.0  # longest wait for a restarted VM to reach its raw REPL
EXIT_WAIT_S = 3.0  # longest wait for a VM whose console closed to exit
CTRL_C_HOLD_S = 10.0  # longest a Ctrl-C waits for a starting VM to install its SIGINT handler
EOT_HOLD_S = 1.0  # longest trailing 0x04s wait to see whether the VM exits (hard reset)
SOFT_RESET_DEADLINE_S = 5.0  # a VM that has not exited this long after a soft reset request is killed
CTRL_C_GAP_S = 0.25  # least time between two 0x03 sent while code runs (see _in_held)
# the console line of a board whose simulated world could not be carried over (DESIGN.md, issue 19)
LOST_TAIL = b": simulated world starts fresh\r\n"
SELECT_PERIOD_S = 0.05  # relay loop tick (bounds every wait)

# Restart kinds, from the VM's exit status. 0 is what the unix REPL returns on Ctrl-D (soft reset).
# The VM side (softhand_sim.vmproc) defines the codes for machine.reset / watchdog; read at start.
KIND_SOFT = "soft"
KIND_HARD = "hard"
KIND_WATCHDOG = "watchdog"
KIND_POWER = "power"  # a scripted power cut: power-up semantics
KIND_CRASH = "crash"


def _exit_kinds():
    """Map VM exit status -> restart kind. The VM side's table (softhand_sim.vmproc.EXIT_KINDS: codes
    90.. and the -signal statuses of a VM that killed itself from its boot script under ``-i``) when
    importable; "done"/"error"/unknown statuses count as a crash here (an interactive board never ends)."""
    kinds = {0: KIND_SOFT}
    try:
        from softhand_sim import vmproc
    except ImportError:
        return kinds
    for code, kind in dict(getattr(vmproc, "EXIT_KINDS", {}) or {}).items():
        if kind in (KIND_SOFT, KIND_HARD, KIND_WATCHDOG, KIND_POWER):
            kinds[int(code)] = kind
    return kinds


def _set_raw(fd, isig=False):
    """Raw mode on a tty fd; with ``isig`` only 0x03 (VINTR) stays special, as on a board."""
    tty.setraw(fd, termios.TCSANOW)
    if isig:
        a = termios.tcgetattr(fd)
        a[3] |= termios.ISIG
        cc = a[6]
        for name in ("VQUIT", "VSUSP", "VDSUSP"):  # Ctrl-\ and Ctrl-Z are plain bytes on a board
            idx = getattr(termios, name, None)
            if idx is not None and idx < len(cc):
                cc[idx] = b"\x00" if isinstance(cc[idx], bytes) else 0
        termios.tcsetattr(fd, termios.TCSANOW, a)


def _nonblock(fd):
    fl = fcntl.fcntl(fd, fcntl.F_GETFL)
    fcntl.fcntl(fd, fcntl.F_SETFL, fl | os.O_NONBLOCK)


def _sigint_caught(pid):
    """True if process ``pid`` has a SIGINT handler installed (Linux /proc; True if unknown)."""
    try:
        with open("/proc/%d/status" % pid) as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    except (OSError, ValueError):
        pass
    return True


def default_flash_dir():
    """The default persistent flash folder: ``$XDG_CACHE_HOME/softhand/sim-flash`` (``~/.cache/...``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "softhand" / "sim-flash"


class VirtualBoard:
    """A MicroPython board simulated on a pseudo-terminal.

    ``flash_dir`` is the board's flash filesystem (mounted as ``/`` inside the VM; created if missing).
    ``profile`` "pico" | "esp32s3", ``object`` the object kind in the world, ``plant_seed`` /
    ``seed`` the two seeds (part-to-part spread / noise), ``speed`` the virtual-time rate (1.0 = real
    time), ``control`` an optional control path handed to the VM side, ``link`` an optional symlink
    to the device path. ``launcher(run_main, reason) -> (argv, env)`` overrides how a VM process is
    started (default: softhand_sim.vmproc); ``reason`` is "power-up", "soft", "hard", "watchdog" or
    "crash"; ``exit_kinds`` maps extra VM exit statuses (negative: killed by that signal) to "soft" |
    "hard" | "watchdog"; traceback lines for frames in files under ``hide_frames_from`` folders (and
    always the VM side's own folder, softhand_sim/vm) are dropped, since on a board ``machine`` and the
    boot sequence are C and never show in a traceback. ``log`` gets the supervisor's messages (default stderr).

    ``start()`` returns the device path; ``stop()`` ends the VM; usable as a context manager.
    Counters ``boots`` (VM processes started) and ``crashes`` (unexpected VM exits) are public.
    """

    def __init__(
        self,
        flash_dir=None,
        profile="pico",
        object="none",
        plant_seed=0,
        seed=0,
        link=None,
        speed=1.0,
        control=None,
        heapsize=None,
        launcher=None,
        log=None,
        extra_config=None,
        exit_kinds=None,
        hide_frames_from=None,
    ):
        self.flash_dir = Path(flash_dir) if flash_dir is not None else default_flash_dir()
        self.profile = profile
        self.object = object
        self.plant_seed = int(plant_seed)
        self.seed = int(seed)
        self.link = Path(link) if link else None
        self.speed = float(speed)
        self.control = control
        self.heapsize = heapsize
        self.extra_config = dict(extra_config or {})
        self._launcher = launcher or self._vmproc_launcher
        self._exit_kinds_override = dict(exit_kinds or {})
        dirs = [str(Path(__file__).resolve().parent / "vm")] + [str(d) for d in (hide_frames_from or ())]
        self._hide_re = re.compile(
            rb'  File "(?:'
            + b"|".join(re.escape(os.fsencode(d)) for d in dirs)
            + rb')/[^"\r\n]*", line \d+, in [^\r\n]*\r?$'
        )
        self._carry = b""  # an incomplete output line that may be a traceback frame
        self._binary_out = False  # "mpremote mount" active: output passes untouched
        self._in_tail = b""
        self._eot = b""  # trailing 0x04s of the VM's output, held (see _vm_output)
        self._eot_at = 0.0
        self._carry_at = 0.0
        self._log = log if log is not None else sys.stderr
        self.device = None
        self.boots = 0
        self.crashes = 0
        self._thread = None
        self._stop = threading.Event()
        self._ma = None  # pty A master
        self.host_connected = False  # some program has the port open
        self._out_progress_at = 0.0
        self._mb = None  # pty B master (current VM)
        self._proc = None
        self._wake_r, self._wake_w = None, None
        self._out = bytearray()  # to the host (already fixed up)
        self._in = bytearray()  # host bytes waiting for the VM
        self._last_cr = False  # last byte sent to the host was \r (for the \n fix-up)
        self._mode = "friendly"  # REPL the VM is in, tracked from its output
        self._tail = b""  # last VM output bytes, to find markers across reads
        self._phase = "run"  # "run" | "to_raw" (new VM being put into raw REPL)
        self._hold = bytearray()  # VM output held during "to_raw"
        self._phase_deadline = 0.0
        self._sent_ctrl_a = False  # "to_raw": Ctrl-A already typed into the new VM
        self._crash_times = []
        self._spawned_at = 0.0
        self._restart_at = None  # monotonic time of a delayed restart (crash back-off)
        self._restart_args = None
        # the REPL's input state, followed from the VM's prompts and the host's bytes (_scan_host):
        # _at "friendly" | "raw" while a REPL reads a line (None: code runs or unknown), _empty its line
        self._at = None
        self._empty = False
        self._reset_req = None  # (deadline, "friendly" | "raw"): host asked for a soft reset
        self._ctrl_c_at = 0.0  # last 0x03 written while code ran
        self._console_tty = None  # pty B's slave path, what the VM's fds 0/1 must point to
        self._fresh_next = False  # the next VM starts a fresh world (default launcher)

    # ----- public ---------------------------------------------------------------------------------
    def start(self):
        """Open the port, start the VM at power-up (main.py runs) and return the device path."""
        if self._thread is not None:
            return self.device
        self.flash_dir.mkdir(parents=True, exist_ok=True)
        self._ma, sa = os.openpty()
        _set_raw(sa)  # the settings stay with the pty after this fd closes (Linux)
        _nonblock(self._ma)
        self.device = os.ttyname(sa)
        os.close(sa)  # no slave open = no host: the master then reports a hang-up
        if self.link:
            try:
                if self.link.is_symlink() or self.link.exists():
                    self.link.unlink()
            except OSError:
                pass
            self.link.symlink_to(self.device)
        self._wake_r, self._wake_w = os.pipe()
        _nonblock(self._wake_r)
        _nonblock(self._wake_w)
        try:
            self._spawn(run_main=True, reason="power-up")
        except BaseException:
            self.stop()
            raise
        self._thread = threading.Thread(target=self._relay, name="vboard-relay", daemon=True)
        self._thread.start()
        return self.device

    def stop(self, timeout=5.0):
        """Stop the relay and the VM (SIGTERM, then SIGKILL), close the ports; bounded by ``timeout`` s."""
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout)
        self._kill_vm(timeout=min(timeout, EXIT_WAIT_S))
        for fd in (self._ma, self._wake_r, self._wake_w):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._ma = self._wake_r = self._wake_w = None
        if self.link:
            try:
                if self.link.is_symlink() and os.readlink(self.link) == self.device:
                    self.link.unlink()
            except OSError:
                pass
        self._thread = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    @property
    def mode(self):
        """The REPL the VM was last seen in: "friendly" or "raw"."""
        return self._mode

    @property
    def vm_pid(self):
        p = self._proc
        return p.pid if p is not None and p.poll() is None else None

    # ----- VM processes ---------------------------------------------------------------------------
    def config(self, run_main):
        """The VM configuration (the keys softhand_sim.vmproc's builder takes)."""
        cfg = dict(
            flash_dir=str(self.flash_dir),
            profile=self.profile,
            object=self.object,
            plant_seed=self.plant_seed,
            seed=self.seed,
            speed=self.speed,
            run_main=bool(run_main),
            realtime=True,
            control=self.control,
        )
        if self.heapsize:
            cfg["heapsize"] = self.heapsize
        cfg.update(self.extra_config)
        return cfg

    def _vmproc_launcher(self, run_main, reason):
        from softhand_sim import vmproc

        # reason sets the firmware's reset_cause; "power-up"/"crash" start a fresh world, the others
        # resume the plant and virtual clock from the state file the last VM left
        fresh, self._fresh_next = self._fresh_next, False
        return vmproc.build_command(interactive=True, reason=reason, fresh=fresh, **self.config(run_main))

    def _state_path(self):
        from softhand_sim import vmproc

        return Path(self.extra_config.get("state") or vmproc.state_dir(self.flash_dir) / "state.json")

    def _world_saved(self):
        """True if the last VM left a resumable snapshot (always True with a custom launcher)."""
        if self._launcher != self._vmproc_launcher:
            return True
        import json

        try:
            return bool(json.loads(self._state_path().read_text()).get("resume"))
        except (OSError, ValueError, AttributeError):
            return False

    def _say_lost(self, why):
        """Say on the console (as a board prints after a crash) and on the log that the simulated world
        could not be carried over and starts fresh."""
        self._say(why + "; the simulated world starts fresh")
        self._emit(b"virtual board: " + why.encode("ascii", "replace") + LOST_TAIL)

    def _say(self, msg):
        try:
            print("virtual board: " + msg, file=self._log, flush=True)
        except Exception:
            pass

    def _spawn(self, run_main, reason, raw=None):
        """Start a VM. ``raw``: put it into the raw REPL (default: a soft reset without main.py)."""
        argv, env = self._launcher(run_main, reason)
        mb, sb = os.openpty()
        _set_raw(sb, isig=True)
        try:
            self._console_tty = os.ttyname(sb)
        except OSError:
            self._console_tty = None

        def pre():
            # own session with pty B as controlling terminal, so 0x03 -> SIGINT reaches the VM only.
            os.setsid()
            fcntl.ioctl(0, termios.TIOCSCTTY, 0)
            # SIGINT ignored until MicroPython installs its own handler, so an early Ctrl-C cannot kill
            # the CPython wrapper around the VM (the relay holds 0x03 back until then: _hold_ctrl_c).
            signal.signal(signal.SIGINT, signal.SIG_IGN)

        try:
            proc = subprocess.Popen(
                argv, env=env, stdin=sb, stdout=sb, stderr=sb, preexec_fn=pre, close_fds=True, cwd=str(self.flash_dir)
            )
        except BaseException:
            os.close(mb)
            raise
        finally:
            os.close(sb)
        _nonblock(mb)
        self._proc, self._mb = proc, mb
        self.boots += 1
        self._binary_out = False  # a new VM has no remote mount
        self._spawned_at = time.monotonic()
        self._tail = b""
        self._at, self._empty, self._reset_req = None, False, None
        if raw is None:
            raw = reason == KIND_SOFT and not run_main
        if raw:
            # soft reset from the raw REPL: swallow the friendly banner, enter raw REPL (see _vm_output)
            self._phase = "to_raw"
            self._hold = bytearray()
            self._phase_deadline = time.monotonic() + RAW_RESTART_TIMEOUT_S
        else:
            self._phase = "run"
            self._mode = "friendly"

    def _kill_vm(self, timeout=EXIT_WAIT_S):
        p = self._proc
        if p is not None and p.poll() is None:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(p.pid, sig)
                except (ProcessLookupError, PermissionError):
                    pass
                try:
                    p.wait(timeout)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if self._mb is not None:
            try:
                os.close(self._mb)
            except OSError:
                pass
            self._mb = None
        self._proc = None

    def _vm_exited(self):
        """The VM's console closed: reap it, decide the restart kind and restart."""
        p = self._proc
        code = None
        if p is not None:
            try:
                code = p.wait(EXIT_WAIT_S)
            except subprocess.TimeoutExpired:
                self._say("VM closed its console but did not exit; killing it")
        was_raw = self._mode == "raw"
        req, idle = self._reset_req, self._at
        self._reset_req = None
        self._kill_vm()
        self._flush_carry()
        if self._phase == "to_raw":  # died before reaching raw REPL: let its output through
            self._emit(bytes(self._hold))
            self._hold = bytearray()
            self._phase = "run"
        kinds = _exit_kinds()
        kinds.update(self._exit_kinds_override)
        kind = kinds.get(code, KIND_CRASH) if code is not None else KIND_CRASH
        how = ("signal %d" % -code) if code is not None and code < 0 else "code %s" % code
        if req is not None and kind == KIND_CRASH:
            # the host asked for a soft reset and the VM died on its way out (user code broke the exit
            # path): still a soft reset for the host, as on a board, with a fresh world
            kind, was_raw = KIND_SOFT, req[1] == "raw"
        if kind == KIND_SOFT:
            self._emit(self._eot)  # a board prints the exec's end marks before a soft reboot
        self._eot = b""
        if self._stop.is_set():
            return
        if kind in (KIND_SOFT, KIND_HARD, KIND_WATCHDOG, KIND_POWER) and not self._world_saved():
            self._say_lost("the VM could not save the simulated world (exit %s)" % how)
        if kind == KIND_SOFT:
            self._emit(SOFT_REBOOT)
            self._respawn(run_main=not was_raw, reason=KIND_SOFT)
            return
        now = time.monotonic()
        recent = [t for t in self._crash_times if now - t < 10.0]
        if kind == KIND_CRASH and idle is not None and len(recent) < 3:
            # died while its REPL sat idle (user code closed sys.stdin, ...): the host's REPL session goes
            # on in a fresh VM, in the same REPL mode, without main.py
            self._crash_times = recent + [now]
            self.crashes += 1
            self._say_lost("VM exited unexpectedly at the %s REPL (%s)" % (idle, how))
            self._fresh_next = True
            self._respawn(run_main=False, reason=KIND_SOFT, raw=idle == "raw")
            return
        if kind == KIND_WATCHDOG:
            self._say("watchdog reset")
        elif kind == KIND_POWER:
            self._say("power cut: booting again")
        elif kind == KIND_CRASH:
            self.crashes += 1
            self._say("VM exited unexpectedly (%s); restarting it with power-up semantics" % how)
            self._emit(b"virtual board: VM exited unexpectedly (" + how.encode() + b")" + LOST_TAIL)
            now = time.monotonic()
            self._crash_times = [t for t in self._crash_times if now - t < 10.0] + [now]
            if len(self._crash_times) > 3:
                # keeps dying: back off so a broken firmware does not spin the CPU
                self._restart_at = now + min(5.0, 0.5 * len(self._crash_times))
                self._restart_args = (True, kind)
                return
        self._respawn(run_main=True, reason=kind)

    def _respawn(self, run_main, reason, raw=None):
        """Start the next VM from the relay; if that fails, say so and retry in a second."""
        try:
            self._spawn(run_main=run_main, reason=reason, raw=raw)
        except Exception as e:
            self._say("cannot start the VM (%r); retrying in 1 s" % (e,))
            self._restart_at = time.monotonic() + 1.0
            self._restart_args = (run_main, reason)

    def _restart_lost(self, why, soft, raw):
        """The VM cannot go on (its console is closed, or it did not finish a soft reset in time): kill
        it and start a fresh world in the same REPL mode, saying so on the console. ``soft``: the host
        asked for a soft reset (``MPY: soft reboot``; main.py runs after a friendly one); else (Ctrl-C)
        the new VM waits at its REPL."""
        self._kill_vm()
        self._flush_carry()
        if self._phase == "to_raw":
            self._emit(bytes(self._hold))
            self._hold = bytearray()
            self._sent_ctrl_a = False
            self._phase = "run"
        self._eot = b""
        self._in.clear()  # typed for the dead VM
        self.crashes += 1
        self._say_lost(why)
        if soft:
            self._emit(SOFT_REBOOT)
        self._fresh_next = True
        self._respawn(run_main=soft and not raw, reason=KIND_SOFT, raw=raw)

    def _console_ok(self):
        """False if the VM closed its console (sys.stdin/sys.stdout.close(): fd 0 or 1 no longer pty B)."""
        p = self._proc
        if p is None or self._console_tty is None or p.poll() is not None:
            return True
        for fd in (0, 1):
            try:
                if os.readlink("/proc/%d/fd/%d" % (p.pid, fd)) != self._console_tty:
                    return False
            except FileNotFoundError:
                return False
            except OSError:
                return True  # no /proc (or not ours to read): cannot tell
        return True

    def _scan_host(self, data, now):
        """Follow the host's bytes through the REPL's line state; returns the bytes to queue for the VM,
        or None when the VM was restarted (Ctrl-C/Ctrl-D reaching a VM whose console is closed).

        A Ctrl-D on an empty REPL line is a soft reset request: if the VM has not exited
        SOFT_RESET_DEADLINE_S later it is killed (_relay_loop), and whatever status it exits with it is
        a soft reset for the host (_vm_exited)."""
        for i in range(len(data)):
            b = data[i]
            if b in (3, 4) and not self._console_ok():
                raw = self._mode == "raw"
                self._restart_lost("the VM's console was closed (sys.stdin/sys.stdout)", soft=b == 4, raw=raw)
                rest = data[i + 1 :]
                # what the host typed after the key goes to the new VM (a Ctrl-C's repeats are spent)
                self._in += rest.replace(b"\x03", b"") if b == 3 else rest
                return None
            at = self._at
            if at is None:
                continue
            if b == 3:
                self._empty = True
            elif b == 4:
                if self._empty:
                    self._reset_req = (now + SOFT_RESET_DEADLINE_S, at)
                    self._at = None
                elif at == "raw":
                    self._at = None  # raw REPL: run the line
            elif b == 1:
                if self._empty or at == "raw":
                    self._at, self._empty = "raw", True
            elif b == 2:
                if at == "raw" or self._empty:
                    self._at, self._empty = "friendly", True
            elif b in (10, 13) and at == "friendly":
                if not self._empty:
                    self._at = None  # a line to run (or a continuation: unknown until a prompt)
            elif b == 5:
                self._at = None  # paste / raw-paste mode: unknown until the next prompt
            else:
                self._empty = False
        return data

    def _track_prompt(self):
        """A REPL prompt at the end of the VM's output: the REPL now reads an empty line."""
        t = self._tail
        if t.endswith(b">>> "):
            self._at, self._empty, self._reset_req = "friendly", True, None
        elif t.endswith(RAW_BANNER + b">") or t.endswith(b"\x04>"):
            self._at, self._empty, self._reset_req = "raw", True, None

    # ----- byte paths -----------------------------------------------------------------------------
    def _wake(self):
        if self._wake_w is not None:
            try:
                os.write(self._wake_w, b"x")
            except OSError:
                pass

    def _emit(self, data):
        """Queue VM output for the host with the board's line ending (lone \\n -> \\r\\n)."""
        if not data:
            return
        if b"\n" in data and not self._binary_out:
            head = b""
            if self._last_cr and data[:1] == b"\n":  # "\r" ended the previous chunk
                head, data = b"\n", data[1:]
            data = head + _LONE_LF.sub(b"\r\n", data)
        self._last_cr = data[-1:] == b"\r"
        self._out += data

    def _track(self, data):
        """Follow which REPL the VM is in from its output (markers may span reads)."""
        buf = self._tail + data
        r = buf.rfind(RAW_BANNER)
        f = buf.rfind(FRIENDLY_MARK)
        if r >= 0 or f >= 0:
            self._mode = "raw" if r > f else "friendly"
        self._tail = buf[-64:]

    def _filter_frames(self, data):
        """Drop traceback lines of VM-side frames. A trailing partial line that could be such a frame is
        kept back (``_carry``) until its end arrives or the output goes quiet (flushed by the relay)."""
        buf = self._carry + data if self._carry else data
        self._carry = b""
        tail = buf[buf.rfind(b"\n") + 1 :]
        maybe = tail and (tail.startswith(_FRAME_HEAD) or _FRAME_HEAD.startswith(tail))
        if not maybe and _FRAME_HEAD not in buf:
            return buf
        lines = buf.split(b"\n")
        last = lines.pop()
        if last and len(last) < 1024 and (last.startswith(_FRAME_HEAD) or _FRAME_HEAD.startswith(last)):
            self._carry, self._carry_at = last, time.monotonic()
            last = b""
        out = [ln for ln in lines if not self._hide_re.match(ln)]
        out.append(last)
        return b"\n".join(out)

    def _flush_carry(self):
        if self._carry:
            c, self._carry = self._carry, b""
            if not self._hide_re.match(c):
                self._emit(c)

    def _vm_output(self, data):
        self._track(data)
        self._track_prompt()
        if self._binary_out and self._phase != "to_raw":
            self._emit(data)
            return
        if self._phase != "to_raw":
            data = self._filter_frames(data)
            if self._eot:
                data, self._eot = self._eot + data, b""
            if data.endswith(b"\x04\x04"):
                # the raw REPL's two end-of-output marks: held until more output, quiet, or the VM's
                # exit (a hard reset drops them: a board resets at once and prints nothing of the exec's
                # end). Only these two: a single 0x04 is raw-paste's end-of-data ack, mpremote waits on it
                self._eot, self._eot_at = b"\x04\x04", time.monotonic()
                data = data[:-2]
            self._emit(data)
            return
        self._hold += data
        m = _BANNER_RE.search(self._hold)
        if m and not self._sent_ctrl_a:
            # boot.py's output stays; the banner goes; then Ctrl-A as the host would type it.
            self._emit(bytes(self._hold[: m.start()]))
            del self._hold[: m.end()]
            self._sent_ctrl_a = True
            self._write_vm(b"\x01")
        if self._sent_ctrl_a:
            i = self._hold.find(RAW_BANNER + b">")
            if i >= 0:
                # the unix REPL prefixes "\r\n" (its new prompt line); a board after soft reset does not
                self._emit(bytes(self._hold[i:]))
                self._hold = bytearray()
                self._sent_ctrl_a = False
                self._phase = "run"
                self._mode = "raw"

    def _hold_ctrl_c(self, now):
        """True while a 0x03 for the VM must wait: its console would turn it into SIGINT but the VM has
        no SIGINT handler yet (still starting). Delivered then, it would be lost; held, it interrupts
        boot.py/main.py as soon as MicroPython can raise KeyboardInterrupt. Bounded by CTRL_C_HOLD_S."""
        if 3 not in self._in or self._proc is None or now - self._spawned_at > CTRL_C_HOLD_S:
            return False
        try:
            if not termios.tcgetattr(self._mb)[3] & termios.ISIG:
                return False  # the VM's REPL is reading: 0x03 is a plain character
        except termios.error:
            return False
        return not _sigint_caught(self._proc.pid)

    def _isig(self):
        try:
            return bool(termios.tcgetattr(self._mb)[3] & termios.ISIG)
        except (termios.error, TypeError):
            return False

    def _in_held(self, now):
        """True while the host's input must wait: a Ctrl-C for a VM still starting (_hold_ctrl_c), or a
        second 0x03 within CTRL_C_GAP_S of the last while code runs: the unix VM exits at once (status 1)
        on a SIGINT that arrives while the previous one is still pending, a board does not."""
        if self._hold_ctrl_c(now):
            return True
        return self._in[:1] == b"\x03" and now - self._ctrl_c_at < CTRL_C_GAP_S and self._isig()

    def _write_vm(self, data):
        if self._mb is None:
            return
        try:
            os.write(self._mb, data)
        except OSError:
            pass

    def _relay(self):
        errors = 0
        while not self._stop.is_set():
            try:
                self._relay_loop()
            except Exception as e:  # never die silently: the board would just look hung
                errors += 1
                self._say("relay error (%d): %r" % (errors, e))
                if errors > 20:
                    self._say("giving up: relay stopped")
                    raise
                time.sleep(0.1)

    def _host_connected(self):
        """True while some program has the port open (the master reports no hang-up)."""
        p = select.poll()
        p.register(self._ma, select.POLLIN)
        for _, ev in p.poll(0):
            if ev & select.POLLHUP:
                return False
        return True

    def _relay_loop(self):
        """The supervisor thread: the deadlines due, then one poll of the VM's console (B) and the host's
        port (A), then the bytes each way. Ends when stop() sets _stop."""
        while not self._stop.is_set():
            now = time.monotonic()
            if self._run_timers(now):
                continue
            connected = self._track_host(now)
            ready = self._poll(connected, now)
            if ready is None:
                return
            if self._wake_r in ready:
                try:
                    os.read(self._wake_r, 512)
                except OSError:
                    pass
            evb = ready.get(self._mb, 0) if self._mb is not None else 0
            if self._read_vm(evb):
                continue
            eva = ready.get(self._ma, 0)
            if eva & select.POLLIN and self._read_host(now):
                continue
            if evb & select.POLLOUT and self._in and self._mb is not None:
                self._send_to_vm(now)
            if eva & select.POLLOUT and self._out:
                self._send_to_host(now)

    def _run_timers(self, now):
        """What is due at ``now``: a scheduled restart, the raw-REPL and soft-reset deadlines, held output.
        True when a lost soft reset restarted the VM (the loop then starts over)."""
        if self._restart_at is not None and now >= self._restart_at:
            run_main, kind = self._restart_args
            self._restart_at = None
            self._respawn(run_main=run_main, reason=kind)
        if self._phase == "to_raw" and now > self._phase_deadline:
            self._say("restarted VM did not reach its raw REPL in %.0f s" % RAW_RESTART_TIMEOUT_S)
            self._emit(bytes(self._hold))
            self._hold = bytearray()
            self._sent_ctrl_a = False
            self._phase = "run"
        if self._reset_req is not None and now > self._reset_req[0] and self._proc is not None:
            raw = self._reset_req[1] == "raw"
            self._restart_lost(
                "the VM did not finish its soft reset in %.0f s" % SOFT_RESET_DEADLINE_S, soft=True, raw=raw
            )
            return True
        if self._carry and now - self._carry_at > 2 * SELECT_PERIOD_S:
            self._flush_carry()  # output went quiet in the middle of a line: let it out
        if self._eot and now - self._eot_at > EOT_HOLD_S:
            self._emit(self._eot)
            self._eot = b""
        return False

    def _track_host(self, now):
        """Whether a host has port A open; the output queue follows (dropped with no host or a host that
        does not read). Returns the connected flag."""
        connected = self._host_connected()
        if connected != self.host_connected:
            self.host_connected = connected
            self._out_progress_at = now
        if not connected:
            # no host: output goes nowhere, as a board's USB serial drops it with no host attached
            self._out.clear()
        elif len(self._out) > OUT_HIGH_BYTES and now - self._out_progress_at > OUT_STALL_S:
            # a host that keeps the port open but does not read: drop the oldest, keep the VM going
            del self._out[: len(self._out) - OUT_HIGH_BYTES]
            self._out_progress_at = now
        return connected

    def _poll(self, connected, now):
        """One poll (at most SELECT_PERIOD_S) of the wake pipe, port A and the VM's console: {fd: events},
        or None when the ptys went away because stop() closed them."""
        poll = select.poll()
        poll.register(self._wake_r, select.POLLIN)
        if connected:
            poll.register(self._ma, select.POLLIN | (select.POLLOUT if self._out else 0))
        if self._mb is not None:
            ev = 0
            if len(self._out) <= OUT_HIGH_BYTES:  # else back-pressure: the VM waits, as on USB
                ev |= select.POLLIN
            if self._in and self._phase == "run" and not self._in_held(now):
                ev |= select.POLLOUT
            poll.register(self._mb, ev)
        try:
            return dict(poll.poll(int(SELECT_PERIOD_S * 1000)))
        except (OSError, ValueError):
            if self._stop.is_set():
                return None
            raise

    def _read_vm(self, evb):
        """The VM's console output (poll events ``evb``) into _vm_output; True when the VM exited."""
        if evb & (select.POLLIN | select.POLLHUP | select.POLLERR):
            try:
                data = os.read(self._mb, 65536)
            except BlockingIOError:
                data = None
            except OSError as e:
                if e.errno != errno.EIO:
                    raise
                data = b""
            if data:
                self._vm_output(data)
            elif data == b"":
                self._vm_exited()
                return True
        elif self._mb is not None and self._proc is not None and self._proc.poll() is not None:
            # exited but the console still reads as open (a leaked fd): treat as exited
            self._vm_exited()
            return True
        return False

    def _read_host(self, now):
        """The host's bytes from port A, through _scan_host (Ctrl-C, resets, raw REPL), into the VM's input
        queue. True when _scan_host took the bytes to restart the VM (the loop then starts over)."""
        try:
            data = os.read(self._ma, 65536)
        except (BlockingIOError, InterruptedError):
            data = b""
        except OSError as e:
            if e.errno != errno.EIO:
                raise
            data = b""
        if data:
            data = self._scan_host(data, now)
            if data is None:
                return True
        if data:
            scan = self._in_tail + data
            if _MOUNT_CALL in scan:
                # mpremote mount: its file protocol runs binary through stdout from now on
                self._binary_out = True
            self._in_tail = scan[-len(_MOUNT_CALL) :]
            self._in += data
            if len(self._in) > IN_LIMIT_BYTES:
                del self._in[: len(self._in) - IN_LIMIT_BYTES]
        return False

    def _send_to_vm(self, now):
        """Queued host bytes to the VM's console: one Ctrl-C per write, spaced (see _in_held)."""
        chunk = self._in
        i = chunk.find(b"\x03")
        if i >= 0 and self._isig():
            # one Ctrl-C per write, spaced (see _in_held)
            chunk = chunk[: i + 1] if i == 0 else chunk[:i]
        try:
            n = os.write(self._mb, chunk)
            if chunk[n - 1 : n] == b"\x03":
                self._ctrl_c_at = now
            del self._in[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            pass  # VM going away; its exit is handled on the read side

    def _send_to_host(self, now):
        """Queued VM output to the host's port A."""
        try:
            n = os.write(self._ma, self._out)
            del self._out[:n]
            self._out_progress_at = now
        except (BlockingIOError, InterruptedError):
            pass
        except OSError as e:
            if e.errno != errno.EIO:
                raise
