# SPDX-License-Identifier: MIT
"""``softhand calibrate``: the command line of softhand.calibrate (thesis 4.3), one subcommand per step.

``bend``, ``force``, ``record``, ``fit``, ``predict``, ``flash``: what each step does, the sweep CSV format
and the files written are in softhand.calibrate's docstring. Exit codes as softhand.cli: 0 ok, 1 bad input
/ failed check (CalibrateError), 2 usage, 3 board or link error (LinkError).
"""

import json
import os
import sys

from softhand.calibrate import (
    FORCE_HOLD_S,
    FORCE_REST_S,
    FORCE_SAMPLES,
    HISTORY_WEIGHTS_G,
    G_N_PER_KG,
    THESIS_WEIGHTS_G,
    CalibrateError,
    _calib_in_force,
    capture_bend,
    capture_force,
    fit_file,
    flash_calibration,
    load_calibration,
    nominal_calibration,
    parse_angles,
    predict,
    progress_bar,
    record_sweep,
    update_sensors,
    world_positioner,
    write_atomic,
)
from softhand_shared import calib as calibmod
from softhand_shared import fixedpoint


def _fingers_arg(text):
    if text == "all":
        return [1, 2, 3]
    if text in ("1", "2", "3"):
        return [int(text)]
    raise CalibrateError("--finger must be 1, 2, 3 or all, not %r" % text)


def _open_board(args):
    from softhand.link import Board, default_port

    port = default_port(getattr(args, "port", None))
    b = Board.open(port)
    try:
        b.ensure_running()
    except BaseException:
        b.close()
        raise
    return b


def _prepare_fn(args, kind):
    """How the finger gets positioned/loaded: a simulator world event (--world) or a prompt on the terminal."""
    if getattr(args, "world", None):
        return world_positioner(args.world, kind, args.settle)

    def ask(f, v):
        if v is None:
            return
        if kind == "bend":
            msg = ("finger %d: hold it flat (0 deg)" if v == 0 else "finger %d: bend it to 90 deg") % f
        else:
            msg = (
                "finger %d: remove every load from its FSR" % f
                if v == 0
                else "finger %d: rest %.1f g (%.3f N) on its FSR" % (f, v / G_N_PER_KG * 1000, v)
            )
        sys.stderr.write(msg + ", then press Enter ")
        sys.stderr.flush()
        if not sys.stdin.readline():
            raise CalibrateError("no answer on stdin (give the values as options, or use --world in the simulator)")

    return ask


def _base_for(args, board):
    if args.base:
        return load_calibration(args.base)
    if board is not None:
        _, obj = _calib_in_force(board)
        if obj is not None:
            return obj
    return nominal_calibration()


def _emit(args, obj, text):
    if getattr(args, "json", False):
        print(json.dumps(obj, indent=None, sort_keys=True))
    else:
        print(text)


def cmd_bend(args):
    fingers = _fingers_arg(args.finger)
    manual = args.r0 is not None or args.r90 is not None
    if manual and (args.r0 is None or args.r90 is None):
        raise CalibrateError("give both --r0 and --r90 (ohm), or neither to capture them")
    board = None if (manual and not args.flash) else _open_board(args)
    try:
        base = _base_for(args, board)
        if manual:
            vals = {f: (args.r0, args.r90) for f in fingers}
        else:
            vals = capture_bend(board, fingers, _prepare_fn(args, "bend"), base["divider_ohm"], samples=args.samples)
        new = update_sensors(base, bend=vals)
        write_atomic(args.output, calibmod.dumps(new))
        cs = flash_calibration(board, new) if args.flash else None
    finally:
        if board is not None:
            board.close()
    res = {
        "bend": {str(f): {"r0_ohm": int(v[0]), "r90_ohm": int(v[1])} for f, v in vals.items()},
        "output": args.output,
        "checksum": new["checksum"],
        "flashed": cs,
    }
    _emit(
        args,
        res,
        "\n".join("finger %d: R0 %d ohm, R90 %d ohm" % (f, v[0], v[1]) for f, v in vals.items())
        + "\nwrote %s (%s)%s; the angle map changed: record and fit the internal force again"
        % (args.output, new["checksum"], ", flashed" if cs else ""),
    )
    return 0


