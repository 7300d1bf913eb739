# SPDX-License-Identifier: MIT
"""The thesis's system-calibration phase (4.3) on the host, against a board: the library.

The ``softhand calibrate`` command (softhand.calibrate_cli) runs these steps, one subcommand each (exit
codes as softhand.cli: 0 ok, 1 bad input / failed check, 2 usage, 3 board or link error); the demo, the
workflow (softhand.workflow) and the bench call the functions here:

- ``bend``: two-point capture of R0 (finger flat) and R90 (finger at 90 deg) per finger for the angle map of
  thesis eq. 3.3, or the values a multimeter gave (``--r0/--r90``, as the thesis measured them, fig. 3.2);
- ``force``: zero-load and known-weight captures for the FSR's conductance-force line (thesis 5.1.3 used a
  108.2 g battery): F_m = (G_uS - offset_uS) * gain;
- ``record``: the board runs its free-space calibration sweep (thesis 4.3: +2 % duty every 200 ms; this
  firmware ramps to 90 % and back down by 2 % every 200 ms, per cycle, thesis 4.3) while every telemetry sample goes to a CSV;
- ``fit``: per finger BIC over degrees 1-10 with the automatic plausibility check (softhand.fit, thesis 3.3.2
  and 5.3), the contact threshold, quantisation with the board's own fixed-point code; writes calib.json;
- ``predict``: F_i per finger at given angles by the board's evaluator (softhand_shared.fixedpoint);
- ``flash``: validate on the host, upload (``calib begin/data/commit``), compare the board's checksum.

Nothing is written for bad input: outputs are written to a temporary file and renamed only when complete.

Sweep CSV format (``record`` writes it, ``fit`` reads it)::

    # softhand calibration sweep
    # board: <hello board>          # firmware: ...    # protocol: 1
    # calibration: <checksum> | none (<reason>)
    # calibration_json: <canonical JSON of the calibration in force>   (when the board shows it)
    # date: <ISO 8601 UTC>          # fingers: 1,2,3   # cycles: K
    seq,t_ms,finger,angle_deg,force_n,bend_raw,force_raw,duty_u16,press_raw
    ...
    # end rows=... records=... gaps=... crc_errors=...

One row per finger per telemetry record (only while that finger is in state SWEEP). ``fit`` needs only the
columns finger, angle_deg (degrees) and force_n (newtons, the FSR's F_m); with ``--sensors calib.json`` it
recomputes both from bend_raw / force_raw with the shared integer code the board runs (softhand_shared.sensors).
With a t_ms column, samples taken while the finger bends faster than the quasi-static limit (the collapse when
the sweep vents) are left out of the fit (softhand.fit.quasi_static_mask; the summary counts them).
"""

import datetime
import json
import math
import os
import sys
import tempfile
import time
import zlib

import numpy as np

from softhand import fit as fitlib
from softhand_shared import calib as calibmod
from softhand_shared import fixedpoint, sensors

REQUIRED_COLUMNS = ("finger", "angle_deg", "force_n")
SWEEP_COLUMNS = ("seq", "t_ms", "finger", "angle_deg", "force_n", "bend_raw", "force_raw", "duty_u16", "press_raw")
STATE_SWEEP = 5  # DESIGN.md finger states
PRESSURE_PMAX_PA = 689476  # = softhand_fw.sensing._PRESSURE_PMAX_PA (ASDX 0..100 psi): press_raw -> Pa as the board
# Fallback sweep cycle length for the progress bar when neither the board's reply nor the firmware's constants
# say (thesis 4.3 ramp: +2 % every 200 ms up to 90 % and back down = 18 s); only the progress bar uses it.
SWEEP_CYCLE_S = 2 * 45 * 0.2
THESIS_WEIGHT_G = 108.2  # thesis 5.1.3: the battery used as a known load ...
THESIS_WEIGHTS_G = (108.2, 216.4)  # ... once, then two of them
G_N_PER_KG = 9.80665
# `raw` readings averaged per known-load point. The FSR's noise is ~15 % of the load (thesis 5.1.3) and
# correlated over ~20 ms: 20 readings (~0.2 s) left the fitted gain up to 15 % off on the simulated hand,
# worse than the nominal constant's +-6 % part spread; 100 (~1 s per point) keep it within ~5 % (issue 12).
FORCE_SAMPLES = 100
# issue 14: the FSR's history (creep, unloading hysteresis) is identified from a timed hold: the unloaded FSR
# rests FORCE_REST_S (it forgets a bend or an earlier load: the simulator's strip remembers ~3 s), then
# weight 1 for FORCE_STEP_S, weight 2 for FORCE_HOLD_S (creep, logarithmic in the time under load), back to
# weight 1 for FORCE_UNLOAD_S (the hysteresis fades), then removed; `raw` is read throughout.
FORCE_REST_S = 6.0
FORCE_STEP_S = 1.0
FORCE_HOLD_S = 20.0
FORCE_UNLOAD_S = 8.0
# The timed hold's two weights: one and four of the thesis's 108.2 g batteries. The FSR's noise is capped near
# 0.15 N (thesis 5.1.3: the two-battery reading was no noisier), so a heavier weight shows creep and
# hysteresis with a better signal to noise ratio; 4.2 N is also the top of the thesis's force range (5.4).
HISTORY_WEIGHTS_G = (108.2, 432.8)
HEX_CHUNK = 128  # `calib data <hex>`: at most 128 hex characters (64 bytes) per line


