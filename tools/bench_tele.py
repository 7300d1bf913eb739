"""Telemetry throughput (tools/bench.py section 4): the virtual board in REAL time on its pseudo-terminal,
read by the host's own link (softhand.link.Board.records, what `softhand monitor` records with).

For each requested rate: ``tele <hz>``, settle 0.5 s, drop what was queued, zero the link's counters, then
read records for ``seconds``. A record is lost when its seq skips (link stats "gaps"), fails its CRC or
does not decode; resets would show as "resets". The delivered rate is records / wall seconds and, from
the board's own clock, records / (last t_ms - first t_ms). The firmware emits at most one record per
control step (softhand_fw.controller: the 200 Hz step is decimated to tele_hz), so a request above
1e6 / CONTROL_PERIOD_US Hz is delivered at the step rate: the table shows requested and delivered.
"""
import shutil
import time
from pathlib import Path

from softhand import link
from softhand.sim.vboard import VirtualBoard


def telemetry_rates(flash_tpl, workdir, rates=(100, 200, 500, 1000), seconds=60.0, heapsize=None):
    wd = Path(workdir)
    if wd.exists():
        shutil.rmtree(wd)
    flash = wd / "flash"
    shutil.copytree(flash_tpl, flash)
    rows = []
    vb = VirtualBoard(flash, profile="pico", object="none", plant_seed=1, seed=1, heapsize=heapsize,
                      log=open(wd / "vboard.log", "w"))
    dev = vb.start()
    try:
        with link.Board.open(dev) as b:
            b.ensure_running(timeout=30)
            for hz in rates:
                b.telemetry(hz)
                time.sleep(0.5)
                b.drain()
                b.reset_stats()
                n = 0
                first = last = None
                t0 = time.monotonic()
                for rec in b.records(timeout=5.0, duration=seconds):
                    n += 1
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
                lost = st.get("gaps", 0) + st.get("crc_errors", 0) + st.get("bad_lines", 0)
                rows.append({"requested_hz": hz, "records": n, "wall_s": wall, "delivered_hz": n / wall,
                             "board_hz": (n - 1) / span_s if n > 1 else 0.0, "gaps": st.get("gaps", 0),
                             "crc_errors": st.get("crc_errors", 0), "bad_lines": st.get("bad_lines", 0),
                             "resets": st.get("resets", 0), "lost": lost,
                             "fw_tele_dropped": status.get("tele_dropped"), "overruns": status.get("overruns")})
            b.telemetry(0)
    finally:
        vb.stop()
    return {"rows": rows, "boots": vb.boots, "crashes": vb.crashes}
