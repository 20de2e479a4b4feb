"""ArduPilot's own DataFlash log (``.BIN``) of a SITL flight beside copterlab's truth
(layer 10; pymavlink's ``DFReader``).

:func:`read_bin` reads the messages a comparison needs: ``XKF1`` (EKF3 core 0: position
``PN``/``PE``/``PD`` m from the EKF origin, attitude in degrees), ``ATT`` (the attitude the
controllers fly, degrees), ``SIM2`` (the physics state as the firmware received it from
the JSON reply: copterlab's own position, NED from the start, m), ``ARM``, ``MODE``,
``CMD`` (the mission as uploaded) and ``MSG`` (its messages: "Mission: N ..." as each
mission item starts, the timeline of an AUTO flight). A file that is not a
DataFlash log, or that holds none of those, is an InputError naming it.

The firmware's clock (``TimeUS``) follows the reply's timestamp in lock step;
:func:`clock_offset` measures what is left between the two by matching ``SIM2``'s
position to copterlab's logged one. :func:`ekf_vs_truth` then puts the EKF's position
and the attitude beside the truth at the firmware's sample times: the error columns and
their RMS and maximum.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from copterlab.errors import InputError

WANTED = ("XKF1", "ATT", "SIM2", "CMD", "MODE", "ARM", "MSG")
ERROR_COLUMNS = ("time_s", "ekf_pos_n_m", "ekf_pos_e_m", "ekf_pos_d_m", "err_pos_n_m",
                 "err_pos_e_m", "err_pos_d_m", "err_pos_horizontal_m", "att_roll_rad",
                 "att_pitch_rad", "att_yaw_rad", "err_roll_rad", "err_pitch_rad",
                 "err_yaw_rad")


def latest_bin(folder: Path) -> Path | None:
    """The newest ``.BIN`` in an ArduPilot SITL folder's ``logs/`` (LASTLOG.TXT names
    it; else the highest number), or None."""
    logs = Path(folder) / "logs"
    try:
        n = int((logs / "LASTLOG.TXT").read_text().strip())
        p = logs / f"{n:08d}.BIN"
        if p.is_file():
            return p
    except (OSError, ValueError):
        pass
    found = sorted(logs.glob("*.BIN")) if logs.is_dir() else []
    return found[-1] if found else None


def read_bin(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """The wanted messages of the DataFlash log ``path``: type -> field -> array (time
    ``TimeUS`` as ``time_s``; XKF1 of EKF core 0 only; CMD's and MODE's fields as
    numbers). An InputError when it is not a DataFlash log or has no XKF1, ATT or SIM2."""
    p = Path(path)
    try:
        from pymavlink import DFReader
    except ImportError:
        raise InputError(f"{p}: reading a DataFlash log needs pymavlink "
                         "(pip install pymavlink)") from None
    if not p.is_file():
        raise InputError(f"{p}: no such DataFlash log")
    rows: dict[str, list] = {k: [] for k in WANTED}
    try:
        if p.stat().st_size < 3 or p.read_bytes()[:2] != b"\xa3\x95":
            raise ValueError("it does not start with a DataFlash message header (A3 95)")
        r = DFReader.DFReader_binary(str(p), zero_time_base=False)
        while True:
            m = r.recv_match(type=list(WANTED))
            if m is None:
                break
            t = m.get_type()
            if t == "XKF1" and getattr(m, "C", 0) != 0:
                continue
            rows[t].append(m.to_dict())
    except InputError:
        raise
    except Exception as exc:  # DFReader raises whatever its struct reads hit
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{p}: not a readable ArduPilot DataFlash log ({why})") from None
    missing = [k for k in ("XKF1", "ATT", "SIM2") if not rows[k]]
    if missing:
        raise InputError(f"{p}: not a DataFlash log of an ArduPilot SITL flight (no "
                         f"{', '.join(missing)} messages)")
    out: dict[str, dict] = {}
    msgs = rows.pop("MSG")
    out["MSG"] = {"time_s": np.array([d["TimeUS"] * 1e-6 for d in msgs], dtype=float),
                  "text": [str(d.get("Message", "")) for d in msgs]}
    for k, lst in rows.items():
        cols: dict[str, np.ndarray] = {}
        if lst:
            for name in lst[0]:
                if name in ("mavpackettype",):
                    continue
                vals = [d.get(name) for d in lst]
                if all(isinstance(v, int | float) for v in vals):
                    cols[name] = np.asarray(vals, dtype=float)
            cols["time_s"] = cols.pop("TimeUS") * 1e-6
        out[k] = cols
    return out


def armed_span(df: dict, offset_s: float = 0.0) -> tuple[float, float]:
    """(first arming, the disarm after it) in copterlab time (firmware time +
    ``offset_s``), from the log's ``ARM`` messages; an InputError without both."""
    arm = df.get("ARM") or {}
    t = np.asarray(arm.get("time_s", ())) + offset_s
    st = np.asarray(arm.get("ArmState", ()))
    on = np.flatnonzero(st > 0)
    if not on.size:
        raise InputError("the firmware's DataFlash log has no arming (ARM)")
    off = np.flatnonzero((st == 0) & (t > t[on[0]]))
    if not off.size:
        raise InputError("the firmware's DataFlash log has no disarm after its arming (ARM)")
    return float(t[on[0]]), float(t[off[0]])


