# SPDX-License-Identifier: MIT
"""The Python API for scripts and notebooks: ``softhand.Hand``.

::

    import softhand

    with softhand.Hand("/dev/ttyACM0") as hand:        # or softhand.Hand.sim(object="rigid")
        print(hand.status()["state"])                  # the `softhand status --json` object
        outcome = hand.grasp("plastic_cup", wait=True) # "holding" | "no_object" | "lost" | "fault" | "timeout"
        for rec in hand.records(duration=1.0):         # decoded telemetry, 100 Hz
            print(rec["seq"], [f["fc_mN"] for f in rec["fingers"]])
        hand.record("run.mcap", duration=2.0)          # or run.csv: every record, no loss
        hand.release(wait=True)

Units are the CLI's: forces in newtons (``forces_n``), ``set`` values in the firmware's integer units
(``softhand set --list``). Records are the wire protocol's dicts (softhand_shared.teledecode.decode_telemetry):
``seq``, ``t_ms``, ``hand_state``, ``fault_code``, ... and ``fingers`` (3 dicts: ``angle_cdeg``, ``fc_mN``,
``target_mN``, ``duty_u16`` ...). Errors are softhand.link's: BoardError (the board refused: wrong state,
out of range), ProtocolMismatch, BoardTimeout / NotRunning, PortError, LineNoise; ValueError for bad
arguments (nothing sent).

``Hand.sim()`` starts a simulated hand on a virtual board (the real firmware on the MicroPython VM, on a
pseudo-terminal) with the firmware and a calibration on its flash, and stops it at ``close()``.
"""

import math
import shutil
import tempfile
import time
from pathlib import Path

from softhand import link

GRASP_OUTCOMES = ("holding", "no_object", "lost", "fault", "timeout")


def _forces_mN(forces_n):
    if len(forces_n) != 3:
        raise ValueError("give three target forces in newtons, one per finger")
    out = []
    for f in forces_n:
        f = float(f)
        if not math.isfinite(f) or f < 0 or f > 100:
            raise ValueError("forces must be 0..100 N, got %r" % f)
        out.append(int(round(f * 1000)))
    return out


