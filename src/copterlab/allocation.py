"""Control allocation: collective thrust and body torques → rotor speeds and servo
angles (layer 5).

The allocation is exact for tilting rotors, not small-angle: a rotor on a
servo is given *two* unknowns, the components ``A`` and ``B`` of its thrust
vector in its tilt plane, ``T·n = A·n⁰ + B·(e × n⁰)``. Thrust and reaction
torque are both linear in (A, B), so collective thrust and the three body
moments are a linear function of the unknowns; the linear solve is exact,
and ``T = √(A² + B²)``, ``α = atan2(B, A)`` recover the rotor thrust and the
servo angle without any approximation. For the tricopter this is a square
4×4 system (front thrusts, tail A and B); for fixed-rotor vehicles it is the
usual effectiveness matrix (minimum-norm for more than four rotors).

Saturation: when the request is infeasible (rotor thrust or servo limits)
the allocator keeps thrust and roll/pitch and gives up yaw first (the largest
feasible fraction of the yaw request, by bisection), as flight controllers
do; then roll/pitch, then thrust. It reports which axes it cut as bit flags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.jit import kernel

SAT_THRUST = 1
SAT_ROLL = 2
SAT_PITCH = 4
SAT_YAW = 8
AXIS_NAMES = ("thrust", "roll", "pitch", "yaw")

# Packed layout: header, then per rotor, then M (4 × nv) and M⁺ (nv × 4).
AL_NR = 0
AL_NS = 1
AL_NV = 2
AL_HEADER = 3
AR_COL = 0  # first unknown of this rotor
AR_TILT = 1  # servo index, -1 for a fixed rotor
AR_K = 2
AR_TMIN = 3
AR_TMAX = 4
AR_AMIN = 5
AR_AMAX = 6
AR_STRIDE = 7


def effectiveness(airframe: Airframe) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """M (4 × n_unknowns): rows collective thrust up (N), roll, pitch, yaw torque (N·m).

    Returns M and, per rotor, (first column, servo index or -1).
    """
    cols = []
    layout = []
    servo_of = {s.rotor - 1: j for j, s in enumerate(airframe.servos)}
    for i, r in enumerate(airframe.rotors):
        n0 = np.asarray(r.axis, dtype=float)
        n0 = n0 / np.linalg.norm(n0)
        pos = np.asarray(r.position_m, dtype=float)
        ratio = r.torque_coeff / r.thrust_coeff

        def column(d: np.ndarray, pos=pos, ratio=ratio, spin=r.spin) -> np.ndarray:
            m = np.cross(pos, d) + ratio * spin * d
            return np.array([-d[2], m[0], m[1], m[2]])

        j = servo_of.get(i, -1)
        layout.append((len(cols), j))
        cols.append(column(n0))
        if j >= 0:
            e = np.asarray(airframe.servos[j].tilt_axis, dtype=float)
            e = e / np.linalg.norm(e)
            cols.append(column(np.cross(e, n0)))
    return np.column_stack(cols), layout


def pack_allocation(airframe: Airframe) -> np.ndarray:
    """Packed allocation data for the compiled allocator."""
    M, layout = effectiveness(airframe)
    if np.linalg.matrix_rank(M) < 4:
        from copterlab.errors import AirframeError

        raise AirframeError("rotors", "the rotor layout cannot produce thrust, roll, pitch and "
                            "yaw independently (effectiveness matrix rank < 4)",
                            file=airframe.file)
    Minv = np.linalg.pinv(M)
    nr, nv = airframe.n_rotors, M.shape[1]
    A = np.zeros(AL_HEADER + nr * AR_STRIDE + 8 * nv)
    A[AL_NR], A[AL_NS], A[AL_NV] = nr, airframe.n_servos, nv
    for i, (r, (col, j)) in enumerate(zip(airframe.rotors, layout, strict=True)):
        o = AL_HEADER + i * AR_STRIDE
        A[o + AR_COL] = col
        A[o + AR_TILT] = j
        A[o + AR_K] = r.thrust_coeff
        A[o + AR_TMIN] = r.thrust_coeff * r.speed_min_rad_s**2
        A[o + AR_TMAX] = r.thrust_coeff * r.speed_max_rad_s**2
        if j >= 0:
            A[o + AR_AMIN] = airframe.servos[j].angle_min_rad
            A[o + AR_AMAX] = airframe.servos[j].angle_max_rad
    base = AL_HEADER + nr * AR_STRIDE
    A[base : base + 4 * nv] = M.ravel()
    A[base + 4 * nv : base + 8 * nv] = Minv.ravel()
    return A


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def _solve(A: np.ndarray, w0: float, w1: float, w2: float, w3: float, thrust: np.ndarray,
           angle: np.ndarray) -> bool:
    """Unconstrained exact allocation of the wrench (w0, w1, w2, w3); fills rotor thrusts
    and servo angles, returns whether every actuator is within its limits.

    The wrench is passed as four scalars so the allocator (every controller sample,
    forty times over in a saturated bisection) never allocates a work vector.
    """
    nr = int(A[AL_NR])
    nv = int(A[AL_NV])
    base = AL_HEADER + nr * AR_STRIDE + 4 * nv
    ok = True
    for i in range(nr):
        o = AL_HEADER + i * AR_STRIDE
        c = int(A[o + AR_COL])
        j = int(A[o + AR_TILT])
        m = base + c * 4
        a = 0.0
        a += A[m] * w0
        a += A[m + 1] * w1
        a += A[m + 2] * w2
        a += A[m + 3] * w3
        if j >= 0:
            m += 4
            b = 0.0
            b += A[m] * w0
            b += A[m + 1] * w1
            b += A[m + 2] * w2
            b += A[m + 3] * w3
            t = math.sqrt(a * a + b * b)
            ang = math.atan2(b, a)
            if a <= 0.0 or ang < A[o + AR_AMIN] or ang > A[o + AR_AMAX]:
                ok = False
            angle[j] = ang
        else:
            t = a
        thrust[i] = t
        if t < A[o + AR_TMIN] - 1e-12 or t > A[o + AR_TMAX] + 1e-12:
            ok = False
    return ok


@kernel
def _largest_feasible(A: np.ndarray, w0: float, w1: float, w2: float, w3: float, d0: float,
                      d1: float, d2: float, d3: float, thrust: np.ndarray,
                      angle: np.ndarray) -> float:
    """Largest s in [0, 1] with w + s·d feasible (bisection; -1 if s = 0 is not)."""
    if not _solve(A, w0, w1, w2, w3, thrust, angle):
        return -1.0
    lo = 0.0
    hi = 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _solve(A, w0 + mid * d0, w1 + mid * d1, w2 + mid * d2, w3 + mid * d3, thrust,
                  angle):
            lo = mid
        else:
            hi = mid
    return lo


@kernel
def allocate_scalar(A: np.ndarray, t_req: float, roll: float, pitch: float, yaw: float,
                    thrust: np.ndarray, angle: np.ndarray) -> int:
    """:func:`allocate` with the request as four scalars (what the controllers call)."""
    if _solve(A, t_req, roll, pitch, yaw, thrust, angle):
        return 0
    nr = int(A[AL_NR])
    flags = SAT_YAW
    # keep thrust, roll and pitch; the largest feasible fraction of the yaw request
    s = _largest_feasible(A, t_req, roll, pitch, 0.0, 0.0, 0.0, 0.0, yaw, thrust, angle)
    if s < 0.0:
        # no yaw at all is feasible: keep thrust, scale roll and pitch
        flags |= SAT_ROLL | SAT_PITCH
        s = _largest_feasible(A, t_req, 0.0, 0.0, 0.0, 0.0, roll, pitch, 0.0, thrust, angle)
        if s < 0.0:
            # even pure thrust is out of range: bisect the thrust towards the hover-ish
            # midpoint of the rotors' range
            flags |= SAT_THRUST
            tmid = 0.0
            for i in range(nr):
                o = AL_HEADER + i * AR_STRIDE
                tmid += 0.5 * (A[o + AR_TMIN] + A[o + AR_TMAX])
            dt0 = t_req - tmid
            s = max(0.0, _largest_feasible(A, tmid, 0.0, 0.0, 0.0, dt0, 0.0, 0.0, 0.0, thrust,
                                           angle))
            _solve(A, tmid + s * dt0, 0.0, 0.0, 0.0, thrust, angle)
        else:
            _solve(A, t_req + s * 0.0, 0.0 + s * roll, 0.0 + s * pitch, 0.0 + s * 0.0, thrust,
                   angle)
    else:
        _solve(A, t_req, roll, pitch, s * yaw, thrust, angle)
    # numerical safety: never command outside the limits
    for i in range(nr):
        o = AL_HEADER + i * AR_STRIDE
        thrust[i] = min(max(thrust[i], A[o + AR_TMIN]), A[o + AR_TMAX])
    return flags


@kernel(python=True)
def allocate(A: np.ndarray, w_req: np.ndarray, thrust: np.ndarray, angle: np.ndarray) -> int:
    """Allocate [thrust up (N), roll, pitch, yaw torque (N·m)] to rotor thrusts (N) and
    servo angles (rad), written into ``thrust`` and ``angle``. Returns saturation flags."""
    return allocate_scalar(A, w_req[0], w_req[1], w_req[2], w_req[3], thrust, angle)


@kernel(python=True)
def thrust_to_speed(A: np.ndarray, thrust: np.ndarray, speed: np.ndarray) -> None:
    """Rotor speed (rad/s) for each rotor thrust (N): Ω = √(T/k)."""
    for i in range(int(A[AL_NR])):
        k = A[AL_HEADER + i * AR_STRIDE + AR_K]
        speed[i] = math.sqrt(max(thrust[i], 0.0) / k)


def saturated_axes(flags: int) -> list[str]:
    """Names of the axes (thrust, roll, pitch, yaw) whose bit is set in the saturation flags
    that :func:`allocate` returns."""
    return [n for b, n in zip((SAT_THRUST, SAT_ROLL, SAT_PITCH, SAT_YAW), AXIS_NAMES,
                              strict=True) if flags & b]


@dataclass(frozen=True)
class Allocation:
    rotor_thrusts_n: tuple[float, ...]
    rotor_speeds_rad_s: tuple[float, ...]
    servo_angles_rad: tuple[float, ...]
    saturated: tuple[str, ...]


def allocate_wrench(airframe: Airframe, thrust_n: float, torque_nm: tuple[float, float, float]
                    ) -> Allocation:
    """Python entry point: allocate one request on ``airframe`` (see :func:`allocate`)."""
    A = pack_allocation(airframe)
    t = np.zeros(airframe.n_rotors)
    a = np.zeros(max(airframe.n_servos, 1))
    w = np.array([thrust_n, *torque_nm], dtype=float)
    flags = allocate(A, w, t, a)
    s = np.zeros(airframe.n_rotors)
    thrust_to_speed(A, t, s)
    return Allocation(tuple(map(float, t)), tuple(map(float, s)),
                      tuple(map(float, a[: airframe.n_servos])), tuple(saturated_axes(flags)))


# ---------------------------------------------------------------------------
# Firmware-style tricopter mixers, for comparison with the exact allocation.
# ---------------------------------------------------------------------------
MIXERS = ("exact", "ardupilot", "px4")


def _tri_parts(airframe: Airframe):
    if airframe.n_rotors != 3 or airframe.n_servos != 1:
        from copterlab.errors import InputError

        raise InputError(f"{airframe.name}: mixers compare needs a tricopter (3 rotors, "
                         "1 tilt servo)")
    M, layout = effectiveness(airframe)
    tail = airframe.servos[0].rotor - 1
    col_a, _ = layout[tail]
    fixed_cols = [layout[i][0] for i in range(3)]  # the tail's A column stands for T3
    return M, tail, col_a, fixed_cols


def firmware_mix(airframe: Airframe, w: np.ndarray, style: str) -> tuple[np.ndarray, float]:
    """Rotor thrusts (N) and tail angle (rad) of a firmware-style mixer.

    Both firmware mixers solve thrust, roll and pitch for three *untilted*
    rotors, ignoring the rotors' reaction torques, then:

    * ``ardupilot``: tail pivot α = asin(yaw demand / (tail arm · T₃)), and
      the rear thrust divided by cos α to keep its vertical part;
    * ``px4``: a fixed yaw effectiveness — α proportional to the yaw demand,
      full servo deflection at the yaw torque the hover tail thrust gives at
      the servo limit, and no rear-thrust compensation.
    """
    M, tail, col_a, fixed = _tri_parts(airframe)
    s = airframe.servos[0]
    T = np.linalg.solve(M[:3][:, fixed], w[:3])
    g_b = M[3, col_a + 1]  # yaw torque per newton of tail side thrust
    t3 = T[tail]
    amax = min(abs(s.angle_min_rad), abs(s.angle_max_rad))
    if style == "ardupilot":
        x = np.clip(w[3] / (g_b * t3), -math.sin(amax), math.sin(amax)) if t3 > 0 else 0.0
        alpha = math.asin(x)
        T = T.copy()
        T[tail] = t3 / math.cos(alpha)
    elif style == "px4":
        weight = airframe.mass_kg * 9.80665
        t3_hover = np.linalg.solve(M[:3][:, fixed], np.array([weight, 0.0, 0.0]))[tail]
        full = g_b * t3_hover * math.sin(amax)
        alpha = amax * float(np.clip(w[3] / full, -1.0, 1.0))
    else:
        from copterlab.errors import InputError

        raise InputError(f"mixer: unknown style {style!r} (one of ardupilot, px4)")
    return T, alpha


def mixer_wrench(airframe: Airframe, thrusts: np.ndarray, alpha: float) -> np.ndarray:
    """Exact [thrust, roll, pitch, yaw] produced by rotor thrusts and a tail angle."""
    M, tail, col_a, fixed = _tri_parts(airframe)
    v = np.zeros(M.shape[1])
    for i in range(3):
        if i == tail:
            v[col_a] = thrusts[i] * math.cos(alpha)
            v[col_a + 1] = thrusts[i] * math.sin(alpha)
        else:
            v[fixed[i]] = thrusts[i]
    return M @ v


def compare_mixers(airframe: Airframe, *, n_yaw: int = 21) -> dict:
    """Torque error of each mixer over a grid of requests around hover.

    Grid: collective thrust 0.8, 1.0 and 1.2 × weight; roll and pitch torque
    −, 0, + 10 % of (weight × arm); yaw torque over ± the tail's authority
    at hover. Each mixer's actuator outputs are clamped to the airframe's
    limits and applied to the exact model; the error is the Euclidean norm of
    the torque difference (N·m) and the thrust difference (N), reported over the
    feasible requests (those the exact allocator meets without saturating) and
    over all of them.
    """
    weight = airframe.mass_kg * 9.80665
    arm = float(np.mean([math.hypot(r.position_m[0], r.position_m[1]) for r in airframe.rotors]))
    M, tail, col_a, fixed = _tri_parts(airframe)
    s = airframe.servos[0]
    amax = min(abs(s.angle_min_rad), abs(s.angle_max_rad))
    t3_hover = np.linalg.solve(M[:3][:, fixed], np.array([weight, 0.0, 0.0]))[tail]
    yaw_max = abs(M[3, col_a + 1]) * t3_hover * math.sin(amax)
    A = pack_allocation(airframe)
    tmax = np.array([r.thrust_coeff * r.speed_max_rad_s**2 for r in airframe.rotors])
    tmin = np.array([r.thrust_coeff * r.speed_min_rad_s**2 for r in airframe.rotors])
    errs: dict[str, list[tuple[float, float]]] = {m: [] for m in MIXERS}
    sat_exact = 0
    n = 0
    for tf in (0.8, 1.0, 1.2):
        for mx in (-0.1, 0.0, 0.1):
            for my in (-0.1, 0.0, 0.1):
                for mz in np.linspace(-0.9 * yaw_max, 0.9 * yaw_max, n_yaw):
                    w = np.array([tf * weight, mx * weight * arm, my * weight * arm, mz])
                    n += 1
                    t = np.zeros(3)
                    ang = np.zeros(1)
                    feasible = allocate(A, w, t, ang) == 0
                    sat_exact += not feasible
                    outs = {"exact": (t, float(ang[0]))}
                    for style in ("ardupilot", "px4"):
                        tt, aa = firmware_mix(airframe, w, style)
                        outs[style] = (np.clip(tt, tmin, tmax),
                                       float(np.clip(aa, s.angle_min_rad, s.angle_max_rad)))
                    for name, (tt, aa) in outs.items():
                        got = mixer_wrench(airframe, tt, aa)
                        errs[name].append((float(np.linalg.norm(got[1:] - w[1:])),
                                           float(abs(got[0] - w[0])), feasible))
    out = {"airframe": airframe.name, "n_requests": n, "yaw_authority_nm": yaw_max,
           "exact_saturated_requests": sat_exact, "mixers": {}}
    for name, e in errs.items():
        arr = np.array(e, dtype=float)
        ok = arr[:, 2] > 0
        out["mixers"][name] = {
            # over the requests the actuators can meet (the exact mixer's error is ~0 there)
            "max_torque_error_nm": float(arr[ok, 0].max()),
            "rms_torque_error_nm": float(np.sqrt(np.mean(arr[ok, 0] ** 2))),
            "max_thrust_error_n": float(arr[ok, 1].max()),
            # over every request, infeasible ones included (then yaw is given up first)
            "max_torque_error_all_nm": float(arr[:, 0].max()),
            "rms_torque_error_all_nm": float(np.sqrt(np.mean(arr[:, 0] ** 2))),
        }
    return out
