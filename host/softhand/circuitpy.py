# SPDX-License-Identifier: MIT
"""Install the firmware on a board: CircuitPython drive copies and the MicroPython ``mip`` package.

Two ways onto a board besides ``softhand deploy`` over the REPL (issue 8):

- **CircuitPython** has no raw-REPL file transfer worth using (no ``os.ilistdir``): the board shows up as a
  USB drive named CIRCUITPY and files are copied onto it. :func:`deploy_circuitpy` lays out
  ``code.py`` (from ``board/code.py``), ``boot.py`` (from ``board/boot_circuitpy.py``),
  ``lib/softhand_fw/``, ``lib/softhand_shared/`` and optionally ``softhand_profile`` and ``calib.json``;
  :func:`flash_calibration_circuitpy` writes ``calib.json`` alone (``softhand calibrate flash --circuitpy``).
  The board-side half (``softhand_fw.calstore_nvm.CalStore``) decides between that file and the copy it
  keeps in ``microcontroller.nvm``: a file the host wrote later than the board last stored one wins.
- **MicroPython** users run ``mpremote mip install --target / <package.json>``: :func:`package_manifest`
  builds the repository's ``package.json`` listing every firmware file as source
  (``python -m softhand.circuitpy package-json [--check]`` writes or checks it), and
  :func:`build_mip_package` a compiled one (``python -m softhand.circuitpy mip-build OUT [--march ARCH]``).
  Its ``version`` is ``softhand_shared.version.FW_VERSION``, the version the board reports in ``hello``
  (``fw``), which :func:`check_fw_version` compares.

Public API: deploy_circuitpy, flash_calibration_circuitpy, read_boot_out, cli_deploy, cli_flash (the
``--circuitpy`` options of ``softhand deploy`` / ``softhand calibrate flash``), package_manifest,
package_json_text, check_package_json, build_mip_package, fw_version, check_fw_version, DeployError.
Everything here is plain file work on CPython (mpy-cross for the compiled package); no board needed.
"""

import argparse
import json
import os
import re
import sys
from pathlib import Path

# One DeployError for both ways of deploying (the CLI maps it to exit code 3, README "Exit codes"), and
# one list of the CircuitPython-only firmware files (left out of a MicroPython board and its mip package).
from softhand.deploy import CIRCUITPY_ONLY, DeployError  # noqa: F401  (re-exported)

# The repository checkout this module sits in (host/softhand/circuitpy.py -> repo root).
REPO_ROOT = Path(__file__).resolve().parents[2]

FW_PACKAGE = "softhand_fw"
SHARED_PACKAGE = "softhand_shared"
# Files of board/softhand_fw that only CircuitPython imports: left out of the MicroPython mip package
# (they import analogio & co. and would only waste a MicroPython board's flash).

CALIB_NAME = "calib.json"
PROFILE_NAME = "softhand_profile"


# ----------------------------------------------------------------------------------------------------
# sources


def _package_files(root, folder, package, skip=()):
    """Sorted ``*.py`` files of ``root/folder/package`` (no tests, no caches), skipping names in ``skip``."""
    d = Path(root) / folder / package
    if not d.is_dir():
        raise DeployError("missing source folder %s" % d)
    return sorted(p for p in d.glob("*.py") if p.name not in skip)


def fw_version(root=REPO_ROOT):
    """Return ``FW_VERSION`` from ``shared/softhand_shared/version.py`` of ``root`` as a str.

    Read from the file's text (not imported) so a checkout other than the installed one reports its own
    version; the line must be ``FW_VERSION = "x.y.z"``.
    """
    path = Path(root) / "shared" / SHARED_PACKAGE / "version.py"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DeployError("missing %s (FW_VERSION)" % path)
    m = re.search(r"^FW_VERSION\s*=\s*['\"]([^'\"]+)['\"]", text, re.M)
    if not m:
        raise DeployError("%s defines no FW_VERSION string" % path)
    return m.group(1)


# ----------------------------------------------------------------------------------------------------
# MicroPython: package.json for mpremote mip


