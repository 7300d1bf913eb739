# SPDX-License-Identifier: MIT
"""Build MicroPython for QEMU's Cortex-M0 (``microbit``, ARMv6-M) with the softhand firmware frozen in.

    python tools/arm/build.py [--repo DIR] [--src PATH] [--out DIR] [--json]

Prints the firmware.elf path (or a JSON record with ``--json``). Used by ``make arm``, tests/test_arm_fw.py
and tools/bench_arm.py (``arm_build.build()``).

- Source: ``--src`` or the ``MICROPY_SRC`` environment variable: a MicroPython checkout (the folder holding
  ``py/`` and ``ports/qemu/``) or a source tarball (``micropython/...`` inside); default
  ``<repo>/../shared/vendor/micropython-1.29-preview-src.tar.gz`` (or ``<repo>/../../shared/vendor/...``
  for a worktree one folder deeper). A tarball is extracted once under
  ``<cache>/src-<hash>/``, where mpy-cross is built once.
- Firmware tree: ``--repo`` (default: this checkout) supplies ``board/`` and ``shared/``; its
  ``board/manifest.py`` freezes them (a tree without one gets the same two ``package()`` lines). The build's
  own manifest adds the test helpers: tests/fwplant.py and tools/arm/guest/*.py from THIS checkout, so a
  before/after comparison drives both firmware trees with the same plant and bench code.
- Flags: the qemu port, BOARD=MICROBIT, native emitter on (``-DMICROPY_EMIT_THUMB=1
  -DMICROPY_EMIT_INLINE_THUMB=1``; the rp2 port has it), ``MPY_CROSS_FLAGS=-march=armv6m`` (the board file
  asks for armv7m, whose frozen viper code hard-faults on an M0), littlefs v2 (``MICROPY_VFS_LFS2=1``, the
  rp2 port's filesystem; tools/arm/usermod gives it the clock it needs), default heap (140 KB).
- Cache: ``default_out()`` ($SOFTHAND_ARM_CACHE, else ~/.cache/softhand/arm: outside the checkout, so a
  fresh clone on the same machine builds MicroPython only once). The output folder ``fw-<key>/`` is keyed
  on a SHA-256 of the source's identity, the flags and the bytes of every frozen file, so it is rebuilt
  only when one of them changes; object files are shared per source + flags (``obj-<hash>/``, the same for
  every clone), so a firmware change or a new clone costs a re-freeze and a link. A file lock serialises
  concurrent builds (two pytest workers, two clones). The frozen .mpy files are always rebuilt: make would
  keep a newer one from another tree.
Standard library only (runs before the venv exists).
"""

import argparse
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TARBALL = "micropython-1.29-preview-src.tar.gz"
# CI: a clone with shared/ beside it (../shared/vendor); a git worktree one level deeper finds it one up
_CANDIDATES = [ROOT.parent / "shared" / "vendor" / TARBALL, ROOT.parents[1] / "shared" / "vendor" / TARBALL]
DEFAULT_SRC = next((c for c in _CANDIDATES if c.exists()), _CANDIDATES[0])
BUILD_VERSION = "2"  # bump when this script changes what it builds
BOARD = "MICROBIT"
CFLAGS_EXTRA = "-DMICROPY_EMIT_THUMB=1 -DMICROPY_EMIT_INLINE_THUMB=1"
MPY_CROSS_FLAGS = "-march=armv6m"
# USER_C_MODULES= is added by build(): a copy of tools/arm/usermod in the cache, named by its content, so the
# make command (and the object files) are the same for every clone
MAKE_VARS = [
    "BOARD=" + BOARD,
    "CFLAGS_EXTRA=" + CFLAGS_EXTRA,
    "MPY_CROSS_FLAGS=" + MPY_CROSS_FLAGS,
    "MICROPY_VFS_LFS2=1",
]
TOOLS = ("arm-none-eabi-gcc", "qemu-system-arm", "make")


class BuildError(RuntimeError):
    pass


def source_path(src=None):
    s = src or os.environ.get("MICROPY_SRC") or str(DEFAULT_SRC)
    return Path(s).expanduser().resolve()


