# SPDX-License-Identifier: MIT
"""Telemetry throughput (tools/bench.py section 4): the virtual board in REAL time on its pseudo-terminal,
read by the host's own link (softhand.link.Board.records, what `softhand monitor` records with).

The hand HOLDS an object throughout (a rigid can, ``grasp`` at the given targets, measured only once every
finger reports HOLDING): every field of every record is then live, so the records are the longest the
firmware sends. For each requested rate: ``tele <hz>``, settle 0.5 s, drop what was queued, zero the link's
counters, read ``status`` (the firmware's own ``tele_dropped``: records it could not write because the USB
buffer was full; they never get a seq, so the host sees no gap), then read records for ``seconds`` and
``status`` again. A record is lost when its seq skips (link stats "gaps"), fails its CRC, does not decode,
or the firmware dropped it (tele_dropped went up); resets would show as "resets". The delivered rate is records / wall seconds and, from
the board's own clock, records / (last t_ms - first t_ms). The firmware emits at most one record per
control step (softhand_fw.controller: the 200 Hz step is decimated to tele_hz), so a request above
1e6 / CONTROL_PERIOD_US Hz is delivered at the step rate: the table shows requested and delivered.
"""

import shutil
import time
from pathlib import Path

from softhand import link
from softhand_sim.vboard import VirtualBoard


def telemetry_rates(
    flash_tpl,
    workdir,
    rates=(100, 200, 500, 1000),
    seconds=60.0,
    heapsize=None,
    calibration=None,
    plant_seed=1,
    seed=1,
    targets_mN=(2000, 2000, 4000),
    hold_timeout_s=30.0,
):
    """calibration: this hand's calibration dict (written as /calib.json); without one the board cannot grasp."""
    from softhand_shared import calib as calibmod

    wd = Path(workdir)
    if wd.exists():
        shutil.rmtree(wd)
    flash = wd / "flash"
    shutil.copytree(flash_tpl, flash)
    if calibration is not None:
        (flash / "calib.json").write_text(calibmod.dumps(calibration))
    rows = []
    vb = VirtualBoard(
        flash,
        profile="pico",
        object="rigid",
        plant_seed=plant_seed,
        seed=seed,
        heapsize=heapsize,
        log=open(wd / "vboard.log", "w"),
    )
    dev = vb.start()
    hold = {}
    try:
        with link.Board.open(dev) as b:
            b.ensure_running(timeout=30)
            b.telemetry(100)
            b.command("grasp %d %d %d" % tuple(targets_mN))
            t0 = time.monotonic()
            for rec in b.records(timeout=5.0, duration=hold_timeout_s):
                if all(f["status"] == 3 for f in rec["fingers"]):
                    hold = {
                        "holding_after_s": round(time.monotonic() - t0, 2),
                        "fc_mN": [f["fc_mN"] for f in rec["fingers"]],
                    }
                    break
            if not hold:
                raise RuntimeError("the hand did not reach HOLDING within %g s (no calibration?)" % hold_timeout_s)
            for hz in rates:
                b.telemetry(hz)
                time.sleep(0.5)
                b.drain()
                b.reset_stats()
                st0 = b.status()
                b.drain()
                b.reset_stats()
                n = 0
                length = 0
                first = last = None
                t0 = time.monotonic()
                for rec in b.records(timeout=5.0, duration=seconds):
                    n += 1
                    length = max(length, _line_len(rec))
                    if first is None:
                        first = rec["t_ms"]
                    last = rec["t_ms"]
                wall = time.monotonic() - t0
                st = dict(b.stats)
                try:
                    status = b.status()
                except link.LinkError:
                    status = {}
                span_s = ((last - first) / 1000.0) if (first is not None and last > first) else float("nan")
                dropped = (status.get("tele_dropped", 0) or 0) - (st0.get("tele_dropped", 0) or 0)
                lost = st.get("gaps", 0) + st.get("crc_errors", 0) + st.get("bad_lines", 0) + dropped
                rows.append(
                    {
                        "requested_hz": hz,
                        "records": n,
                        "wall_s": wall,
                        "delivered_hz": n / wall,
                        "board_hz": (n - 1) / span_s if n > 1 else 0.0,
                        "gaps": st.get("gaps", 0),
                        "crc_errors": st.get("crc_errors", 0),
                        "bad_lines": st.get("bad_lines", 0),
                        "resets": st.get("resets", 0),
                        "lost": lost,
                        "fw_tele_dropped": dropped,
                        "overruns": status.get("overruns"),
                        "longest_record_bytes": length,
                        "all_holding": all(f.get("status") == "HOLDING" for f in status.get("fingers", [{}])),
                    }
                )
            b.telemetry(0)
            b.command("release")
    finally:
        vb.stop()
    return {"rows": rows, "boots": vb.boots, "crashes": vb.crashes, "hold": hold, "targets_mN": list(targets_mN)}


def _line_len(rec):
    """Bytes of the record's wire line, re-encoded with the shared encoder (the link keeps decoded dicts)."""
    from softhand_shared import protocol, teledecode

    enc = protocol.TelemetryEncoder()
    return enc.encode(teledecode.telemetry_values(rec))