def cmd_force(args):
    fingers = _fingers_arg(args.finger)
    weights = args.weight_g or list(THESIS_WEIGHTS_G)
    if any(not (0 < w < 5000) for w in weights):
        raise CalibrateError("--weight-g must be 0..5000 g")
    board = _open_board(args)
    try:
        base = _base_for(args, board)
        if args.hold_s and not args.weight_g:
            weights = list(HISTORY_WEIGHTS_G)
        got = capture_force(
            board,
            fingers,
            _prepare_fn(args, "force"),
            base["divider_ohm"],
            weights,
            args.samples,
            hold_s=args.hold_s,
            rest_s=args.rest_s,
        )
        new = update_sensors(base, fsr=got)
        write_atomic(args.output, calibmod.dumps(new))
        cs = flash_calibration(board, new) if args.flash else None
    finally:
        board.close()
    res = {
        "fsr": {
            str(f): {
                "mN_per_uS_q8": v[0],
                "offset_uS": v[1],
                "points": [[round(p[0], 4), round(p[1], 3)] for p in v[2]],
                "est": v[3],
                "history": v[4] if len(v) > 4 else None,
            }
            for f, v in got.items()
        },
        "output": args.output,
        "checksum": new["checksum"],
        "flashed": cs,
    }
    _emit(
        args,
        res,
        "\n".join(
            "finger %d: %.2f mN/uS, offset %d uS%s"
            % (
                f,
                v[0] / 256.0,
                v[1],
                ""
                if not v[3]
                else ", creep %.2f %%/decade, hysteresis %.1f %% (tau %.1f s)"
                % (100 * v[4]["creep_per_decade"], 100 * v[4]["hyst"], v[4]["tau_s"]),
            )
            for f, v in got.items()
        )
        + "\nwrote %s (%s)%s" % (args.output, new["checksum"], ", flashed" if cs else ""),
    )
    return 0


def cmd_record(args):
    fingers = _fingers_arg(args.finger)
    if not 1 <= args.cycles <= 100:
        raise CalibrateError("--cycles must be 1..100")
    if os.path.isdir(args.output):
        raise CalibrateError("-o %s is a folder; give a CSV file name" % args.output)
    board = _open_board(args)
    try:
        prog = None if (args.no_progress or args.json) else progress_bar()
        res = record_sweep(board, fingers, args.cycles, args.output, progress=prog)
    finally:
        board.close()
    res.pop("done_event", None)
    _emit(
        args,
        res,
        "wrote %s: %s rows, %d records, %d gaps, %d CRC errors"
        % (res["path"], sum(res["rows"].values()), res["records"], res["gaps"], res["crc_errors"]),
    )
    return 0


def cmd_fit(args):
    if not 1 <= args.max_degree <= fixedpoint.MAX_DEGREE:
        raise CalibrateError("--max-degree must be 1..%d" % fixedpoint.MAX_DEGREE)
    summary = fit_file(
        args.csv,
        sensors_calib=args.sensors,
        out_json=args.output,
        plot_dir=args.plot,
        degrees=range(1, args.max_degree + 1),
    )
    if args.json:
        s = dict(summary)
        s.pop("calibration")
        print(json.dumps(s, sort_keys=True))
        return 0
    lines = []
    for k, f in summary["fingers"].items():
        lines.append(
            "finger %s: degree %d (lowest BIC %d), R^2 %.4f, residuals %.2f..%.2f N, threshold %.2f N, "
            "fixed-point error %.4f N"
            % (
                k,
                f["degree"],
                f["bic_degree"],
                f["r2"],
                f["residual_min_n"],
                f["residual_max_n"],
                f["threshold_n"],
                f["max_quantization_error_n"],
            )
        )
        lines.append("  BIC: " + " ".join("%d:%.0f" % (d, b) for d, b in zip(f["degrees"], f["bic"])))
        for d, why in f["rejected"].items():
            lines.append("  degree %s rejected: %s" % (d, why))
    lines.append("wrote %s (checksum %s); base: %s" % (summary["output"], summary["checksum"], summary["base"]))
    for p in summary["plots"]:
        lines.append("plot: %s" % p)
    print("\n".join(lines))
    return 0


def cmd_predict(args):
    obj = load_calibration(args.calib)
    angles = parse_angles(args.angles)
    res = predict(obj, angles)
    if args.json:
        print(json.dumps(res, sort_keys=True))
        return 0
    print("angle_deg " + " ".join("%8s" % ("F%s_N" % k) for k in sorted(res)))
    for i, a in enumerate(angles):
        print("%9g " % a + " ".join("%8.3f" % res[k][i] for k in sorted(res)))
    return 0


def cmd_flash(args):
    obj = load_calibration(args.calib)  # host validation first: a bad file never reaches the board
    if getattr(args, "circuitpy", None):  # CircuitPython: write calib.json on the CIRCUITPY drive (issue 8)
        from softhand import circuitpy

        return circuitpy.cli_flash(args, obj)
    board = _open_board(args)
    try:
        cs = flash_calibration(board, obj)
    finally:
        board.close()
    _emit(args, {"checksum": cs, "file": args.calib}, "flashed %s: board checksum %s matches" % (args.calib, cs))
    return 0


def _run(fn):
    def wrapped(args):
        from softhand.link import LinkError

        try:
            return fn(args)
        except CalibrateError as e:
            print("softhand calibrate: error: %s" % e, file=sys.stderr)
            return 1
        except LinkError as e:
            print("softhand calibrate: board error: %s" % e, file=sys.stderr)
            return 3

    return wrapped


