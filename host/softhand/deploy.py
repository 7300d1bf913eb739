# SPDX-License-Identifier: MIT
"""``softhand deploy``: put the firmware on a board with the real mpremote, verify it, restart it.

Layout on the board (DESIGN.md): ``/main.py``, ``/boot.py``, ``/lib/softhand_fw/*``,
``/lib/softhand_shared/*``, optional ``/softhand_profile``. Steps, each one ``python -m mpremote connect PORT
...`` subprocess with its own timeout (mpremote has none of its own on a pty that stops answering), run with
``resume`` so that mpremote does not soft-reset the board on entry (a soft reset would stop the Timer that
feeds the firmware's unstoppable watchdog, and the board would hard-reset mid-copy):

1. probe: one ``exec`` prints the board's ``sys.implementation._mpy`` and the SHA-256 of every file of ours
   already on it;
2. with ``--mpy``: compile the package modules with mpy-cross for the board's bytecode version and native
   architecture (``_mpy``: bits 0-7 version, 8-9 sub-version, 10-13 architecture); main.py/boot.py stay .py;
3. write: one chained mpremote run makes the folders, copies only files whose hash differs, writes
   ``/softhand_profile`` and removes stale files in our two package folders (modules no longer shipped and
   the ``.py``/``.mpy`` twin of each module, which would otherwise shadow or be shadowed by the new one);
4. verify: probe again and compare every hash with what should be there;
5. restart: soft reset from the friendly REPL (Ctrl-D runs boot.py then main.py) or ``mpremote reset``
   (``--reset hard``), then ``hello`` must answer with this host's protocol and the firmware version shipped.

Progress goes to stderr; ``--json`` prints a summary object on stdout.
"""

import hashlib
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from softhand import link

# sys.implementation._mpy >> 10 -> mpy-cross -march name (MicroPython docs, "MicroPython .mpy files")
MPY_ARCHS = (
    None,
    "x86",
    "x64",
    "armv6",
    "armv6m",
    "armv7m",
    "armv7em",
    "armv7emsp",
    "armv7emdp",
    "xtensa",
    "xtensawin",
    "rv32imc",
    "rv64imc",
)
PACKAGES = (("softhand_fw", "/lib/softhand_fw"), ("softhand_shared", "/lib/softhand_shared"))
PROFILE_PATH = "/softhand_profile"
PROFILES = ("pico", "esp32s3")
PROBE_TAG = "SOFTHAND_PROBE"
# firmware modules only CircuitPython imports (see softhand.circuitpy): not shipped to a MicroPython board
# nor in its mip package
CIRCUITPY_ONLY = ("hal_circuitpy.py", "calstore_nvm.py")


class DeployError(Exception):
    """Deployment failed; the message says at which step and why."""


# Runs on the board. Prints one line: PROBE_TAG {json}. Hash None when hashlib is missing (copied then).
_PROBE = r"""
import os, sys, json
try:
    import hashlib, binascii
except ImportError:
    hashlib = None
def _h(p):
    if hashlib is None:
        return None
    try:
        d = hashlib.sha256()
        with open(p, 'rb') as f:
            while True:
                b = f.read(512)
                if not b:
                    break
                d.update(b)
        return binascii.hexlify(d.digest()).decode()
    except OSError:
        return False
_r = {}
def _w(d):
    try:
        it = list(os.ilistdir(d))
    except OSError:
        return
    for e in it:
        p = d + '/' + e[0]
        if e[1] & 0x4000:
            _w(p)
        else:
            _r[p] = _h(p)
for _p in ('/main.py', '/boot.py', '%(profile)s'):
    _x = _h(_p)
    if _x is not False:
        _r[_p] = _x
for _d in %(dirs)r:
    _w(_d)
print('%(tag)s', json.dumps({'mpy': getattr(sys.implementation, '_mpy', 0), 'platform': sys.platform,
      'impl': sys.implementation.name, 'version': list(sys.implementation.version[:3]), 'files': _r}))
""" % {"profile": PROFILE_PATH, "dirs": tuple(d for _, d in PACKAGES), "tag": PROBE_TAG}