def clock_offset(sim2: dict[str, np.ndarray], time_s: np.ndarray, pos_ned: np.ndarray,
                 span_s: float = 0.2, step_s: float = 5e-4) -> float:
    """The offset d (s) with copterlab time = firmware time + d that best matches the
    firmware's ``SIM2`` position (what it received) to copterlab's logged position: the
    least squares over d in ±``span_s``."""
    t = sim2["time_s"]
    p = np.column_stack([sim2["PN"], sim2["PE"], sim2["PD"]])
    keep = (t > time_s[0] + span_s) & (t < time_s[-1] - span_s)
    t, p = t[keep], p[keep]
    if t.size < 10:
        return 0.0
    best, best_d = math.inf, 0.0
    for d in np.arange(-span_s, span_s + step_s / 2, step_s):
        q = np.column_stack([np.interp(t + d, time_s, pos_ned[:, i]) for i in range(3)])
        e = float(np.sum((q - p) ** 2))
        if e < best:
            best, best_d = e, float(d)
    return best_d


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + np.pi, 2.0 * np.pi) - np.pi


def ekf_vs_truth(df: dict[str, dict[str, np.ndarray]], time_s: np.ndarray,
                 pos_ned: np.ndarray, euler_rad: np.ndarray, *, offset_s: float = 0.0,
                 start_s: float | None = None, end_s: float | None = None
                 ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """EKF3 position (XKF1, core 0) and attitude (ATT) against copterlab's truth
    (``time_s``, ``pos_ned`` n×3 from the start, ``euler_rad`` n×3 ZYX) at the EKF's
    sample times (copterlab time = TimeUS + ``offset_s``), from ``start_s`` to ``end_s``
    (default: the whole overlap). Returns (the ERROR_COLUMNS, summary: RMS and max of
    each error, m and deg). The EKF's position is about its origin (where the GPS had
    its first fix), so a constant offset of the origin is part of the error."""
    a = start_s if start_s is not None else time_s[0]
    b = end_s if end_s is not None else time_s[-1]
    x, at = df["XKF1"], df["ATT"]
    tx = x["time_s"] + offset_s
    mx = (tx >= a) & (tx <= b)
    tx = tx[mx]
    ekf = np.column_stack([x["PN"][mx], x["PE"][mx], x["PD"][mx]])
    tru = np.column_stack([np.interp(tx, time_s, pos_ned[:, i]) for i in range(3)])
    ep = ekf - tru
    ta = at["time_s"] + offset_s
    # ATT is logged at the same ticks as XKF1: the attitude at the EKF's times
    att = np.radians(np.column_stack([np.interp(tx, ta, at["Roll"]),
                                      np.interp(tx, ta, at["Pitch"]),
                                      np.interp(tx, ta, np.degrees(np.unwrap(
                                          np.radians(at["Yaw"]))))]))
    yaw_t = np.unwrap(euler_rad[:, 2])
    tru_att = np.column_stack([np.interp(tx, time_s, euler_rad[:, 0]),
                               np.interp(tx, time_s, euler_rad[:, 1]),
                               np.interp(tx, time_s, yaw_t)])
    ea = _wrap(att - tru_att)
    cols = {"time_s": tx, "ekf_pos_n_m": ekf[:, 0], "ekf_pos_e_m": ekf[:, 1],
            "ekf_pos_d_m": ekf[:, 2], "err_pos_n_m": ep[:, 0], "err_pos_e_m": ep[:, 1],
            "err_pos_d_m": ep[:, 2], "err_pos_horizontal_m": np.hypot(ep[:, 0], ep[:, 1]),
            "att_roll_rad": att[:, 0], "att_pitch_rad": att[:, 1],
            "att_yaw_rad": _wrap(att[:, 2]), "err_roll_rad": ea[:, 0],
            "err_pitch_rad": ea[:, 1], "err_yaw_rad": ea[:, 2]}
    summ: dict[str, float] = {"samples": int(tx.size), "clock_offset_s": float(offset_s),
                              "from_s": float(a), "to_s": float(b)}
    if tx.size:
        for name, v, scale, unit in (
                ("pos_n", ep[:, 0], 1.0, "m"), ("pos_e", ep[:, 1], 1.0, "m"),
                ("pos_d", ep[:, 2], 1.0, "m"), ("pos_horizontal", cols["err_pos_horizontal_m"],
                                                1.0, "m"),
                ("roll", ea[:, 0], 180 / math.pi, "deg"),
                ("pitch", ea[:, 1], 180 / math.pi, "deg"),
                ("yaw", ea[:, 2], 180 / math.pi, "deg")):
            summ[f"{name}_rms_{unit}"] = float(np.sqrt(np.mean(v * v)) * scale)
            summ[f"{name}_max_{unit}"] = float(np.max(np.abs(v)) * scale)
    return cols, summ


def write_csv(cols: dict[str, np.ndarray], path: Path) -> None:
    """The error columns as CSV (a header line, then one row a sample)."""
    names = list(ERROR_COLUMNS)
    data = np.column_stack([cols[n] for n in names]) if len(cols["time_s"]) else \
        np.zeros((0, len(names)))
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