def default_out():
    """The build cache: $SOFTHAND_ARM_CACHE, else the user's cache folder ($XDG_CACHE_HOME or ~/.cache, as the
    simulator's .mpy cache), not the checkout: a fresh clone (CI's case) reuses the MicroPython tree, mpy-cross
    and the object files and only re-freezes its firmware and links."""
    env = os.environ.get("SOFTHAND_ARM_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "softhand" / "arm"


def _usermod_files():
    return [p for p in sorted((HERE / "usermod").rglob("*")) if p.is_file()]


def _usermod_copy(out, key):
    """tools/arm/usermod copied to ``out/usermod-<key>`` (its content's hash): the same path for every clone."""
    dest = out / ("usermod-" + key)
    if not (dest / ".done").exists():
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(HERE / "usermod", dest)
        (dest / ".done").write_text("")
    return dest


def missing(src=None):
    """None when everything the ARM build and its run need is there, else a sentence naming what is not."""
    lost = [t for t in TOOLS if shutil.which(t) is None]
    if lost:
        return (
            "%s not found (Debian: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
            "qemu-system-arm)" % ", ".join(lost)
        )
    p = source_path(src)
    if not p.exists():
        return "MicroPython source not found at %s (set MICROPY_SRC to a checkout or the tarball)" % p
    if p.is_dir() and not (p / "ports" / "qemu").is_dir():
        return "MICROPY_SRC=%s is not a MicroPython tree (no ports/qemu)" % p
    return None


def _sha(data):
    return hashlib.sha256(data).hexdigest()


def _file_sha(p):
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _run(cmd, log, cwd=None, timeout=900):
    with open(log, "ab") as f:
        f.write(("$ %s\n" % " ".join(str(c) for c in cmd)).encode())
        f.flush()
        r = subprocess.run([str(c) for c in cmd], cwd=cwd, stdout=f, stderr=subprocess.STDOUT, timeout=timeout)
    if r.returncode:
        tail = Path(log).read_text(errors="replace")[-3000:]
        raise BuildError("command failed (%d): %s\nlog %s:\n%s" % (r.returncode, " ".join(map(str, cmd)), log, tail))


def _mp_tree(src, out, log, jobs):
    """The MicroPython tree (extracted once from a tarball) with mpy-cross built; returns (tree, src_id)."""
    if src.is_dir():
        try:
            rev = subprocess.run(
                ["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=30
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            rev = ""
        src_id = "dir:%s:%s" % (src, rev)
        tree = src
    else:
        src_id = "tar:" + _file_sha(src)
        base = out / ("src-" + _sha(src_id.encode())[:16])
        tree = base / "micropython"
        if not (base / ".extracted").exists():
            if base.exists():
                shutil.rmtree(base)
            base.mkdir(parents=True)
            with tarfile.open(src) as t:
                t.extractall(base, filter="data") if hasattr(tarfile, "data_filter") else t.extractall(base)
            if not (tree / "ports" / "qemu").is_dir():
                found = [p.parent.parent for p in base.glob("*/ports/qemu")]
                if not found:
                    raise BuildError("%s holds no */ports/qemu" % src)
                tree = found[0]
            (base / ".extracted").write_text(str(tree))
        tree = Path((base / ".extracted").read_text())
    if not (tree / "mpy-cross" / "build" / "mpy-cross").exists():
        _run(["make", "-C", tree / "mpy-cross", "-j%d" % jobs], log)
    return tree, src_id


def _manifest(repo):
    """The build's manifest text and the list of files it freezes (for the cache key)."""
    board, shared = repo / "board", repo / "shared"
    lines = ["# generated by tools/arm/build.py"]
    bm = board / "manifest.py"
    if bm.exists():
        lines.append("include(%r)" % str(bm))
    else:  # a tree from before board/manifest.py: the same packages
        lines.append("package('softhand_fw', base_path=%r)" % str(board))
        lines.append("package('softhand_shared', base_path=%r)" % str(shared))
    lines.append("module('fwplant.py', base_path=%r)" % str(ROOT / "tests"))
    guest = HERE / "guest"
    for p in sorted(guest.glob("*.py")):
        lines.append("module(%r, base_path=%r)" % (p.name, str(guest)))
    files = (
        ([bm] if bm.exists() else [])
        + sorted((board / "softhand_fw").glob("*.py"))
        + sorted((shared / "softhand_shared").glob("*.py"))
        + [ROOT / "tests" / "fwplant.py"]
        + sorted(guest.glob("*.py"))
    )
    return "\n".join(lines) + "\n", files


def cache_keys(repo, src_id):
    """(object-files key, firmware key, manifest text): the first covers the source and the flags, the
    second also every frozen file's path and bytes."""
    text, files = _manifest(Path(repo))
    h = hashlib.sha256()
    for part in (BUILD_VERSION, src_id, " ".join(MAKE_VARS)):
        h.update(part.encode() + b"\0")
    for um in _usermod_files():
        h.update(str(um.relative_to(HERE)).encode() + b"\0" + um.read_bytes() + b"\0")
    flags_key = h.hexdigest()[:16]
    h.update(text.encode())
    for f in files:
        h.update(str(f.relative_to(f.parents[1])).encode() + b"\0" + f.read_bytes() + b"\0")
    return flags_key, h.hexdigest()[:16], text


def build(repo=None, src=None, out=None, jobs=2, quiet=True):
    """Build (or reuse) the firmware; returns a dict: elf, key, ebss, estack, heap, stack, src, repo."""
    why = missing(src)
    if why:
        raise BuildError(why)
    repo = Path(repo or ROOT).resolve()
    if not (repo / "board" / "softhand_fw").is_dir():
        raise BuildError("%s has no board/softhand_fw" % repo)
    out = Path(out or default_out()).resolve()
    out.mkdir(parents=True, exist_ok=True)
    src = source_path(src)
    with open(out / ".lock", "w") as lk:
        fcntl.flock(lk, fcntl.LOCK_EX)
        log = out / "build.log"
        tree, src_id = _mp_tree(src, out, log, jobs)
        flags_key, key, text = cache_keys(repo, src_id)
        fw = out / ("fw-" + key)
        info_p = fw / "info.json"
        if info_p.exists():
            info = json.loads(info_p.read_text())
            info["mp_tree"] = str(tree)
            return info
        if not quiet:
            print("building MicroPython (qemu %s, armv6m) with the firmware of %s ..." % (BOARD, repo), file=sys.stderr)
        tmp = out / ("tmp-" + key)
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        (tmp / "manifest.py").write_text(text)
        obj = out / ("obj-" + flags_key)
        make_vars = MAKE_VARS + ["USER_C_MODULES=" + str(_usermod_copy(out, flags_key))]
        # the frozen .mpy files are rebuilt only when a source is NEWER than them: another tree's older file
        # of the same name (a before/after comparison, a git archive) would silently keep this one's
        for stale in (obj / "frozen_mpy", obj / "frozen_content.c"):
            if stale.is_dir():
                shutil.rmtree(stale)
            elif stale.exists():
                stale.unlink()
        _run(
            [
                "make",
                "-C",
                tree / "ports" / "qemu",
                "-j%d" % jobs,
                "BUILD=" + str(obj),
                "FROZEN_MANIFEST=" + str(tmp / "manifest.py"),
            ]
            + make_vars,
            log,
        )
        shutil.copy2(obj / "firmware.elf", tmp / "firmware.elf")
        syms = {}
        nm = subprocess.run(
            ["arm-none-eabi-nm", str(tmp / "firmware.elf")], capture_output=True, text=True, timeout=60
        ).stdout
        for line in nm.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[2] in ("_ebss", "_estack"):
                syms[parts[2]] = int(parts[0], 16)
        info = {
            "key": key,
            "elf": str(fw / "firmware.elf"),
            "src": str(src),
            "src_id": src_id,
            "repo": str(repo),
            "make_vars": make_vars,
            "ebss": syms.get("_ebss"),
            "estack": syms.get("_estack"),
            "heap_bytes": 143360,
            "stack_bytes": 10240,
        }
        (tmp / "info.json").write_text(json.dumps(info, indent=1))
        if fw.exists():
            shutil.rmtree(fw)
        tmp.rename(fw)
        info["mp_tree"] = str(tree)
        return info


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--repo", help="firmware checkout to freeze (board/ + shared/; default this one)")
    ap.add_argument("--src", help="MicroPython checkout or tarball (default $MICROPY_SRC or %s)" % DEFAULT_SRC)
    ap.add_argument("--out", help="build folder (default $SOFTHAND_ARM_CACHE or ~/.cache/softhand/arm)")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print the build record as JSON")
    a = ap.parse_args(argv)
    try:
        info = build(a.repo, a.src, a.out, a.jobs, quiet=False)
    except BuildError as e:
        print("tools/arm/build.py: %s" % e, file=sys.stderr)
        return 2
    print(json.dumps(info, indent=1) if a.json else info["elf"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