def firmware_sources():
    """(board_dir, shared_dir): where board/main.py, board/softhand_fw and shared/softhand_shared are."""
    import softhand_fw
    import softhand_shared

    fw = Path(softhand_fw.__file__).resolve().parent
    board_dir = fw.parent
    if not (board_dir / "main.py").exists():
        raise DeployError("cannot find main.py next to %s: deploy needs the source checkout" % fw)
    return board_dir, Path(softhand_shared.__file__).resolve().parent.parent


def local_fw_version(board_dir, shared_dir=None):
    """The firmware version string shipped (what the board reports as ``fw`` in ``hello``), read from
    the source (not imported: another checkout may be the one deployed): ``FW_VERSION`` in
    softhand_shared/version.py, else a FW_VERSION/__version__ in softhand_fw/config.py or __init__.py."""
    cands = []
    if shared_dir is not None:
        cands.append(shared_dir / "softhand_shared" / "version.py")
    cands += [board_dir / "softhand_fw" / n for n in ("version.py", "config.py", "__init__.py")]
    for p in cands:
        if p.exists():
            m = re.search(r"^(?:FW_VERSION|__version__|VERSION)\s*=\s*['\"]([^'\"]+)['\"]", p.read_text(), re.M)
            if m:
                return m.group(1)
    return None


def plan_files(board_dir, shared_dir, mpy_opts=None, workdir=None, progress=None):
    """{remote path: local path} of everything that belongs on the board.

    With ``mpy_opts`` (dict ``march``, ``bytecode``), package modules are compiled into ``workdir``
    and shipped as ``.mpy``; main.py and boot.py always stay source (the board runs them by name).
    """
    files = {"/main.py": board_dir / "main.py"}
    if (board_dir / "boot.py").exists():
        files["/boot.py"] = board_dir / "boot.py"
    roots = {"softhand_fw": board_dir / "softhand_fw", "softhand_shared": shared_dir / "softhand_shared"}
    for pkg, remote in PACKAGES:
        root = roots[pkg]
        for src in sorted(root.rglob("*.py")):
            if "__pycache__" in src.parts or (pkg == "softhand_fw" and src.name in CIRCUITPY_ONLY):
                continue
            rel = src.relative_to(root).as_posix()
            if mpy_opts is None:
                files[remote + "/" + rel] = src
                continue
            out = Path(workdir) / pkg / (rel[:-3] + ".mpy")
            out.parent.mkdir(parents=True, exist_ok=True)
            compile_mpy(src, out, "%s/%s" % (pkg, rel), mpy_opts)
            files[remote + "/" + rel[:-3] + ".mpy"] = out
    if progress:
        progress("%d files to place" % len(files))
    return files


def compile_mpy(src, out, source_name, opts, timeout=60):
    cmd = [sys.executable, "-m", "mpy_cross"]
    if opts.get("bytecode"):
        cmd += ["-b", opts["bytecode"]]
    if opts.get("march"):
        cmd.append("-march=" + opts["march"])
    cmd += ["-s", source_name, "-o", str(out), str(src)]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise DeployError("mpy-cross timed out on %s" % src)
    if p.returncode != 0:
        raise DeployError("mpy-cross failed on %s: %s" % (src, (p.stderr or p.stdout).strip()))


def mpy_options(mpy):
    """mpy-cross options for a board reporting ``sys.implementation._mpy`` = ``mpy``.

    Raises DeployError when the board reports no .mpy support (0) or an unknown architecture.
    """
    if not mpy:
        raise DeployError("the board reports no .mpy support (sys.implementation._mpy missing): deploy without --mpy")
    ver, sub, arch = mpy & 0xFF, (mpy >> 8) & 3, (mpy >> 10) & 0xF
    if arch >= len(MPY_ARCHS):
        raise DeployError("unknown native architecture %d in _mpy=%d" % (arch, mpy))
    opts = {"version": "%d.%d" % (ver, sub), "march": MPY_ARCHS[arch]}
    if (ver, sub) != (6, 3):
        # mpy-cross 1.29 emits 6.3; the PyPI package carries older compilers selected by -b
        opts["bytecode"] = "%d.%d" % (ver, sub) if ver == 6 else str(ver)
    return opts