def package_manifest(root=REPO_ROOT):
    """The ``package.json`` object for ``mpremote mip install``, built from the files in ``root``.

    Destinations are relative to the board's root (install with ``--target /``) because the firmware
    needs ``/main.py`` and ``/boot.py`` besides ``/lib``: mip joins target and destination, so
    ``--target /`` gives ``//lib/softhand_fw/app.py``, which every MicroPython filesystem (FAT, littlefs,
    VfsPosix) reads as ``/lib/softhand_fw/app.py``. Sources are relative to package.json (mip resolves a
    relative url against package.json's folder or URL, for a local path and for ``github:`` alike).
    """
    root = Path(root)
    urls = [["boot.py", "board/boot.py"], ["main.py", "board/main.py"]]
    for folder, pkg, skip in (("board", FW_PACKAGE, CIRCUITPY_ONLY), ("shared", SHARED_PACKAGE, ())):
        for p in _package_files(root, folder, pkg, skip):
            urls.append(["lib/%s/%s" % (pkg, p.name), "%s/%s/%s" % (folder, pkg, p.name)])
    for dest, src in urls:
        if not (root / src).is_file():
            raise DeployError("package source %s does not exist" % src)
    return {"urls": urls, "deps": [], "version": fw_version(root)}


def package_json_text(root=REPO_ROOT):
    """``package_manifest`` as the text stored in ``package.json``: one ``[dest, src]`` pair per line."""
    m = package_manifest(root)
    urls = ",\n".join("    " + json.dumps(u) for u in m["urls"])
    return '{\n  "urls": [\n%s\n  ],\n  "deps": %s,\n  "version": %s\n}\n' % (
        urls,
        json.dumps(m["deps"]),
        json.dumps(m["version"]),
    )


def check_package_json(root=REPO_ROOT):
    """Return None if ``root/package.json`` equals :func:`package_json_text`, else a one-line reason."""
    path = Path(root) / "package.json"
    try:
        have = json.loads(path.read_text())
    except FileNotFoundError:
        return "package.json is missing"
    except ValueError as e:
        return "package.json is not JSON: %s" % e
    want = package_manifest(root)
    if have.get("version") != want["version"]:
        return "package.json version %r != FW_VERSION %r" % (have.get("version"), want["version"])
    missing = [d for d, _ in want["urls"] if d not in dict(map(tuple, have.get("urls", ())))]
    if missing:
        return "package.json lacks %s" % ", ".join(missing)
    if have != want:
        return "package.json differs from the firmware files (run: python -m softhand.circuitpy package-json)"
    return None


