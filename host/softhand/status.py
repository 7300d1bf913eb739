# SPDX-License-Identifier: MIT
"""A board's state as the host shows it: names of the wire codes, ``status`` normalised, grasp outcomes.

``gather_status(board)`` is the ``softhand status --json`` object (format_status: its text);
``grasp_outcome(status reply)`` / ``wait_outcome(board, timeout)`` decide whether a grasp holds. Used by the
CLI (softhand.commands), the Python API (softhand.api) and the recorder (softhand.monitor).
"""

import time

from softhand import hints, link
from softhand_shared import protocol

# DESIGN.md "Wire protocol" names; protocol.py's tables are used when it has them
_STATE_NAMES = ("IDLE", "APPROACH", "FORCE", "RELEASE", "FAULT", "SWEEP", "MANUAL")
_STATUS_NAMES = ("IDLE", "MOVING", "CONTACT", "HOLDING", "NO_OBJECT", "LOST", "FAULT")
_FAULT_NAMES = (
    "none",
    "MAX_DUTY",
    "INFLATION_TIME",
    "FORCE_CEILING",
    "PRESSURE",
    "ADC_RAIL",
    "CALIB",
    "WATCHDOG",
    "LEAK",
    "STUCK_VALVE",
    "SENSOR_STUCK",
    "NOISE",
    "OVERRUN",
)


def _names(attr, fallback):
    t = getattr(protocol, attr, None)
    if isinstance(t, dict):
        return {int(k): v for k, v in t.items()}
    if isinstance(t, (list, tuple)):
        return dict(enumerate(t))
    return dict(enumerate(fallback))


STATE_NAMES = _names("STATE_NAMES", _STATE_NAMES)
STATUS_NAMES = _names("STATUS_NAMES", _STATUS_NAMES)
FAULT_NAMES = _names("FAULT_NAMES", _FAULT_NAMES)


def state_name(v):
    return STATE_NAMES.get(v, str(v)) if isinstance(v, int) else str(v)


def status_name(v):
    return STATUS_NAMES.get(v, str(v)) if isinstance(v, int) else str(v)


def fault_name(v):
    return FAULT_NAMES.get(v, str(v)) if isinstance(v, int) else str(v)


def _calib_info(hello, st):
    """Normalise the calibration validity the board reports into {"valid", "reason", "checksum"}."""
    c = st.get("calib", hello.get("calib"))
    if isinstance(c, dict):
        valid = c.get("valid", c.get("ok"))
        return {
            "valid": bool(valid),
            "reason": c.get("reason") or c.get("why"),
            "checksum": c.get("checksum") or c.get("crc"),
        }
    if isinstance(c, bool):
        out = {
            "valid": c,
            "reason": st.get("calib_reason", hello.get("calib_reason")) or None,
            "checksum": st.get("calib_checksum", hello.get("calib_checksum")),
        }
        src = st.get("calib_source", hello.get("calib_source"))
        if src:
            out["source"] = src
        return out
    if isinstance(c, str):
        ok = c in ("ok", "valid")
        return {
            "valid": ok,
            "reason": None if ok else c,
            "checksum": st.get("calib_checksum", hello.get("calib_checksum")),
        }
    return {"valid": None, "reason": "the board did not say", "checksum": None}


def _fault_info(st):
    f = st.get("fault")
    if f in (None, 0, "", False) or (isinstance(f, str) and f.upper() == "NONE"):
        return None
    if isinstance(f, dict):
        code = f.get("code")
        return {
            "code": code,
            "name": f.get("name") or fault_name(code),
            "finger": f.get("finger"),
            "message": f.get("message") or f.get("msg"),
        }
    if isinstance(f, int):
        return {
            "code": f,
            "name": fault_name(f),
            "finger": st.get("fault_finger") or None,
            "channel": st.get("fault_channel"),
            "message": None,
        }
    code = [k for k, v in FAULT_NAMES.items() if v == f]
    return {
        "code": code[0] if code else None,
        "name": str(f),
        "finger": st.get("fault_finger") or None,
        "channel": st.get("fault_channel"),
        "message": None,
    }


def calibration_info(b, hello, st, timeout=5.0):
    """{"valid", "reason", "checksum"[, "source"]} of the calibration in force: hello/status say whether
    it is valid, ``calib show`` gives the checksum."""
    cal = _calib_info(hello, st)
    if cal["valid"] and not cal["checksum"]:
        try:
            shown = b.command("calib show", timeout=timeout)
            obj = shown.get("calibration")
            if isinstance(obj, dict):
                cal["checksum"] = obj.get("checksum")
                cal["source"] = shown.get("source") or cal.get("source")
        except link.BoardError:
            pass
    return cal