def sha256_file(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class Mpremote:
    """Runs ``python -m mpremote connect PORT <args>`` with a timeout; raises DeployError on failure."""

    def __init__(self, port, progress=None):
        self.port = port
        self.progress = progress or (lambda msg: None)

    def run(self, args, timeout=60.0, what="mpremote", resume=True):
        # "resume": no automatic soft reset on entering the raw REPL. The firmware's watchdog cannot be
        # stopped on rp2/esp32 and a soft reset ends the Timer that feeds it after a clean Ctrl-C exit,
        # so the board would hard-reset in the middle of the copy (softhand_fw/watchdog.py "Known limit").
        cmd = [sys.executable, "-m", "mpremote", "connect", self.port] + (["resume"] if resume else []) + list(args)
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired as e:
            raise DeployError(
                "%s: mpremote did not finish within %.0f s (board not answering on %s?)" % (what, timeout, self.port)
            ) from e
        if p.returncode != 0:
            msg = (p.stderr.strip() or p.stdout.strip() or "exit code %d" % p.returncode).splitlines()
            raise DeployError("%s failed on %s: %s" % (what, self.port, " | ".join(msg[-4:])))
        return p.stdout

    def probe(self, timeout=60.0):
        out = self.run(["exec", _PROBE], timeout=timeout, what="probing the board")
        for line in out.splitlines():
            if line.startswith(PROBE_TAG + " "):
                return json.loads(line[len(PROBE_TAG) + 1 :])
        raise DeployError("probing the board: no answer from the probe script (output: %r)" % out[-300:])


def _remote_dirs(paths):
    dirs = set()
    for p in paths:
        parts = p.split("/")[1:-1]
        for i in range(1, len(parts) + 1):
            dirs.add("/" + "/".join(parts[:i]))
    return sorted(dirs, key=lambda d: (d.count("/"), d))


def deploy(port, mpy=False, profile=None, reset="soft", progress=None, timeout=240.0, sources=None):
    """Deploy the firmware to the board on ``port``; return a summary dict.

    ``profile``: None (leave /softhand_profile alone) or one of PROFILES. ``reset``: "soft" (Ctrl-D at
    the friendly REPL), "hard" (``mpremote reset``, machine.reset()) or "none". Raises DeployError, or
    a softhand.link.LinkError from the final ``hello``. ``sources``: (board_dir, shared_dir) to deploy
    instead of this checkout's (tests deploy an "older" tree this way).
    """
    progress = progress or (lambda msg: None)
    t0 = time.monotonic()
    if profile is not None and profile not in PROFILES:
        raise DeployError("unknown profile %r (choose from %s)" % (profile, ", ".join(PROFILES)))
    board_dir, shared_dir = (Path(sources[0]), Path(sources[1])) if sources else firmware_sources()
    fw_version = local_fw_version(board_dir, shared_dir)
    mp = Mpremote(port, progress)

    progress("probing %s" % port)
    before = mp.probe()
    progress(
        "board: %s %s, %s, _mpy=%s, %d softhand files present"
        % (
            before["impl"],
            ".".join(map(str, before["version"])),
            before["platform"],
            before["mpy"],
            len(before["files"]),
        )
    )
    with tempfile.TemporaryDirectory(prefix="softhand-mpy-") as work:
        mpy_opts = mpy_options(before["mpy"]) if mpy else None
        if mpy_opts:
            progress(
                "compiling with mpy-cross for .mpy %s, arch %s" % (mpy_opts["version"], mpy_opts["march"] or "none")
            )
        files = plan_files(board_dir, shared_dir, mpy_opts, work, progress)
        want = {r: sha256_file(l) for r, l in files.items()}
        if profile is not None:
            want[PROFILE_PATH] = hashlib.sha256((profile + "\n").encode()).hexdigest()
        present = before["files"]
        copy = [r for r in files if present.get(r) != want[r] or want[r] is None]
        ours = tuple(d + "/" for _, d in PACKAGES)
        stale = sorted(r for r in present if r.startswith(ours) and r not in files)
        skipped = len(files) - len(copy)
        progress("%d to copy, %d unchanged, %d stale to remove" % (len(copy), skipped, len(stale)))

        args = []
        setup = ["import os"]
        for d in _remote_dirs(list(files)):
            setup.append("try:\n os.mkdir(%r)\nexcept OSError:\n pass" % d)
        for r in stale:
            setup.append("os.remove(%r)" % r)
        if profile is not None and present.get(PROFILE_PATH) != want[PROFILE_PATH]:
            setup.append("f=open(%r,'w')\nf.write(%r)\nf.close()" % (PROFILE_PATH, profile + "\n"))
        if len(setup) > 1:
            args += ["exec", "\n".join(setup)]
        for r in copy:
            if args:
                args.append("+")
            args += ["fs", "cp", str(files[r]), ":" + r]
        nbytes = sum(Path(files[r]).stat().st_size for r in copy)
        if args:
            progress("writing %d files (%d bytes)" % (len(copy), nbytes))
            mp.run(args, timeout=min(timeout, 60.0 + nbytes / 500.0), what="writing the firmware")

    progress("verifying")
    after = mp.probe()
    # a board without hashlib reports None: presence is all that can be checked there
    bad = [r for r in want if after["files"].get(r) not in (want[r], None) and r in after["files"]]
    missing = [r for r in want if r not in after["files"]]
    left = sorted(r for r in after["files"] if r.startswith(ours) and r not in files)
    if missing or bad or left:
        raise DeployError(
            "verification failed: missing %s, wrong hash %s, stale %s"
            % (missing or "none", bad or "none", left or "none")
        )

    hello = None
    if reset != "none":
        hello = restart(port, reset, mp, progress)
        if fw_version and hello.get("fw") != fw_version:
            raise DeployError(
                "the board restarted but runs firmware %r, not the deployed %r" % (hello.get("fw"), fw_version)
            )
        progress("running firmware %s, protocol %s" % (hello.get("fw"), hello.get("proto")))
    return {
        "port": port,
        "copied": copy,
        "skipped": skipped,
        "removed": stale,
        "bytes": nbytes,
        "mpy": bool(mpy),
        "mpy_version": mpy_opts["version"] if mpy_opts else None,
        "arch": mpy_opts["march"] if mpy_opts else None,
        "profile": profile,
        "verified": True,
        "firmware": fw_version,
        "hello": hello,
        "seconds": round(time.monotonic() - t0, 2),
    }


def restart(port, how, mp=None, progress=None, timeout=20.0):
    """Restart the board so main.py runs, and return its ``hello`` (protocol checked)."""
    progress = progress or (lambda msg: None)
    if how == "hard":
        progress("hard reset (machine.reset())")
        (mp or Mpremote(port)).run(["reset"], timeout=30, what="resetting the board", resume=False)
        time.sleep(0.5)
    else:
        progress("soft reset (Ctrl-D at the REPL)")
    with link.Board.open(port, timeout=10.0) as b:
        if how == "hard":
            deadline = time.monotonic() + timeout
            while True:
                try:
                    return b.ensure_running(timeout=max(1.0, deadline - time.monotonic()))
                except link.NotRunning:
                    raise
                except link.BoardTimeout:
                    if time.monotonic() > deadline:
                        raise
        # mpremote left the board at the friendly REPL; the prompt it printed was flushed when we
        # opened the port, so do not wait for one: Ctrl-D now (the firmware ignores 0x04 if running)
        return b.ensure_running(timeout=timeout, force_reset=True)


# -- CLI ------------------------------------------------------------------------------------------


def add_arguments(p):
    p.add_argument(
        "--mpy",
        action="store_true",
        help="compile package modules with mpy-cross for the board's .mpy version and architecture",
    )
    p.add_argument("--profile", choices=PROFILES, help="write /softhand_profile (pin layout) on the board")
    p.add_argument(
        "--reset",
        choices=("soft", "hard", "none"),
        default="soft",
        help="how to restart after writing: soft (Ctrl-D at the REPL, default), hard (machine.reset()), none",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def run_cli(args, port):
    def progress(msg):
        print("deploy: " + msg, file=sys.stderr, flush=True)

    summary = deploy(port, mpy=args.mpy, profile=args.profile, reset=args.reset, progress=progress)
    if args.json:
        print(json.dumps(summary, indent=1, default=str))
    else:
        print(
            "deployed %d files (%d unchanged, %d stale removed) in %.1f s; %s"
            % (
                len(summary["copied"]),
                summary["skipped"],
                len(summary["removed"]),
                summary["seconds"],
                "firmware %s running" % summary["hello"]["fw"] if summary["hello"] else "not restarted",
            ),
            file=sys.stderr,
        )
    return 0