def build_mip_package(out_dir, root=REPO_ROOT, march=None, bytecode=None):
    """Write a compiled mip package into ``out_dir``: ``package.json`` plus ``.mpy`` modules; -> manifest.

    A board runs .mpy: compiling the .py sources on the device needs more heap than the firmware's
    128 KB budget (the compiler's transient peak). Modules compile to portable bytecode (no ``-march``)
    unless ``march`` is given; a module mpy-cross refuses without an architecture (``_native.py``, viper)
    ships as source: it is small, and the firmware falls back to pure Python where viper is missing.
    ``bytecode``: mpy-cross ``-b`` for boards older than MicroPython 1.23 (.mpy 6.3 is the default).
    main.py and boot.py stay source (the board runs them by name). Install with
    ``mpremote mip install --target / OUT/package.json``.
    """
    import shutil
    import subprocess

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    src_pkg = package_manifest(root)
    cross = [sys.executable, "-m", "mpy_cross"]
    if bytecode:
        cross += ["-b", bytecode]
    if march:
        cross.append("-march=" + march)
    urls = []
    for dest, src in src_pkg["urls"]:
        s = Path(root) / src
        if dest.startswith("lib/"):
            mdest = dest[:-3] + ".mpy"
            target = out / mdest
            target.parent.mkdir(parents=True, exist_ok=True)
            p = subprocess.run(
                cross + ["-s", dest[4:], "-o", str(target), str(s)], capture_output=True, text=True, timeout=60
            )
            if p.returncode == 0:
                urls.append([mdest, mdest])
                continue
            if "invalid arch" not in (p.stderr + p.stdout):
                raise DeployError("mpy-cross failed on %s: %s" % (src, (p.stderr or p.stdout).strip()))
        target = out / dest
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(s, target)
        urls.append([dest, dest])
    manifest = {"urls": urls, "deps": [], "version": src_pkg["version"]}
    (out / "package.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def check_fw_version(hello, root=REPO_ROOT):
    """Compare the ``fw`` a board reported in ``OK hello {...}`` with this checkout's FW_VERSION.

    ``hello`` is the reply's JSON object (dict). Returns None when they match, else a one-line reason
    (``deploy`` prints it: the board runs other firmware than the host was built with).
    """
    want = fw_version(root)
    got = hello.get("fw") if isinstance(hello, dict) else None
    if got != want:
        return "board reports firmware %r, this host expects %r (package.json)" % (got, want)
    return None


# ----------------------------------------------------------------------------------------------------
# CircuitPython: copying onto the CIRCUITPY drive


def circuitpy_files(root=REPO_ROOT):
    """List of ``(dest, src_path)`` for a CircuitPython drive, ``dest`` relative to the drive root.

    Library files first, ``boot.py`` and ``code.py`` last: CircuitPython reloads ``code.py`` shortly after
    the drive is written, and it should then find a complete library.
    """
    root = Path(root)
    out = []
    for folder, pkg in (("shared", SHARED_PACKAGE), ("board", FW_PACKAGE)):
        for p in _package_files(root, folder, pkg):
            out.append(("lib/%s/%s" % (pkg, p.name), p))
    out.append(("boot.py", root / "board" / "boot_circuitpy.py"))
    out.append(("code.py", root / "board" / "code.py"))
    for _, src in out:
        if not src.is_file():
            raise DeployError("missing source %s" % src)
    return out


# CircuitPython 7 brought keypad and supervisor.ticks_ms(), which the backend needs.
MIN_CIRCUITPYTHON = (7, 0)
# chip named in boot_out.txt -> the profiles wired for it (docs/wiring.md)
CHIP_PROFILES = {"rp2040": ("pico",), "esp32s3": ("esp32s3",)}


def read_boot_out(drive):
    """What CircuitPython wrote in ``boot_out.txt``: {"version": (9, 2, 1) or None, "board": str, "chip": str}.

    Its first line reads like "Adafruit CircuitPython 9.2.1 on 2024-11-20; Raspberry Pi Pico with rp2040".
    """
    try:
        first = (Path(drive) / "boot_out.txt").read_text(errors="replace").splitlines()[0]
    except (OSError, IndexError):
        return {"version": None, "board": "", "chip": ""}
    m = re.search(r"CircuitPython (\d+)\.(\d+)\.(\d+)", first)
    version = tuple(int(x) for x in m.groups()) if m else None
    board = first.split(";", 1)[1].strip() if ";" in first else ""
    chip = board.rsplit(" with ", 1)[1].strip().lower() if " with " in board else ""
    return {"version": version, "board": board, "chip": chip}


def is_circuitpy_drive(drive):
    """True if ``drive`` looks like a mounted CIRCUITPY drive (CircuitPython writes ``boot_out.txt``)."""
    return (Path(drive) / "boot_out.txt").is_file()


def _write_file(path, data):
    """Write bytes ``data`` to ``path`` via a temporary name, fsync, then rename over the old file.

    A drive unplugged mid-copy then leaves the old file or the new one, never half of one; the fsync makes
    the host OS hand the bytes to the board before we go on (FAT on USB is cached write-behind).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _sync():
    if hasattr(os, "sync"):
        os.sync()


def deploy_circuitpy(drive, root=REPO_ROOT, profile=None, calib=None, force=False, log=None):
    """Copy the firmware onto the CircuitPython drive mounted at ``drive``; return the written dests.

    ``profile``: a profile name written to ``softhand_profile`` (None keeps the drive's). ``calib``: a
    calibration (dict, JSON text or bytes) flashed as in :func:`flash_calibration_circuitpy`. Files the
    drive has in ``lib/softhand_fw`` and ``lib/softhand_shared`` that the firmware no longer has (stale
    ``.py``, any ``.mpy``, which CircuitPython would import too) are removed. Unchanged files are not
    rewritten, so a repeated deploy does not wear the flash or restart the board. ``force`` skips the
    CIRCUITPY check (``boot_out.txt``). ``log(msg)`` gets one line per action.
    """
    drive = Path(drive)
    log = log or (lambda msg: None)
    if not drive.is_dir():
        raise DeployError("%s is not a folder (is the CIRCUITPY drive mounted?)" % drive)
    if not force and not is_circuitpy_drive(drive):
        raise DeployError("%s has no boot_out.txt: not a CIRCUITPY drive (use --force to copy anyway)" % drive)
    if profile is not None:
        from softhand_fw import profiles

        if profile not in profiles.PROFILES:
            raise DeployError("unknown board profile %r (known: %s)" % (profile, ", ".join(sorted(profiles.PROFILES))))
    info = read_boot_out(drive)
    if not force and info["version"] is not None and info["version"][:2] < MIN_CIRCUITPYTHON:
        raise DeployError(
            "%s runs CircuitPython %s; the firmware needs %d.%d or newer (keypad, "
            "supervisor.ticks_ms)" % (drive, ".".join(map(str, info["version"])), *MIN_CIRCUITPYTHON)
        )
    if (
        not force
        and profile is not None
        and info["chip"] in CHIP_PROFILES
        and profile not in CHIP_PROFILES[info["chip"]]
    ):
        raise DeployError(
            "profile %r is not wired for this board (%s): use --profile %s"
            % (profile, info["board"], " or ".join(CHIP_PROFILES[info["chip"]]))
        )
    files = circuitpy_files(root)
    cal_data = calib_bytes(calib) if calib is not None else None  # refuse before touching the drive
    wanted = {d for d, _ in files}
    for pkg in (SHARED_PACKAGE, FW_PACKAGE):
        d = drive / "lib" / pkg
        if d.is_dir():
            for p in sorted(d.iterdir()):
                if p.is_file() and "lib/%s/%s" % (pkg, p.name) not in wanted:
                    p.unlink()
                    log("removed %s" % p.relative_to(drive))
    written = []

    def put(dest, data, what):
        target = drive / dest
        if target.is_file() and target.read_bytes() == data:
            return
        _write_file(target, data)
        written.append(dest)
        log(what)

    lib, entry = files[:-2], files[-2:]
    for dest, src in lib:
        put(dest, src.read_bytes(), "copied %s" % dest)
    if profile is not None:
        put(PROFILE_NAME, (profile + "\n").encode(), "profile %s" % profile)
    if cal_data is not None:
        put(CALIB_NAME, cal_data, "calibration %s" % CALIB_NAME)
    for dest, src in entry:  # boot.py, then code.py: last, see circuitpy_files()
        put(dest, src.read_bytes(), "copied %s" % dest)
    _sync()
    return written


def calib_bytes(calib):
    """Validated calibration as the bytes stored on a board (canonical text plus newline).

    ``calib``: a dict, JSON text or bytes. Raises DeployError with validate()'s reason when it is invalid.
    """
    from softhand_shared import calib as calmod

    if isinstance(calib, (bytes, bytearray)):
        calib = calib.decode()
    if isinstance(calib, str):
        try:
            calib = json.loads(calib)
        except ValueError as e:
            raise DeployError("calibration is not JSON: %s" % e)
    reason = calmod.validate(calib)
    if reason:
        raise DeployError("invalid calibration: %s" % reason)
    return calmod.dumps(calib).encode()


def flash_calibration_circuitpy(drive, calib, force=False, log=None):
    """Write a validated calibration to ``calib.json`` on a CIRCUITPY drive and read it back.

    On its next start the board takes this file over into its own store (``microcontroller.nvm``), because
    its checksum differs from the one the board took over last (see ``calstore_nvm.CalStore``).
    Returns ``["calib.json"]``. Raises DeployError if the drive is not CIRCUITPY (unless ``force``), the
    calibration is invalid, or the read-back differs.
    """
    drive = Path(drive)
    log = log or (lambda msg: None)
    if not force and not is_circuitpy_drive(drive):
        raise DeployError("%s has no boot_out.txt: not a CIRCUITPY drive" % drive)
    data = calib_bytes(calib)
    target = drive / CALIB_NAME
    _write_file(target, data)
    _sync()
    if target.read_bytes() != data:
        raise DeployError("read-back of %s differs from what was written" % target)
    log("calibration written to %s (%d bytes)" % (target, len(data)))
    return [CALIB_NAME]


# ----------------------------------------------------------------------------------------------------
# the softhand CLI: ``softhand deploy --circuitpy PATH``, ``softhand calibrate flash --circuitpy PATH``


CIRCUITPY_HELP = (
    "mounted CIRCUITPY drive (a folder) of a CircuitPython board: copy the files there "
    "instead of using mpremote on --port"
)


def cli_deploy(args):
    """``softhand deploy --circuitpy PATH [--profile NAME] [--json]``: exit code 0; 2 for options that
    only mean something over mpremote (--mpy, --reset hard); a DeployError propagates to the CLI's
    handler, which prints it and exits 3 like a failed deploy over mpremote (README "Exit codes")."""
    if getattr(args, "mpy", False):
        print(
            "softhand deploy: --mpy does not apply to CircuitPython (its .mpy format is not "
            "MicroPython's); the .py sources are copied",
            file=sys.stderr,
        )
        return 2
    if getattr(args, "reset", "soft") == "hard":
        print(
            "softhand deploy: --reset hard does not apply to --circuitpy: CircuitPython reloads "
            "code.py by itself after the copy",
            file=sys.stderr,
        )
        return 2
    done = deploy_circuitpy(
        args.circuitpy,
        profile=getattr(args, "profile", None),
        force=getattr(args, "force", False),
        log=lambda m: print("deploy: " + m, file=sys.stderr, flush=True),
    )
    summary = {
        "drive": str(args.circuitpy),
        "written": done,
        "firmware": fw_version(),
        "profile": getattr(args, "profile", None),
    }
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=1))
    else:
        print(
            "deployed firmware %s to %s: %d file(s) written; CircuitPython reloads code.py by itself"
            % (summary["firmware"], args.circuitpy, len(done)),
            file=sys.stderr,
        )
    return 0


def cli_flash(args, calib_obj):
    """``softhand calibrate flash --circuitpy PATH CALIB``: write ``calib.json`` on the drive.

    The board takes the file over at its next start (CircuitPython reloads code.py after the write).
    Exit code 0, or 1 on DeployError.
    """
    try:
        flash_calibration_circuitpy(args.circuitpy, calib_obj, log=lambda m: print("calibrate: " + m, file=sys.stderr))
    except DeployError as e:
        print("softhand calibrate: error: %s" % e, file=sys.stderr)
        return 1
    if getattr(args, "json", False):
        print(json.dumps({"checksum": calib_obj.get("checksum"), "drive": str(args.circuitpy)}))
    else:
        print("flashed calibration %s to %s/calib.json" % (calib_obj.get("checksum"), args.circuitpy), file=sys.stderr)
    return 0


# ----------------------------------------------------------------------------------------------------
# python -m softhand.circuitpy ...


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m softhand.circuitpy", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    pj = sub.add_parser("package-json", help="write (or --check) package.json from the firmware files")
    pj.add_argument("--check", action="store_true", help="only compare; exit 1 when package.json is stale")
    pj.add_argument("--root", default=str(REPO_ROOT))
    mb = sub.add_parser("mip-build", help="write a compiled (.mpy) mip package into a folder")
    mb.add_argument("out")
    mb.add_argument("--march", help="mpy-cross -march (default: portable bytecode)")
    mb.add_argument("--bytecode", help="mpy-cross -b, for boards older than MicroPython 1.23")
    dp = sub.add_parser("deploy", help="copy the firmware onto a mounted CIRCUITPY drive")
    dp.add_argument("drive")
    dp.add_argument("--profile")
    dp.add_argument("--calib", help="calibration JSON file to flash as well")
    dp.add_argument("--force", action="store_true", help="copy even without boot_out.txt")
    args = p.parse_args(argv)
    try:
        if args.cmd == "package-json":
            if args.check:
                reason = check_package_json(args.root)
                if reason:
                    print(reason, file=sys.stderr)
                    return 1
                print("package.json up to date (version %s)" % fw_version(args.root), file=sys.stderr)
                return 0
            Path(args.root, "package.json").write_text(package_json_text(args.root))
            print("wrote package.json (version %s)" % fw_version(args.root), file=sys.stderr)
            return 0
        if args.cmd == "mip-build":
            m = build_mip_package(args.out, march=args.march, bytecode=args.bytecode)
            print(
                "wrote %s/package.json: %d files, version %s; install with: mpremote mip install "
                "--target / %s/package.json" % (args.out, len(m["urls"]), m["version"], args.out),
                file=sys.stderr,
            )
            return 0
        calib = Path(args.calib).read_text() if args.calib else None
        done = deploy_circuitpy(
            args.drive, profile=args.profile, calib=calib, force=args.force, log=lambda m: print(m, file=sys.stderr)
        )
        print("%d file(s) written to %s" % (len(done), args.drive), file=sys.stderr)
        return 0
    except DeployError as e:
        print("error: %s" % e, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