class Hand:
    """A softhand on a serial port (real or virtual). Opens the port and checks the firmware (``hello``).

    ``port``: device path or pyserial URL (default ``$SOFTHAND_PORT``). ``soft_reset``: if the board sits
    at the MicroPython REPL, soft-reset it so main.py runs. ``timeout``: seconds per reply.
    """

    def __init__(self, port=None, timeout=5.0, soft_reset=False, _owned=None):
        port = link.default_port(port)
        if not port:
            raise ValueError("no serial port: give Hand(port) or set SOFTHAND_PORT")
        self.timeout = timeout
        self._owned = _owned  # (VirtualBoard, temp dir) that close() stops and removes
        self.board = link.Board.open(port)
        try:
            self.info = (
                self.board.ensure_running(timeout=timeout + 10) if soft_reset else self.board.hello(timeout=timeout)
            )
        except BaseException:
            self.close()
            raise
        self.port = port

    # -- a simulated hand --------------------------------------------------------------------------
    @classmethod
    def sim(
        cls,
        object="rigid",
        calibration="nominal",
        plant_seed=0,
        seed=0,
        speed=1.0,
        profile="pico",
        heapsize=None,
        flash_dir=None,
        timeout=30.0,
    ):
        """Start a virtual board and return a Hand on it (stopped by :meth:`close`).

        ``object``: what is in the hand's reach (none, rigid, soft, plastic_cup, paper_cup, egg).
        ``calibration``: "nominal" (nominal sensor values and the shared example's internal-force models:
        grasps run, forces are approximate), None (uncalibrated: closed-loop grasps are refused, as on a
        new board) or a calibration dict (e.g. from ``softhand calibrate fit``). ``flash_dir``: keep the
        board's flash there (default: a temporary folder, removed at close).
        """
        from softhand import deploy
        from softhand_sim import vmproc
        from softhand_sim.vboard import VirtualBoard
        from softhand_shared import calib as calibmod

        tmp = Path(tempfile.mkdtemp(prefix="softhand-sim-"))
        flash = Path(flash_dir) if flash_dir else tmp / "flash"
        vb = None
        try:
            flash.mkdir(parents=True, exist_ok=True)
            _install_firmware(flash, tmp / "mpy", deploy, vmproc)
            if calibration == "nominal":
                from softhand import calibrate

                calibration = calibrate.nominal_calibration("virtual " + profile)
            if calibration is not None:
                (flash / "calib.json").write_text(calibmod.dumps(calibration))
            vb = VirtualBoard(
                flash,
                profile=profile,
                object=object,
                plant_seed=plant_seed,
                seed=seed,
                speed=speed,
                heapsize=heapsize,
                log=lambda msg: None,
            )
            dev = vb.start()
            b = link.Board.open(dev)
            try:
                b.ensure_running(timeout=timeout)
            finally:
                b.close()
            return cls(dev, timeout=5.0, _owned=(vb, tmp))
        except BaseException:
            if vb is not None:
                vb.stop()
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    @property
    def virtual_board(self):
        """The softhand_sim.vboard.VirtualBoard of a :meth:`sim` hand (else None)."""
        return self._owned[0] if self._owned else None

    def close(self):
        """Close the port (and stop the virtual board of a :meth:`sim` hand). Idempotent."""
        b = getattr(self, "board", None)
        if b is not None:
            if b.error is None:
                try:
                    b.telemetry(0, timeout=2.0)
                except (link.LinkError, ValueError):
                    pass
            b.close()
            self.board = None
        if self._owned:
            vb, tmp = self._owned
            self._owned = None
            vb.stop()
            shutil.rmtree(tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _b(self):
        if self.board is None:
            raise link.PortError("this Hand is closed")
        return self.board

    # -- commands ----------------------------------------------------------------------------------
    def command(self, line):
        """Send one raw protocol command (DESIGN.md "Wire protocol"); returns its reply dict."""
        return self._b().command(line, timeout=self.timeout)

    def status(self):
        """State, fault, calibration, versions and per-finger values: the ``softhand status --json`` dict."""
        from softhand.status import gather_status

        return gather_status(self._b(), self.timeout)

    def grasp(self, preset=None, forces_n=None, wait=False, wait_timeout=20.0):
        """Grasp with a ``preset`` name (e.g. "plastic_cup") or target contact ``forces_n`` (3 newtons).

        Returns the board's reply dict, or with ``wait=True`` the outcome: "holding", "no_object",
        "lost", "fault" or "timeout" (after ``wait_timeout`` s). Raises BoardError if refused.
        """
        if (preset is None) == (forces_n is None):
            raise ValueError("give either a preset or forces_n")
        if preset is not None:
            from softhand_shared import protocol

            if preset not in protocol.PRESETS:
                raise ValueError("unknown preset %r (known: %s)" % (preset, ", ".join(sorted(protocol.PRESETS))))
            line = "grasp %s" % preset
        else:
            line = "grasp %d %d %d" % tuple(_forces_mN(forces_n))
        reply = self.command(line)
        if not wait:
            return reply
        from softhand.status import wait_outcome

        return wait_outcome(self._b(), wait_timeout)[0]

    def target(self, forces_n):
        """New target contact forces (3 newtons) while grasping."""
        return self.command("target %d %d %d" % tuple(_forces_mN(forces_n)))

    def release(self, wait=False, wait_timeout=10.0):
        """Release (vent every finger); with ``wait``, until the hand is IDLE (TimeoutError after wait_timeout s)."""
        reply = self.command("release")
        if wait:
            from softhand.status import state_name

            t0 = time.monotonic()
            while state_name(self.command("status").get("state")) != "IDLE":
                if time.monotonic() - t0 > wait_timeout:
                    raise link.BoardTimeout("the hand is not IDLE %.0f s after release" % wait_timeout)
                time.sleep(0.1)
        return reply

    def clear(self):
        """Clear a latched fault."""
        return self.command("clear")

    def set(self, key, value):
        """Set parameter ``key`` to the integer ``value`` (firmware units, see :meth:`params`); returns
        the reply dict. Raises BoardError for an unknown key or a value out of range."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError("value must be an integer in the key's unit, got %r" % (value,))
        return self.command("set %s %d" % (key, value))

    def get(self, key):
        return self.command("get %s" % key)

    def params(self):
        """Every parameter with its value and range."""
        return self.command("params")

    # -- telemetry ---------------------------------------------------------------------------------
    def records(self, duration=None, rate_hz=100, timeout=3.0, count=None):
        """Iterate over decoded telemetry records at ``rate_hz`` for ``duration`` s (None: until the caller
        stops iterating) or ``count`` records. Telemetry is switched off when the iteration ends.
        Gaps/CRC errors are counted in :attr:`stats`."""
        b = self._b()
        b.drain()
        b.reset_stats()
        b.telemetry(rate_hz, timeout=self.timeout)
        n = 0
        try:
            for rec in b.records(timeout=timeout, duration=duration):
                yield rec
                n += 1
                if count is not None and n >= count:
                    return
        finally:
            if b.error is None:
                try:
                    b.telemetry(0, timeout=2.0)
                except (link.LinkError, ValueError):
                    pass

    @property
    def stats(self):
        """records, gaps, crc_errors, bad_lines, resets of the current stream (softhand.link.Board.stats)."""
        return dict(self._b().stats)

    def record(self, path, duration, rate_hz=100):
        """Record every telemetry record for ``duration`` s to ``path`` (.mcap: MCAP with ROS 2 messages,
        else CSV), with the CLI's no-loss rules. Returns {"reason", "records", "gaps", ..., "rows_in_file"}."""
        from softhand.monitor import recording_meta, run_monitor
        from softhand.recording import open_recorder

        b = self._b()
        try:
            st = b.command("status", timeout=self.timeout)
        except link.BoardError:
            st = {}
        rec = open_recorder(path, meta=recording_meta(b, st), board=b)
        reason = "error"
        try:
            reason, _ = run_monitor(b, duration, rate_hz, rec)
        finally:
            rec.close(reason=reason, stats=b.stats)
        out = dict(b.stats, reason=reason, file=str(path), rows_in_file=rec.rows_on_disk)
        if rec.failed is not None:
            out["file_error"] = str(rec.failed)
        return out


def _install_firmware(flash, work, deploy, vmproc):
    """The firmware on a virtual board's flash as deploy lays it out (.mpy for the VM's bytecode)."""
    import subprocess

    mpy = int(
        subprocess.run(
            [str(vmproc.micropython_path()), "-c", "import sys; print(sys.implementation._mpy)"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
    )
    board_dir, shared_dir = deploy.firmware_sources()
    work.mkdir(parents=True, exist_ok=True)
    for remote, local in deploy.plan_files(board_dir, shared_dir, deploy.mpy_options(mpy), work).items():
        dest = flash / remote.lstrip("/")
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(local, dest)