def add_parser(subparsers):
    """Register ``calibrate`` and its subcommands on the top-level CLI's subparsers."""
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate the sensors and the internal-force model (thesis 4.3)",
        description="The thesis's system-calibration phase (4.3): capture the flex "
        "sensors (bend) and FSRs (force), record the free-space sweep, fit the "
        "internal-force model (BIC with an automatic plausibility check), check it "
        "(predict) and write it to the board (flash).",
    )
    sub = p.add_subparsers(dest="calibrate_command", metavar="STEP")
    p.set_defaults(func=lambda a: (p.print_help(sys.stderr), 2)[1])

    def board_opts(q):
        q.add_argument("--port", help="serial port of the board (default $SOFTHAND_PORT)")
        q.add_argument("--json", action="store_true", help="print the result as JSON on stdout")

    q = sub.add_parser("bend", help="two-point flex sensor capture: R0 (flat) and R90 (90 deg) per finger")
    board_opts(q)
    q.add_argument("--finger", default="all", help="1, 2, 3 or all (default all)")
    q.add_argument("--r0", type=int, help="measured flat resistance in ohm (multimeter); skips the capture")
    q.add_argument("--r90", type=int, help="measured resistance at 90 deg in ohm (multimeter)")
    q.add_argument("--base", help="calibration file to start from (default: the board's, else nominal values)")
    q.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    q.add_argument("--flash", action="store_true", help="also write it to the board")
    q.add_argument("--samples", type=int, default=5, help="`raw` readings averaged per point (default 5)")
    q.add_argument(
        "--world",
        metavar="PATH",
        help="simulator only: its control path; the jig holds the finger instead of asking you",
    )
    q.add_argument("--settle", type=float, default=0.5, help="seconds to wait after positioning (default 0.5)")
    q.set_defaults(func=_run(cmd_bend))

    q = sub.add_parser("force", help="FSR capture with known weights (thesis: a 108.2 g battery)")
    board_opts(q)
    q.add_argument("--finger", default="all", help="1, 2, 3 or all (default all)")
    q.add_argument(
        "--weight-g",
        type=float,
        action="append",
        help="known mass in grams; repeat for several (default 108.2 and 216.4, thesis 5.1.3)",
    )
    q.add_argument("--base", help="calibration file to start from (default: the board's, else nominal values)")
    q.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    q.add_argument("--flash", action="store_true", help="also write it to the board")
    q.add_argument(
        "--samples", type=int, default=FORCE_SAMPLES, help="`raw` readings averaged per point (default %(default)s)"
    )
    q.add_argument(
        "--world",
        metavar="PATH",
        help="simulator only: its control path; the world rests the loads on the FSR instead of asking you",
    )
    q.add_argument(
        "--settle",
        type=float,
        default=1.0,
        help="seconds to wait after loading: the FSR's hysteresis fades (default 1.0)",
    )
    q.add_argument(
        "--hold-s",
        type=float,
        default=FORCE_HOLD_S,
        help="timed hold of the heavier weight, s (default %(default)s; default weights then 108.2 g "
        "and 432.8 g): identifies creep and unloading hysteresis (calibration version 2); "
        "0 = the thesis's three points only",
    )
    q.add_argument(
        "--rest-s",
        type=float,
        default=FORCE_REST_S,
        help="unloaded rest before the timed hold, s (default %(default)s)",
    )
    q.set_defaults(func=_run(cmd_force))

    q = sub.add_parser("record", help="record the free-space calibration sweep to CSV")
    board_opts(q)
    q.add_argument("--finger", default="all", help="1, 2, 3 or all (default all)")
    q.add_argument("--cycles", type=int, default=2, help="sweep cycles, 18 s each (default 2)")
    q.add_argument("-o", "--output", required=True, help="CSV file to write")
    q.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    q.set_defaults(func=_run(cmd_record))

    q = sub.add_parser("fit", help="fit the internal-force polynomial (BIC, plausibility) and write calib.json")
    q.add_argument("csv", help="sweep CSV from `calibrate record`")
    q.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    q.add_argument("--sensors", help="calibration whose bend/FSR values to use (recomputes from raw counts)")
    q.add_argument("--plot", metavar="DIR", help="write bic.png, fits.png, residuals.png into DIR")
    q.add_argument(
        "--max-degree",
        type=int,
        default=fixedpoint.MAX_DEGREE,
        metavar="N",
        help="compare degrees 1..N only (default %d, thesis fig. 5.7)" % fixedpoint.MAX_DEGREE,
    )
    q.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    q.set_defaults(func=_run(cmd_fit))

    q = sub.add_parser("predict", help="internal force per finger at given angles, by the board's fixed point")
    q.add_argument("calib", help="calibration JSON")
    q.add_argument(
        "--angles",
        required=True,
        help="comma-separated angles in degrees, e.g. 0,45,90,120 (--angles=-5,0,45 if the first is negative)",
    )
    q.add_argument("--json", action="store_true", help='print {"1": [F, ...], "2": [...], "3": [...]} in N')
    q.set_defaults(func=_run(cmd_predict))

    q = sub.add_parser("flash", help="validate, upload and verify a calibration on the board")
    board_opts(q)
    q.add_argument("calib", help="calibration JSON")
    from softhand.circuitpy import CIRCUITPY_HELP

    q.add_argument("--circuitpy", metavar="PATH", help=CIRCUITPY_HELP)
    q.set_defaults(func=_run(cmd_flash))
    return p