def gather_status(b, timeout=5.0):
    """One normalised status dict from ``hello`` + ``status`` (the ``status --json`` object)."""
    hello = b.info or b.hello(timeout=timeout)
    st = b.command("status", timeout=timeout)
    cal = calibration_info(b, hello, st, timeout)
    fingers = []
    raw_f = st.get("fingers") or []
    for i in range(3):
        fd = raw_f[i] if i < len(raw_f) and isinstance(raw_f[i], dict) else {}
        duty = fd.get("duty_u16")
        fc = fd.get("fc_mN", fd.get("contact_mN"))
        stat = fd.get("status")
        fingers.append(
            {
                "finger": i + 1,
                "state": state_name(fd.get("state")) if fd.get("state") is not None else None,
                "status": status_name(stat) if stat is not None else None,
                "duty_u16": duty,
                "duty_pct": None if duty is None else round(duty * 100.0 / 65535, 1),
                "contact_force_n": None if fc is None else fc / 1000.0,
                "target_n": None if fd.get("target_mN") is None else fd["target_mN"] / 1000.0,
                "angle_deg": None if fd.get("angle_cdeg") is None else fd["angle_cdeg"] / 100.0,
                "stiffness": fd.get("stiffness"),
            }
        )
    hs = st.get("state", st.get("hand_state"))
    return {
        "port": b.port,
        "state": state_name(hs) if hs is not None else None,
        "fault": _fault_info(st),
        "calibration": cal,
        "firmware": hello.get("fw"),
        "protocol": hello.get("proto"),
        "host_protocol": protocol.PROTOCOL_VERSION,
        "board": hello.get("board"),
        "preset": st.get("preset"),
        "targets_mN": st.get("targets"),
        "object": st.get("object") if isinstance(st.get("object"), dict) else None,
        "fingers": fingers,
        "raw": st,
    }


def status_hint_keys(s):
    """The hints keys for a gather_status() dict: a latched fault ("fault"), no valid calibration ("calib")."""
    keys = []
    if s["fault"] is not None and s["fault"]["name"] != "CALIB":
        keys.append("fault")
    if s["calibration"]["valid"] is False:
        keys.append("calib")
    return keys


def format_status(s):
    c = s["calibration"]
    if c["valid"]:
        cal = "valid" + (" (checksum %s)" % c["checksum"] if c.get("checksum") else "")
        if c.get("reason"):  # a fallback copy: /calib.json itself was refused
            cal += "; WARNING %s" % c["reason"]
    elif c["valid"] is None:
        cal = "unknown (%s)" % c["reason"]
    else:
        cal = "NOT valid: %s" % (c["reason"] or "no calibration")
    f = s["fault"]
    fault = (
        "none"
        if f is None
        else hints.fault_text(f["name"], f.get("finger"), f.get("channel"), c.get("reason"))
        + (": " + f["message"] if f.get("message") else "")
    )
    lines = [
        "board %s on %s: firmware %s, protocol %s (host %s)"
        % (s["board"], s["port"], s["firmware"], s["protocol"], s["host_protocol"]),
        "state: %s   fault: %s" % (s["state"], fault),
        "calibration: %s" % cal,
    ]
    o = s.get("object")
    if o:  # the auto grasp's classification (issue 16; DESIGN.md "The auto grasp")
        tg = s.get("targets_mN") or []
        line = "auto grasp: class %s" % o.get("class")
        if o.get("class") not in ("pending", "none"):
            line += ", contact at %.1f deg, slope %s cdeg/N, targets %s N" % (
                (o.get("contact_cdeg") or 0) / 100.0,
                o.get("slope_cdeg_per_N"),
                "/".join("%g" % (t / 1000.0) for t in tg),
            )
        if o.get("bend") == "nominal":
            line += "; bend never captured: cup-sized objects get the gentlest level (softhand calibrate)"
        lines.append(line)
    lines.append("finger  state     object      duty %   contact N   target N")
    for fd in s["fingers"]:
        lines.append(
            "%-7d %-9s %-11s %-8s %-11s %s"
            % (
                fd["finger"],
                fd["state"] or "-",
                fd["status"] or "-",
                "-" if fd["duty_pct"] is None else "%.1f" % fd["duty_pct"],
                "-" if fd["contact_force_n"] is None else "%.3f" % fd["contact_force_n"],
                "-" if fd["target_n"] is None else "%.3f" % fd["target_n"],
            )
        )
    return "\n".join(lines)


def _finger_statuses(st):
    out = []
    for fd in st.get("fingers") or []:
        v = fd.get("status") if isinstance(fd, dict) else None
        out.append(status_name(v) if v is not None else None)
    return out


def grasp_outcome(st):
    """ "holding" | "no_object" | "lost" | "fault" | None (still going) from a ``status`` reply.

    Fingers with a 0 target take no part (the firmware leaves them vented). Holding = every finger
    used is HOLDING; one used finger that closed fully without contact (NO_OBJECT) or lost it fails the grasp.
    """
    hs = state_name(st.get("state", st.get("hand_state")))
    if _fault_info(st) is not None or hs == "FAULT":
        return "fault"
    used = []
    for fd in st.get("fingers") or []:
        if not isinstance(fd, dict):
            continue
        if fd.get("target_mN", 1) == 0 and status_name(fd.get("status")) == "IDLE":
            continue
        used.append(status_name(fd.get("status")))
    if not used:
        return None
    if "FAULT" in used:
        return "fault"
    if "NO_OBJECT" in used:
        return "no_object"
    if "LOST" in used:
        return "lost"
    if all(x == "HOLDING" for x in used):
        return "holding"
    return None


def wait_outcome(b, timeout, poll_s=0.1):
    """Poll ``status`` until grasp_outcome() decides; return (outcome or "timeout", last status, seconds)."""
    t0 = time.monotonic()
    st = {}
    while time.monotonic() - t0 < timeout:
        st = b.command("status", timeout=5.0)
        out = grasp_outcome(st)
        if out:
            return out, st, time.monotonic() - t0
        time.sleep(poll_s)
    return "timeout", st, time.monotonic() - t0