class CalibrateError(Exception):
    """Bad input or a failed check: the CLI prints the message and exits 1, writing nothing."""


# ------------------------------------------------------------------------------------------ file helpers


def write_atomic(path, text):
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    d = os.path.dirname(os.path.abspath(path)) or "."
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    try:
        with os.fdopen(fd, "w", encoding="ascii", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load_calibration(path):
    """Read and validate a calibration file; return the dict or raise CalibrateError with the reason."""
    try:
        with open(path, "rb") as f:
            data = f.read(calibmod.MAX_FILE_BYTES + 1)
    except OSError as e:
        raise CalibrateError("cannot read %s: %s" % (path, e.strerror or e))
    obj, reason = calibmod.loads(data)
    if reason:
        raise CalibrateError("%s: invalid calibration: %s" % (path, reason))
    return obj


def _now_iso():
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _text_field(s):
    """A calibration text field: printable ASCII, at most calib.TEXT_MAX characters."""
    s = "".join(ch if " " <= ch <= "~" else "?" for ch in str(s))
    return s[: calibmod.TEXT_MAX]


# ------------------------------------------------------------------------------------------ sweep CSV


class SweepData:
    """A parsed sweep CSV: ``meta`` (header "# key: value" lines), ``columns``, ``rows`` {finger: {col: array}}."""

    def __init__(self, meta, columns, rows, path):
        self.meta, self.columns, self.rows, self.path = meta, columns, rows, path

    @property
    def fingers(self):
        return sorted(self.rows)

    def calibration_in_force(self):
        """The calibration dict recorded in the header if it is valid, else None."""
        text = self.meta.get("calibration_json")
        if not text:
            return None
        obj, reason = calibmod.loads(text)
        return obj


def read_sweep_csv(path):
    """Parse a sweep CSV (module docstring); raise CalibrateError naming the file and line on bad input.

    Accepts any column order and extra columns; needs finger, angle_deg and force_n with finite numbers
    and finger in 1..3. Also reads a `softhand monitor --record` file recorded during a sweep (one wide row
    per record, f1_angle_cdeg, f1_fm_mN, ...): each finger's samples in state SWEEP become its rows.
    """
    try:
        f = open(path, "r", encoding="utf-8", errors="strict", newline="")
    except OSError as e:
        raise CalibrateError("cannot read %s: %s" % (path, e.strerror or e))
    meta, header, table, wide = {}, None, [], None
    try:
        with f:
            for lineno, line in enumerate(f, 1):
                line = line.rstrip("\r\n")
                if not line.strip():
                    continue
                if line.startswith("#"):
                    body = line[1:].strip()
                    if ":" in body and header is None:
                        k, v = body.split(":", 1)
                        meta.setdefault(k.strip(), v.strip())
                    continue
                cells = [c.strip() for c in line.split(",")]
                if header is None:
                    header = cells
                    if len(set(header)) != len(header):
                        raise CalibrateError("%s:%d: duplicate column names in %s" % (path, lineno, line))
                    wide = [k for k in (1, 2, 3) if "f%d_angle_cdeg" % k in header and "f%d_fm_mN" % k in header]
                    missing = [c for c in REQUIRED_COLUMNS if c not in header]
                    if missing and not wide:
                        raise CalibrateError(
                            "%s:%d: missing column(s) %s (need at least %s)"
                            % (path, lineno, ", ".join(missing), ", ".join(REQUIRED_COLUMNS))
                        )
                    if not missing:
                        wide = None
                    continue
                if len(cells) != len(header):
                    raise CalibrateError(
                        "%s:%d: %d values, the header has %d columns" % (path, lineno, len(cells), len(header))
                    )
                try:
                    vals = [float(c) for c in cells]
                except ValueError:
                    bad = next(c for c in cells if not _is_float(c))
                    raise CalibrateError("%s:%d: %r is not a number" % (path, lineno, bad))
                if not all(math.isfinite(v) for v in vals):
                    raise CalibrateError("%s:%d: non-finite value" % (path, lineno))
                if wide is None:
                    fin = vals[header.index("finger")]
                    if fin not in (1.0, 2.0, 3.0):
                        raise CalibrateError(
                            "%s:%d: finger %s is not 1, 2 or 3" % (path, lineno, cells[header.index("finger")])
                        )
                table.append(vals)
    except UnicodeDecodeError:
        raise CalibrateError("%s: not a text (UTF-8) file" % path)
    if header is None:
        raise CalibrateError("%s: no header line (expected columns %s)" % (path, ",".join(SWEEP_COLUMNS)))
    if wide:
        header, table = _long_from_wide(header, table, wide)
    if not table:
        raise CalibrateError("%s: no data rows%s" % (path, " in state SWEEP" if wide else ""))
    arr = np.asarray(table, dtype=float)
    fcol = arr[:, header.index("finger")]
    rows = {}
    for fin in (1, 2, 3):
        sel = arr[fcol == fin]
        if sel.size:
            rows[fin] = {c: sel[:, i] for i, c in enumerate(header)}
    return SweepData(meta, header, rows, path)


def _long_from_wide(header, table, fingers):
    """Monitor recordings (one row per record, per-finger columns f<k>_*) -> sweep rows per finger."""
    ix = {c: i for i, c in enumerate(header)}
    cols = ["finger", "angle_deg", "force_n"] + [c for c in ("seq", "t_ms") if c in ix]
    per = [
        c for c in ("bend_raw", "force_raw", "duty_u16", "press_raw") if all("f%d_%s" % (k, c) in ix for k in fingers)
    ]
    out = []
    for vals in table:
        for k in fingers:
            st = ix.get("f%d_state" % k)
            if st is not None and vals[st] != STATE_SWEEP:
                continue
            row = [float(k), vals[ix["f%d_angle_cdeg" % k]] / 100.0, vals[ix["f%d_fm_mN" % k]] / 1000.0]
            row += [vals[ix[c]] for c in cols[3:]]
            row += [vals[ix["f%d_%s" % (k, c)]] for c in per]
            out.append(row)
    return cols + per, out


def _is_float(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def _same_sensors(a, b):
    """True if calibrations a and b map raw counts to angle and F_m identically (divider, bend, fsr)."""
    if not a or not b:
        return False
    try:
        return a["divider_ohm"] == b["divider_ohm"] and all(
            fa["bend"] == fb["bend"] and fa["fsr"] == fb["fsr"] for fa, fb in zip(a["fingers"], b["fingers"])
        )
    except (KeyError, TypeError):
        return False


def recompute_from_raw(sweep, calib_obj):
    """(angle_deg, force_n) arrays per finger from the raw counts with ``calib_obj``'s bend/fsr sections.

    Uses softhand_shared.sensors.finger_values: the same integer code the board runs.
    """
    for c in ("bend_raw", "force_raw"):
        if c not in sweep.columns:
            raise CalibrateError("%s: --sensors needs the raw columns bend_raw and force_raw" % sweep.path)
    out = {}
    div = int(calib_obj["divider_ohm"])
    for fin, cols in sweep.rows.items():
        fc = calib_obj["fingers"][fin - 1]
        pairs = [sensors.finger_values(int(b), int(fr), fc, div) for b, fr in zip(cols["bend_raw"], cols["force_raw"])]
        arr = np.asarray(pairs, dtype=float).reshape(-1, 2)
        out[fin] = (arr[:, 0] / 100.0, arr[:, 1] / 1000.0)
    return out


# ------------------------------------------------------------------------------------------ fit


def nominal_calibration(board_name="nominal"):
    """A sealed calibration with the sensor values the firmware uses when it has no valid calibration
    (softhand_shared.sensors.NOMINAL_*: 47 kOhm dividers, flex 30/70 kOhm, FSR 12.5 mN/uS), so a sweep
    recorded on an uncalibrated board is fitted against the angle/F_m map that produced it. Its internal
    models and thresholds are the shared example's placeholders until a fit replaces them."""
    obj = json.loads(json.dumps(calibmod.example_calibration()))
    obj.pop("checksum")
    obj["board"] = _text_field(board_name)
    obj["preset"] = "auto"  # the button's default grasp: classify the object, then its class's targets
    obj["divider_ohm"] = sensors.NOMINAL_DIVIDER_OHM
    for fo in obj["fingers"]:
        fo["bend"] = {"r0_ohm": sensors.NOMINAL_R0_OHM, "r90_ohm": sensors.NOMINAL_R90_OHM}
        fo["fsr"] = {"mN_per_uS_q8": sensors.NOMINAL_MN_PER_US_Q8, "offset_uS": sensors.NOMINAL_OFFSET_US}
    return calibmod.seal(obj)


def build_calibration(base, fits, board_name=None, created=None, est_fits=None):
    """A sealed calibration: ``base`` (a valid calibration dict) with the internal model and threshold of
    every finger in ``fits`` ({finger int: FingerFit}) replaced. ``est_fits`` ({finger: (FingerFit of the
    creep/hysteresis-corrected sweep, its angles[, est 2's free-angle table or None])}, issue 14) fills the
    finger's "est" block: that F_i, the per-angle-band thresholds from its residuals, the CUSUM constants and
    the table (fit.free_angle_table). Raises CalibrateError if it fails
    validation."""
    obj = json.loads(json.dumps(base))
    obj.pop("checksum", None)
    for fin, fe in (est_fits or {}).items():
        ff, ang = fe[0], fe[1]
        est = obj["fingers"][fin - 1].setdefault("est", {"creep_q16": 0, "hyst_q12": 0, "hyst_tau_ms": 1000})
        est["internal"] = ff.internal_section()
        edges, th = fitlib.band_thresholds(ff, ang)
        est["band_cdeg"] = edges
        est["band_mN"] = [min(max(t, calibmod.THRESHOLD_MN_MIN), calibmod.THRESHOLD_MN_MAX) for t in th]
        est["cusum_k_mN"], est["cusum_h_mNs"] = fitlib.cusum_constants(ff)
        if len(fe) > 2 and fe[2] is not None:  # the chamber pressure: est 2's free-space angle table
            est["free_step_Pa"], est["free_cdeg"] = fe[2]
        obj["version"] = calibmod.VERSION
    obj["created"] = _text_field(created or _now_iso())
    if board_name:
        obj["board"] = _text_field(board_name)
    for fin, ff in fits.items():
        fo = obj["fingers"][fin - 1]
        fo["internal"] = ff.internal_section()
        fo["threshold_mN"] = min(max(ff.threshold_mN(), calibmod.THRESHOLD_MN_MIN), calibmod.THRESHOLD_MN_MAX)
    sealed = calibmod.seal(obj)
    reason = calibmod.validate(sealed)
    if reason:
        raise CalibrateError("the fitted calibration would be refused: %s" % reason)
    return sealed


def fit_file(csv_path, sensors_calib=None, out_json=None, plot_dir=None, degrees=fitlib.DEGREES):
    """Fit every finger of a sweep CSV; write the calibration (and plots); return a summary dict.

    csv_path: a sweep CSV. sensors_calib: None, a calibration dict or a path: its bend/fsr/divider go into the
    output and angle/F_m are recomputed from the raw counts with them -- unless the board already used exactly
    these while recording (the CSV header's calibration): then its own angle/F_m columns are fitted, which
    went through the board's median + IIR filter like everything the contact detector sees, where a
    recomputation from single raw samples would be unfiltered and set the threshold from noisier residuals;
    without it the CSV's angle_deg/force_n are used and the base is the calibration recorded in the CSV header (else the firmware's nominal sensor
    values, nominal_calibration(); the summary's "base" says which). out_json: where to write calib.json (atomically; nothing on failure).
    plot_dir: write bic.png, fits.png, residuals.png there.

    Summary: {"csv", "output", "checksum", "base", "fingers": {"1": FingerFit.to_dict(), ...}, "plots"}.
    Raises CalibrateError (bad CSV, a finger that cannot be fitted, invalid result).
    """
    sweep = read_sweep_csv(csv_path)
    if isinstance(sensors_calib, (str, os.PathLike)):
        base, base_src = load_calibration(sensors_calib), "sensors file %s" % sensors_calib
    elif isinstance(sensors_calib, dict):
        reason = calibmod.validate(sensors_calib)
        if reason:
            raise CalibrateError("sensors calibration invalid: %s" % reason)
        base, base_src = sensors_calib, "sensors calibration given"
    else:
        base = sweep.calibration_in_force()
        base_src = "calibration recorded in the CSV header"
        if base is None:
            base, base_src = nominal_calibration(), "nominal sensor values (the CSV names no valid calibration)"
    if sensors_calib is not None and not _same_sensors(base, sweep.calibration_in_force()):
        data = recompute_from_raw(sweep, base)
    else:
        data = {fin: (cols["angle_deg"], cols["force_n"]) for fin, cols in sweep.rows.items()}

    fits, excluded, est_fits, corrected = {}, {}, {}, {}
    for fin in sorted(data):
        a, y = data[fin]
        est = base["fingers"][fin - 1].get("est")
        yc = None
        if est and "t_ms" in sweep.columns:
            # issue 14: the board removes the FSR's creep and hysteresis before subtracting F_i (est 1), so
            # that F_i is fitted on the sweep corrected by the same integer code, in recording order
            yc = fitlib.correct_fm(sweep.rows[fin]["t_ms"], y, est)
        if "t_ms" in sweep.columns:
            # F_i(theta) is quasi-static: drop the samples of a finger collapsing at the vent (fit.quasi_static_mask)
            keep, limit = fitlib.quasi_static_mask(sweep.rows[fin]["t_ms"], a)
            excluded[fin] = {"samples": int((~keep).sum()), "limit_deg_s": round(limit, 1)}
            a, y = a[keep], y[keep]
            data[fin] = (a, y)
            if yc is not None:
                yc = yc[keep]
                tab = None
                if "press_raw" in sweep.rows[fin]:
                    pr = [
                        sensors.pressure_Pa(int(c), PRESSURE_PMAX_PA) if c >= 0 else -(10**6)
                        for c in sweep.rows[fin]["press_raw"]
                    ]
                    tab = fitlib.free_angle_table(np.asarray(pr)[keep], a)
        try:
            fits[fin] = fitlib.fit_internal_force(a, y, degrees=degrees)
        except fitlib.FitError as e:
            raise CalibrateError("%s: finger %d: %s" % (csv_path, fin, e))
        if yc is not None:
            corrected[fin] = (a, yc, tab)
    # the corrected fits after every thesis fit (tools/bench_acc.py captures the thesis fits in finger order)
    for fin, (a, yc, tab) in corrected.items():
        try:
            ff = fitlib.fit_internal_force(a, yc, degrees=degrees)
            est_fits[fin] = (ff, a, tab)
        except fitlib.FitError as e:
            raise CalibrateError("%s: finger %d (corrected for creep/hysteresis): %s" % (csv_path, fin, e))
    sealed = build_calibration(base, fits, board_name=sweep.meta.get("board"), est_fits=est_fits)
    plots = []
    if plot_dir:
        from softhand import plots as plotlib

        plots = plotlib.write_fit_plots(
            {str(k): v for k, v in fits.items()}, {str(k): v for k, v in data.items()}, plot_dir
        )
    if out_json:
        write_atomic(out_json, calibmod.dumps(sealed))
    per = {}
    for k, v in fits.items():
        per[str(k)] = v.to_dict()
        # as written: the schema bounds the threshold to 50..5000 mN (a clamp shows as a difference here)
        per[str(k)]["threshold_mN"] = sealed["fingers"][k - 1]["threshold_mN"]
        if k in excluded:
            per[str(k)]["fast_samples_excluded"] = excluded[k]
    return {
        "csv": str(csv_path),
        "output": str(out_json) if out_json else None,
        "checksum": sealed["checksum"],
        "base": base_src,
        "plots": plots,
        "fingers": per,
        "calibration": sealed,
    }


# ------------------------------------------------------------------------------------------ predict


def parse_angles(text):
    """'10,45.5,90' -> [10.0, 45.5, 90.0] (degrees); CalibrateError on anything else."""
    out = []
    for tok in str(text).split(","):
        tok = tok.strip()
        try:
            v = float(tok)
        except ValueError:
            raise CalibrateError("--angles: %r is not a number (give degrees, e.g. 0,45,90)" % tok)
        if not math.isfinite(v) or not -180.0 <= v <= 360.0:
            raise CalibrateError("--angles: %s outside -180..360 degrees" % tok)
        out.append(v)
    if not out:
        raise CalibrateError("--angles: no angles")
    return out


def predict(calib_obj, angles_deg):
    """F_i in newtons per finger at ``angles_deg`` (degrees): {"1": [...], "2": [...], "3": [...]}.

    Angles are rounded to integer centidegrees as on the board; the value is the board's own fixed-point
    eval_poly_mN (so it matches the firmware to the millinewton), divided by 1000.
    """
    out = {}
    for fo in calib_obj["fingers"]:
        it = fo["internal"]
        vals = []
        for a in angles_deg:
            mN = fixedpoint.eval_poly_mN(
                it["coef_q6"], it["degree"], int(round(a * 100.0)), it["center_cdeg"], it["half_cdeg"]
            )
            vals.append(mN / 1000.0)
        out[str(fo["finger"])] = vals
    return out


# ------------------------------------------------------------------------------------------ flash


def flash_calibration(board, calib_obj, timeout=5.0):
    """Upload a calibration to ``board`` (a softhand.link.Board); return the checksum the board answered.

    Validates on the host first (CalibrateError with the board's own reason text), then
    ``calib begin <nbytes> <crc32hex>``, ``calib data`` in 64-byte hex chunks, ``calib commit`` (the board
    validates again and writes atomically). A checksum different from the file's raises CalibrateError;
    a refusal on the way sends ``calib abort`` and re-raises the BoardError.
    """
    reason = calibmod.validate(calib_obj)
    if reason:
        raise CalibrateError("refusing to flash: %s" % reason)
    data = calibmod.dumps(calib_obj).encode("ascii")
    crc = "%08x" % (zlib.crc32(data) & 0xFFFFFFFF)
    from softhand.link import LinkError

    board.command("calib begin %d %s" % (len(data), crc), timeout=timeout)
    try:
        hexed = data.hex()
        for i in range(0, len(hexed), HEX_CHUNK):
            board.command("calib data " + hexed[i : i + HEX_CHUNK], timeout=timeout)
        reply = board.command("calib commit", timeout=max(timeout, 10.0))
    except LinkError:
        try:
            board.command("calib abort", timeout=timeout)
        except LinkError:
            pass
        raise
    got = reply.get("checksum")
    if got != calib_obj["checksum"]:
        raise CalibrateError("the board answered checksum %r, the file has %s" % (got, calib_obj["checksum"]))
    return got


# ------------------------------------------------------------------------------------------ record


def _calib_in_force(board):
    """(header text, calibration dict or None) from `calib show`; tolerant of the reply's exact shape."""
    from softhand.link import BoardError

    try:
        rep = board.command("calib show")
    except BoardError as e:
        return "none (%s)" % e.message, None
    obj = rep.get("calibration")
    if isinstance(obj, dict) and rep.get("valid", True) and calibmod.validate(obj) is None:
        return obj["checksum"], obj
    why = rep.get("reason") or "board shows no valid calibration"
    return "none (%s; nominal sensor values)" % why, None


def _fmt_num(v):
    return ("%.2f" % v).rstrip("0").rstrip(".") if isinstance(v, float) else str(v)


def record_sweep(board, fingers, cycles, path, progress=None, idle_timeout=5.0, rate_hz=100):
    """Run the board's calibration sweep and write every sample to the sweep CSV at ``path``.

    board: an open softhand.link.Board. fingers: list of 1..3 (or "all"). cycles: 1..100 ramps.
    progress: optional callable(fraction 0..1, rows) called about 10 times a second.
    The file is written as ``path + ".part"`` and renamed when every swept finger has reported
    ``EV {"ev": "sweep_done", "finger": n}``.
    Returns {"path", "rows": {finger: n}, "records", "gaps", "crc_errors", "duration_s"}.
    """
    if fingers == "all":
        fingers = [1, 2, 3]
    fingers = sorted(set(int(f) for f in fingers))
    if not fingers or any(f not in (1, 2, 3) for f in fingers):
        raise CalibrateError("fingers must be 1, 2, 3 or all")
    if not 1 <= int(cycles) <= 100:
        raise CalibrateError("--cycles must be 1..100")
    info = board.info or board.hello()
    calib_text, calib_obj = _calib_in_force(board)
    board.telemetry(rate_hz)
    board.drain()
    board.reset_stats()
    which = "all" if fingers == [1, 2, 3] else str(fingers[0])
    if len(fingers) > 1 and which != "all":
        raise CalibrateError("the board sweeps one finger or all; give --finger N or all")
    header = [
        "# softhand calibration sweep",
        "# board: %s" % info.get("board", "?"),
        "# firmware: %s" % info.get("fw", "?"),
        "# protocol: %s" % info.get("proto", "?"),
        "# calibration: %s" % calib_text,
    ]
    if calib_obj is not None:
        header.append("# calibration_json: %s" % calibmod.canonical(calib_obj))
    header += [
        "# date: %s" % _now_iso(),
        "# fingers: %s" % ",".join(map(str, fingers)),
        "# cycles: %d" % int(cycles),
        ",".join(SWEEP_COLUMNS),
    ]
    part = path + ".part"
    rows = {f: 0 for f in fingers}
    t0 = time.monotonic()
    expected_s = _sweep_seconds(int(cycles))
    try:
        with open(part, "w", encoding="ascii", newline="\n") as out:
            out.write("\n".join(header) + "\n")
            st, done, seen_sweep = _record_rows(
                board, which, int(cycles), fingers, out, rows, progress, idle_timeout, expected_s, t0
            )
    except KeyboardInterrupt:
        # stop the ramp on the board (its valves vent); keep what was recorded in the .part file
        try:
            board.command("vent", timeout=2.0)
        except Exception:
            pass
        sys.stderr.write(
            "\nrecording interrupted: %d rows kept in %s (not a complete sweep)\n" % (sum(rows.values()), part)
        )
        raise
    if not seen_sweep:
        os.unlink(part)
        raise CalibrateError("the board reported the sweep done but sent no sweep samples")
    os.replace(part, path)
    if progress:
        progress(1.0, sum(rows.values()))
    return {
        "path": path,
        "rows": {str(k): v for k, v in rows.items()},
        "records": st["records"],
        "gaps": st["gaps"],
        "crc_errors": st["crc_errors"],
        "duration_s": round(time.monotonic() - t0, 2),
        "done_event": done,
    }


def _sweep_seconds(cycles):
    """Expected sweep duration for the progress bar: from the firmware's constants when importable."""
    try:
        from softhand_fw import config as fwc

        steps = -(-fwc.SWEEP_MAX_U16 // fwc.RAMP_STEP_U16)
        return cycles * ((2 * steps + 1) * fwc.RAMP_PERIOD_MS + fwc.SWEEP_REST_MS) / 1000.0
    except (ImportError, AttributeError):
        return cycles * SWEEP_CYCLE_S


def _record_rows(board, which, cycles, fingers, out, rows, progress, idle_timeout, expected_s, t0):
    """Start the sweep and write rows until the board's sweep-done event; (stats, event, any rows)."""
    rep = board.command("sweep %s %d" % (which, cycles))
    for k in ("duration_ms", "expected_ms"):
        if isinstance(rep.get(k), int) and rep[k] > 0:
            expected_s = rep[k] / 1000.0
    deadline = t0 + 2.0 * expected_s + 30.0  # a board that never says "done" must not hang us
    pending = set(fingers)
    last_p = 0.0
    done = None
    seen_sweep = False
    for kind, item in board.records(timeout=idle_timeout, events=True):
        now = time.monotonic()
        if now > deadline:
            raise CalibrateError("no sweep-done event from the board after %.0f s" % (now - t0))
        if kind == "EV":
            # the firmware reports {"ev": "sweep_done", "finger": n} per finger (DESIGN.md's first draft:
            # {"sweep": "done"} for the whole sweep): done when every swept finger has finished
            if item.get("ev") == "sweep_done" and item.get("finger") in pending:
                pending.discard(item["finger"])
            if item.get("sweep") == "done" or not pending:
                done = item
                break
            if item.get("fault") or item.get("ev") == "fault":
                raise CalibrateError("the board faulted during the sweep: %s" % json.dumps(item))
            continue
        for f in fingers:
            fd = item["fingers"][f - 1]
            if fd["state"] != STATE_SWEEP:
                continue
            seen_sweep = True
            out.write(
                "%d,%d,%d,%s,%.3f,%d,%d,%d,%d\n"
                % (
                    item["seq"],
                    item["t_ms"],
                    f,
                    _fmt_num(fd["angle_cdeg"] / 100.0),
                    fd["fm_mN"] / 1000.0,
                    fd["bend_raw"],
                    fd["force_raw"],
                    fd["duty_u16"],
                    fd["press_raw"],
                )
            )
            rows[f] += 1
        if progress and now - last_p >= 0.1:
            last_p = now
            progress(min(0.99, (now - t0) / expected_s), sum(rows.values()))
    st = dict(board.stats)
    out.write(
        "# end rows=%d records=%d gaps=%d crc_errors=%d reason=sweep done\n"
        % (sum(rows.values()), st["records"], st["gaps"], st["crc_errors"])
    )
    return st, done, seen_sweep


def progress_bar(stream=None, width=30):
    """A progress callback drawing ``[#####.....]  42 %  1234 rows`` on stderr (one line, redrawn)."""
    stream = stream or sys.stderr

    def show(frac, rows):
        n = int(frac * width)
        stream.write("\r[%s%s] %3d %%  %d rows" % ("#" * n, "." * (width - n), int(frac * 100), rows))
        if frac >= 1.0:
            stream.write("\n")
        stream.flush()

    return show


# ------------------------------------------------------------------------------------------ bend / force


def raw_counts(board, finger):
    """(bend_raw, force_raw) averaged counts of one finger from the board's ``raw`` command."""
    rep = board.command("raw")
    fl = rep.get("fingers")
    if isinstance(fl, list) and len(fl) >= finger and isinstance(fl[finger - 1], dict):
        fd = fl[finger - 1]
        return int(fd.get("bend_raw", fd.get("bend"))), int(fd.get("force_raw", fd.get("force")))
    for kb, kf in (("bend_raw", "force_raw"), ("bend", "force")):
        if isinstance(rep.get(kb), list) and isinstance(rep.get(kf), list):
            return int(rep[kb][finger - 1]), int(rep[kf][finger - 1])
    raise CalibrateError("unexpected reply to `raw`: %s" % json.dumps(rep)[:200])


def capture_bend(board, fingers, prepare, divider_ohm, samples=5):
    """Two-point flex capture (thesis eq. 3.3 reference points, fig. 3.2): {finger: (r0_ohm, r90_ohm)}.

    prepare(finger, deg) must put the finger at ``deg`` (0 then 90) and return when it is there (a prompt for
    a person, a jig event in the simulator). Each point averages ``samples`` `raw` replies.
    """
    out = {}
    for f in fingers:
        pts = []
        for deg in (0, 90):
            prepare(f, deg)
            counts = [raw_counts(board, f)[0] for _ in range(samples)]
            pts.append(sensors.resistance_ohm(int(round(sum(counts) / len(counts))), divider_ohm))
        prepare(f, None)
        out[f] = tuple(pts)
    return out


def capture_force(
    board,
    fingers,
    prepare,
    divider_ohm,
    weights_g=THESIS_WEIGHTS_G,
    samples=FORCE_SAMPLES,
    hold_s=0.0,
    rest_s=FORCE_REST_S,
    progress=None,
):
    """Zero-load and known-load FSR captures: {finger: (mN_per_uS_q8, offset_uS, points, est)}.

    prepare(finger, force_n) loads the FSR with ``force_n`` (0 = unloaded; None = done). The line
    F = (G - offset) * gain is fitted by least squares through the zero-load point (thesis 5.1.3 checked the
    FSR with one and two 108.2 g batteries); points = [(force_n, G_uS), ...]. An FSR is noisy (the thesis
    read 108.2 g as 107.65 g mean, 15.97 g std: 15 %), hence the default of FORCE_SAMPLES `raw` readings per point;
    it also remembers recent loads (hysteresis), so let it settle after bending or loading it. est is None.

    ``hold_s`` > 0 (issue 14; two weights, the second the heavier): the timed history instead, every finger
    at once (see FORCE_REST_S): the FSRs rest ``rest_s`` unloaded, then weight 1, weight 2 held ``hold_s``
    seconds, weight 1 again, removed; softhand.fit.fit_fsr_history fits per finger the gain at zero time
    under load, the creep per decade and the unloading hysteresis with its memory; est = the calibration's
    "est" block; a fifth item is fit_fsr_history's summary (gain, creep, hysteresis, tau, samples).
    """
    progress = progress or (lambda msg: None)
    if hold_s and hold_s > 0:
        if len(weights_g) < 2 or not weights_g[1] > weights_g[0]:
            raise CalibrateError("the timed hold needs two weights, the second the heavier")
        out, hist = _capture_history(board, fingers, prepare, divider_ohm, weights_g, samples, hold_s, rest_s)
        for f in fingers:
            h = hist[f]
            progress(
                "finger %d: %.2f mN/uS, creep %.1f %%/decade, hysteresis %.1f %% (tau %.1f s)"
                % (f, out[f][0] / 256.0, 100 * h["creep_per_decade"], 100 * h["hyst"], h["tau_s"])
            )
            out[f] = out[f] + (h,)
        return out
    out = {}
    for f in fingers:
        pts = []
        for w in (0.0,) + tuple(weights_g):
            fn = w * 1e-3 * G_N_PER_KG
            prepare(f, fn)
            counts = [raw_counts(board, f)[1] for _ in range(samples)]
            pts.append((fn, sensors.conductance_nS(int(round(sum(counts) / len(counts))), divider_ohm) / 1000.0))
        prepare(f, None)
        g0 = pts[0][1]
        dg = np.array([p[1] - g0 for p in pts[1:]])
        fm = np.array([p[0] * 1000.0 for p in pts[1:]])
        if np.all(dg <= 0.5):
            raise CalibrateError(
                "finger %d: the FSR's conductance did not rise under load (%.1f -> %s uS)"
                % (f, g0, ", ".join("%.1f" % p[1] for p in pts[1:]))
            )
        gain = float(np.dot(fm, dg) / np.dot(dg, dg))  # mN per uS, least squares through the origin
        out[f] = (int(round(gain * 256)), int(round(g0)), pts, None)
    return out


def _raw_all(board):
    """(force_raw per finger 1..3) of one `raw` reply."""
    rep = board.command("raw")
    fl = rep.get("force")
    if isinstance(fl, list) and len(fl) >= 3:
        return [int(v) for v in fl[:3]]
    return [raw_counts(board, f)[1] for f in (1, 2, 3)]


def _capture_history(board, fingers, prepare, divider_ohm, weights_g, samples, hold_s, rest_s):
    w1 = weights_g[0] * 1e-3 * G_N_PER_KG
    w2 = weights_g[1] * 1e-3 * G_N_PER_KG
    for f in fingers:
        prepare(f, 0.0)
    time.sleep(rest_s)
    acc = [[], [], []]
    for _ in range(samples):
        c = _raw_all(board)
        for i in range(3):
            acc[i].append(c[i])
    g0 = {f: sensors.conductance_nS(int(round(sum(acc[f - 1]) / samples)), divider_ohm) / 1000.0 for f in fingers}
    events = {f: [] for f in fingers}  # (host time the load went on, load N)
    rows = []  # (host time, [G_uS x 3])

    def load(w):
        for f in fingers:
            events[f].append((time.monotonic(), w))
            prepare(f, w)

    def sample(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            c = _raw_all(board)
            rows.append((time.monotonic(), [sensors.conductance_nS(v, divider_ohm) / 1000.0 for v in c]))

    load(w1)
    sample(FORCE_STEP_S)
    load(w2)
    sample(hold_s)
    load(w1)
    sample(FORCE_UNLOAD_S)
    for f in fingers:
        prepare(f, None)
    out, hist = {}, {}
    for f in fingers:
        ev = events[f]
        t0 = ev[0][0]
        t = np.array([r[0] - t0 for r in rows])
        g = np.array([r[1][f - 1] for r in rows])
        ld = np.array([[w for (te, w) in ev if te <= r[0]][-1] for r in rows])
        keep = t > 0.0
        try:
            h = fitlib.fit_fsr_history(t[keep], ld[keep], g[keep], g0[f])
        except fitlib.FitError as e:
            raise CalibrateError("finger %d: %s" % (f, e))
        pts = [(0.0, g0[f])] + [(w, float(np.mean(g[keep][ld[keep] == w]))) for w in (w1, w2)]
        out[f] = (int(round(1000.0 / h["uS_per_N"] * 256)), int(round(g0[f])), pts, fitlib.est_section(h))
        hist[f] = dict(h, samples=int(keep.sum()))
    return out, hist


def update_sensors(base, bend=None, fsr=None):
    """Sealed copy of ``base`` with new bend {f: (r0, r90)} and/or fsr {f: (gain_q8, offset_uS, ...)} values."""
    obj = json.loads(json.dumps(base))
    obj.pop("checksum", None)
    obj["created"] = _now_iso()
    for f, (r0, r90) in (bend or {}).items():
        obj["fingers"][f - 1]["bend"] = {"r0_ohm": int(r0), "r90_ohm": int(r90)}
    for f, v in (fsr or {}).items():
        obj["fingers"][f - 1]["fsr"] = {"mN_per_uS_q8": int(v[0]), "offset_uS": int(v[1])}
        if len(v) > 3 and v[3]:
            obj["fingers"][f - 1]["est"] = dict(v[3])  # creep / hysteresis (issue 14)
            obj["version"] = calibmod.VERSION
    sealed = calibmod.seal(obj)
    reason = calibmod.validate(sealed)
    if reason:
        raise CalibrateError("the new sensor values would be refused: %s" % reason)
    return sealed


# ------------------------------------------------------------------------------------------ sim adapter


def world_positioner(world, kind, settle_s=0.5):
    """A ``prepare`` callback for capture_bend / capture_force that uses the simulator's world events.

    world: the simulator's control path (softhand_sim.world_client.send_event). kind "bend": jig the finger
    at the angle ({"do": "jig", ...}; None releases it); kind "force": rest a known force on its FSR
    ({"do": "load", ...}; None removes it). Waits ``settle_s`` after each event so the sensors settle.
    """
    from softhand_sim.world_client import send_event

    def prep(f, v):
        if v is None:
            send_event(
                world,
                {"do": "jig", "finger": f, "release": True}
                if kind == "bend"
                else {"do": "load", "finger": f, "force_n": 0.0},
            )
        elif kind == "bend":
            send_event(world, {"do": "jig", "finger": f, "deg": v})
        else:
            send_event(world, {"do": "load", "finger": f, "force_n": v})
        if v is not None:
            time.sleep(settle_s)

    return prep
