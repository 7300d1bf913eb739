"""Shared helpers for the virtual-board tests (no tests here): the real mpremote with a timeout, a raw
serial probe with deadlines, and the VM launcher.

The launcher is the product's (softhand.sim.vmproc + vm/simvm_boot.py) when the VM side is present.
Until it lands, a stand-in boot script (written into a temp dir, never into the product path) plays
the VM side: it mounts the flash folder as "/" through a small path-normalising VFS (VfsPosix alone lets
"/.." reach the folder's parent), runs boot.py and, when asked, main.py.
"""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
MPREMOTE = str(VENV_BIN / "mpremote")
MICROPYTHON = str(VENV_BIN / "micropython")
SIMVM_BOOT = ROOT / "host" / "softhand" / "sim" / "vm" / "simvm_boot.py"

# duration of every mpremote command the tests ran (for the report)
TIMINGS = []


def product_vm_available():
    if not SIMVM_BOOT.exists():
        return False
    try:
        from softhand.sim import vmproc  # noqa: F401
    except ImportError:
        return False
    return hasattr(vmproc, "build_command")


_STANDIN_MACHINE = """
# stand-in fake machine: just the resets (SIGUSR1 to the VM process = machine.reset)
import os, time
def reset():
    os.system("kill -USR1 $PPID")
    time.sleep(5)
def soft_reset():
    raise SystemExit
"""

_STANDIN_BOOT = """
import sys, os, json
cfg = json.load(open(sys.argv[1]))
import machine, time, hashlib, binascii
class FlashVfs:
    # VfsPosix joins its root and the path as given: "/.." would leave the flash folder.
    def __init__(self, root):
        self._v = os.VfsPosix(root)
        self._cwd = "/"
    def _p(self, path):
        if not path.startswith("/"):
            path = self._cwd + "/" + path
        parts = []
        for s in path.split("/"):
            if s == "" or s == ".":
                continue
            if s == "..":
                if parts:
                    parts.pop()
            else:
                parts.append(s)
        return "/" + "/".join(parts)
    def mount(self, readonly, mkfs):
        pass
    def umount(self):
        pass
    def open(self, path, mode):
        return self._v.open(self._p(path), mode)
    def ilistdir(self, path):
        p = self._p(path)
        for e in self._v.ilistdir(p):
            size = 0
            if e[1] == 0x8000:
                size = self._v.stat((p.rstrip("/") + "/" + e[0]))[6]
            yield (e[0], e[1], e[2], size)
    def stat(self, path):
        return self._v.stat(self._p(path))
    def statvfs(self, path):
        return self._v.statvfs(self._p(path))
    def mkdir(self, path):
        self._v.mkdir(self._p(path))
    def rmdir(self, path):
        self._v.rmdir(self._p(path))
    def remove(self, path):
        self._v.remove(self._p(path))
    def rename(self, a, b):
        self._v.rename(self._p(a), self._p(b))
    def chdir(self, path):
        p = self._p(path)
        if self._v.stat(p)[0] & 0x4000 == 0:
            raise OSError(20)
        self._cwd = p
    def getcwd(self):
        return self._cwd

os.umount('/')
os.mount(FlashVfs(cfg["flash_dir"]), '/')
os.chdir('/')
sys.path[:] = ['', '/lib']
def _run(name):
    try:
        os.stat(name)
    except OSError:
        return
    try:
        with open(name) as f:
            src = f.read()
        exec(compile(src, name, "exec"), globals())
    except SystemExit:
        pass
    except BaseException as e:
        sys.print_exception(e)
_run("boot.py")
if cfg["run_main"]:
    _run("main.py")
del _run
"""


def make_board(flash_dir, tmp_dir, **kw):
    """A VirtualBoard on ``flash_dir`` using the product VM side, or the stand-in until it exists."""
    from softhand.sim.vboard import VirtualBoard
    if product_vm_available():
        return VirtualBoard(flash_dir, **kw)
    sd = Path(tmp_dir) / "standin"
    sd.mkdir(parents=True, exist_ok=True)
    (sd / "machine.py").write_text(_STANDIN_MACHINE)
    (sd / "standin_boot.py").write_text(_STANDIN_BOOT)
    count = [0]

    def launcher(run_main, reason):
        count[0] += 1
        cfg = sd / ("cfg%d.json" % count[0])
        cfg.write_text(json.dumps(dict(flash_dir=str(flash_dir), run_main=bool(run_main))))
        argv = [MICROPYTHON, "-i", "-X", "heapsize=128k", str(sd / "standin_boot.py"), str(cfg)]
        return argv, dict(os.environ, MICROPYPATH=str(sd))

    return VirtualBoard(flash_dir, launcher=launcher, exit_kinds={-10: "hard"},
                        hide_frames_from=[sd], **kw)


def mp(dev, *args, timeout=30, check=True, cwd=None):
    """Run the real mpremote against ``dev``; returns CompletedProcess (text). Always bounded."""
    t0 = time.monotonic()
    p = subprocess.run([MPREMOTE, "connect", dev, *args], capture_output=True, text=True,
                       timeout=timeout, cwd=cwd)
    TIMINGS.append((" ".join(args), time.monotonic() - t0))
    if check and p.returncode != 0:
        raise AssertionError("mpremote %s -> %d\nstdout: %s\nstderr: %s"
                             % (" ".join(args), p.returncode, p.stdout, p.stderr))
    return p


class Probe:
    """A plain serial connection to the board (pyserial, as a host program would use), with deadlines."""

    def __init__(self, dev):
        import serial
        self.s = serial.Serial(dev, 115200, timeout=0.05)
        self.buf = b""

    def write(self, b):
        self.s.write(b)

    def read_until(self, pattern, timeout=10.0):
        """Read until ``pattern`` (bytes) appears; returns all bytes read up to and including it."""
        deadline = time.monotonic() + timeout
        while pattern not in self.buf:
            if time.monotonic() > deadline:
                raise AssertionError("timeout waiting for %r; got %r" % (pattern, self.buf[-800:]))
            self.buf += self.s.read(4096)
        i = self.buf.index(pattern) + len(pattern)
        out, self.buf = self.buf[:i], self.buf[i:]
        return out

    def read_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.buf += self.s.read(4096)
        out, self.buf = self.buf, b""
        return out

    def friendly(self, timeout=10.0):
        """Interrupt whatever runs and get to the friendly prompt."""
        self.write(b"\r\x03\x03")
        time.sleep(0.2)
        self.write(b"\r\x02")
        self.read_until(b">>> ", timeout)
        self.read_for(0.2)

    def close(self):
        self.s.close()
