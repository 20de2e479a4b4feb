"""Disturbance rejection in Dryden turbulence, from the closed loop's sensitivity (layer 8).

The question: for a seed mission in light or moderate turbulence, what position, speed
and touchdown errors does the loop let through, what bandwidth would its specifications
need, and what stops the loop from having it.

**The gust path.** The wind enters the plant as a constant wind of the compiled loop
(``W_CONST`` of :mod:`copterlab.missions.wind`), held over each controller period — the
turbulence's time constants (τ = L/V ≥ 1 s at the seed missions' 1 m, ≥ 3 s) are three
orders above the period. The closed-loop linearization of :mod:`copterlab.sim.analyses.
analysis` (one controller period of the compiled loop at hover, the controller —
PID or LQR — closed, motors, servo, rotor aerodynamics, body drag and sample-and-hold
in it) with the wind as its input gives, for each NED axis k, the discrete transfer
``H_k(e^{jωT})`` from the wind along k to the position error and to the velocity error
along k. That is the product ``S·G_d`` of the loop's sensitivity and the plant's
disturbance path.

**The spectrum.** The Dryden forms of the compiled model (MIL-F-8785C low altitude,
:mod:`copterlab.missions.wind`), in NED axes: north ``H_u`` (first order, L_h), east
``H_v`` and down ``H_w`` (second order, L_h and L_v), ``τ = L / max(V, 1 m/s)`` with V
the mission's speed and L at its altitude (floored at 10 ft). Driven by white noise of
intensity π, their one-sided spectra (per rad/s, ``∫₀^∞ Φ dω = σ²``) are

    Φ_u(ω) = σ² (2τ/π) / (1 + τ²ω²),    Φ_v(ω) = σ² (τ/π) (1 + 3τ²ω²) / (1 + τ²ω²)².

**The error.** ``σ_e² = ∫₀^{π/T} |H(e^{jωT})|² Φ(ω) dω`` (the spectrum above the
controller's Nyquist frequency is < 1e-7 of σ² and dropped), and its second moment
``m₂ = ∫ ω² |H|² Φ dω`` gives the zero up-crossing rate ``ν₀ = √(m₂/m₀)/(2π)`` (Rice).
The largest |e| over a window of T_w seconds, crossings of ±x counted as a Poisson
process, has ``P(max|e| < x) = exp(−2 ν₀ T_w e^{−x²/2σ²})``; a specification over several
windows (the two goto legs, the circle's two axes) multiplies them. The prediction of a
specification is the 95th percentile of its value over turbulence seeds (the target of
the seed study is a 95 % pass fraction) and the probability it passes. A touchdown is
one instant: the speed is the final approach plus the vertical velocity error, Gaussian
of σ_v. An rms over a window is σ, its 95th percentile σ √(1 + 1.645 √(2/N)) with N =
2ν₀T_w independent half-cycles.

**The bandwidth.** The disturbance path ``G_d`` of axis k is the translational one,
``G_d(s) = a_k / (s (s + a_k))`` to the position (``a_k / (s + a_k)`` to the velocity),
``a_k = ∂v̇_k/∂w_k`` the vehicle's own gust-force derivative per unit mass (the rotor drag
and flapping, the heave damping and the body drag: ``−X_u``, ``−Y_v``, ``−Z_w``), read
from the same linearization (Γ's velocity row over one period). The sensitivity is
``S = H / G_d`` (→ 0 at low frequency: the integrators; → 1 at high: the loop does not
act), and the loop's **gust-rejection bandwidth** ω_B the frequency where |S| first
reaches 1/√2 (−3 dB) from below. The bandwidth a specification **requires** is found by
scaling S in frequency, ``S_κ(ω) = S(ω/κ)`` (the same loop shape, every loop κ times
faster), until the predicted 95th percentile meets the limit: ``ω_B,req = κ ω_B``.

**The limits.** A required bandwidth is set against what the vehicle allows: how many
times faster (κ_max) the PID cascade can be made, from its innermost loop as the
loop-shaping tuner designs it (:func:`headroom`, :mod:`copterlab.sim.analyses.loopshape`):
the same controller κ times faster keeps its own phase, so the inner loop (vertically the
velocity PI, horizontally the rate PID) can be sped up until the plant's phase at the new
crossover leaves a 30° phase margin (the motors' lag, the rotor and heave dynamics, the
sample and hold: "motor lag"), and no further than a decade above the motors' 1/τ_m or a
fifth of the Nyquist frequency (the tuner's request limits). The
ceiling of an axis is ``κ_max ω_B,PID``, for either controller (the vehicle's limit, read
on the cascade). The authority: the 3σ gust's force ``m a_d 3σ_w`` against the thrust
margin ``(T/W − 1) m g``, and the tilt ``atan(a_h 3σ_u / g)`` against the tilt limit. A
specification that fails with its required bandwidth within reach names the shipped
**gains** as its limit (a faster design would pass); one whose calm-air value alone is at
the limit, the **calm-air error**.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from copterlab.airframe.model import IDX_POS, IDX_VEL, Airframe
from copterlab.errors import InputError
from copterlab.integrate import DEFAULT_DT

GUST_AXES = ("north", "east", "down")
COMPONENT = {"north": "u", "east": "v", "down": "w"}  # the Dryden filter of each NED axis
P95 = 0.95
Z95 = 1.6448536269514722  # one-sided 95 % point of the unit normal
SQRT_HALF = math.sqrt(0.5)
# the tuner's request limits (copterlab.sim.analyses.loopshape.check_request)
MOTOR_DECADE = 10.0  # the innermost loop: at most a decade above the motors' 1/τ
NYQUIST_FIFTH = 5.0  # ... and below a fifth of the controller's Nyquist frequency


# ---------------------------------------------------------------------------
# The Dryden spectra of the compiled model
# ---------------------------------------------------------------------------
def dryden_psd(omega_rad_s: np.ndarray, sigma_m_s: float, length_m: float, speed_m_s: float,
               order: int) -> np.ndarray:
    """One-sided power spectral density (m²/s² per rad/s, ``∫₀^∞ Φ dω = σ²``) of the
    compiled Dryden filter of ``order`` 1 (``H_u``) or 2 (``H_v``, ``H_w``) with scale
    length ``length_m`` at ``speed_m_s`` (τ = L / max(V, 1 m/s), as
    :func:`copterlab.missions.wind.wind_step` has it)."""
    if order not in (1, 2):
        raise ValueError(f"order: 1 or 2, got {order!r}")
    tau = length_m / max(float(speed_m_s), 1.0)
    x2 = (tau * np.asarray(omega_rad_s, dtype=float)) ** 2
    s2 = float(sigma_m_s) ** 2
    if order == 1:
        return s2 * (2.0 * tau / math.pi) / (1.0 + x2)
    return s2 * (tau / math.pi) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2


def gust_spectrum(axis: str, omega_rad_s: np.ndarray, turbulence: str, *, altitude_m: float,
                  speed_m_s: float) -> np.ndarray:
    """Φ(ω) of the turbulence level ``turbulence`` ("light", "moderate") along NED
    ``axis`` at ``altitude_m`` and ``speed_m_s`` (the compiled model's axes: north the
    first-order u filter, east v and down w the second-order ones)."""
    from copterlab.missions.wind import dryden_scales
    from copterlab.missions.windspec import TURBULENCE_SIGMA

    if turbulence not in TURBULENCE_SIGMA or turbulence == "none":
        raise InputError(f"--wind: {turbulence!r} is not a turbulence level (light or "
                         "moderate)")
    sh, sv = TURBULENCE_SIGMA[turbulence]
    lh, lv = dryden_scales(float(altitude_m))
    if axis == "north":
        return dryden_psd(omega_rad_s, sh, lh, speed_m_s, 1)
    if axis == "east":
        return dryden_psd(omega_rad_s, sh, lh, speed_m_s, 2)
    return dryden_psd(omega_rad_s, sv, lv, speed_m_s, 2)


# ---------------------------------------------------------------------------
# Error statistics
# ---------------------------------------------------------------------------
def error_moments(omega_rad_s: np.ndarray, gain_sq: np.ndarray, psd: np.ndarray
                  ) -> tuple[float, float]:
    """(m₀, m₂): ``∫₀ |H|² Φ dω`` and ``∫₀ ω² |H|² Φ dω`` by the trapezoid rule on the
    (increasing) grid ``omega_rad_s``, the stretch from 0 to its first point taken flat
    (every spectrum here is flat below its corner); ``gain_sq`` is |H(jω)|² there."""
    w = np.asarray(omega_rad_s, dtype=float)
    f = np.asarray(gain_sq, dtype=float) * np.asarray(psd, dtype=float)
    return (float(np.trapezoid(f, w) + f[0] * w[0]),
            float(np.trapezoid(w * w * f, w) + f[0] * w[0] ** 3 / 3.0))


@dataclass(frozen=True)
class Window:
    """One stretch of a specification: the error of ``axis`` ("north", "east", "down"),
    of ``output`` "pos" or "vel", over ``duration_s`` (0: one instant) at the mission's
    ``speed_m_s`` and ``altitude_m``; ``scale`` multiplies the error (√2 for a
    displacement from a starting error)."""

    axis: str
    output: str
    duration_s: float
    speed_m_s: float
    altitude_m: float
    scale: float = 1.0


def max_quantile(stats: list[tuple[float, float]], q: float = P95) -> float:
    """The ``q`` quantile of the largest |e| over several windows, each ``(σ, 2ν₀T_w)``
    (σ of e, expected zero crossings in the window): ``Π exp(−n_i e^{−x²/2σ_i²}) = q``,
    solved by bisection; never below the single-instant two-sided quantile of the
    largest σ (a window too short to hold a crossing still has its start)."""
    s_max = max(s for s, _ in stats)
    if s_max <= 0.0:
        return 0.0
    from scipy.special import ndtri

    floor = s_max * float(ndtri(0.5 + 0.5 * q))

    def logp(x: float) -> float:
        return -sum(n * math.exp(-x * x / (2.0 * s * s)) for s, n in stats if s > 0.0)

    target = math.log(q)
    lo, hi = 0.0, 20.0 * s_max
    if logp(hi) < target:  # (cannot happen for n < e^200)
        return hi
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if logp(mid) < target:
            lo = mid
        else:
            hi = mid
    return max(hi, floor)


def max_pass_probability(stats: list[tuple[float, float]], limit: float) -> float:
    """P(max |e| ≤ ``limit``) over the windows ``(σ, 2ν₀T_w)`` (:func:`max_quantile`)."""
    from scipy.special import ndtr

    s_max = max(s for s, _ in stats)
    if s_max <= 0.0:
        return 1.0
    p = math.exp(-sum(n * math.exp(-limit * limit / (2.0 * s * s)) for s, n in stats
                      if s > 0.0))
    return min(p, float(2.0 * ndtr(limit / s_max) - 1.0))


# ---------------------------------------------------------------------------
# The closed loop's gust response
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class GustLoop:
    """The closed loop at hover with the wind as its input: per NED axis, the discrete
    transfer from the wind along it to the position and velocity along it."""

    airframe: str
    controller: str
    ts: float
    omega_rad_s: np.ndarray  # the grid, 1e-4 rad/s … the controller's Nyquist frequency
    H_pos: dict  # axis -> complex array on the grid (m per m/s)
    H_vel: dict  # axis -> complex array (m/s per m/s)
    gust_accel_per_s: dict  # axis -> a_k = ∂v̇_k/∂w_k (1/s)
    spectral_radius: float

    def sensitivity(self, axis: str) -> np.ndarray:
        """S(e^{jωT}) = H_pos / G_d, G_d = a/(s(s + a)) (module docstring). Near the
        Nyquist frequency the held wind's zero at z = −1 takes H away from the continuous
        G_d (S → 0 there): S means what it says up to about a decade below it."""
        a = self.gust_accel_per_s[axis]
        s = 1j * self.omega_rad_s
        return self.H_pos[axis] * s * (s + a) / a

    def disturbance_path(self, axis: str, output: str) -> np.ndarray:
        """|G_d(jω)|² of the translational gust path to ``output`` ("pos" or "vel")."""
        a = self.gust_accel_per_s[axis]
        w = self.omega_rad_s
        g2 = a * a / (w * w + a * a)
        return g2 / (w * w) if output == "pos" else g2

    def bandwidth(self, axis: str) -> float:
        """ω_B: the first frequency where |S| reaches 1/√2 from below (rad/s; log-linear
        interpolation on the grid); inf where it never does below Nyquist."""
        return sensitivity_bandwidth(self.omega_rad_s, np.abs(self.sensitivity(axis)))


def sensitivity_bandwidth(omega_rad_s: np.ndarray, s_abs: np.ndarray) -> float:
    """The first frequency of the grid where ``s_abs`` = |S| reaches 1/√2 from below,
    interpolated in log ω; inf where it stays below."""
    w = np.asarray(omega_rad_s, dtype=float)
    s = np.asarray(s_abs, dtype=float)
    above = np.flatnonzero(s >= SQRT_HALF)
    if above.size == 0:
        return math.inf
    i = int(above[0])
    if i == 0:
        return float(w[0])
    lw0, lw1 = math.log(w[i - 1]), math.log(w[i])
    f = (SQRT_HALF - s[i - 1]) / (s[i] - s[i - 1])
    return float(math.exp(lw0 + f * (lw1 - lw0)))


def _period_with_wind(airframe: Airframe, ctrl, ref: np.ndarray, u0, nx: int, ncs: int,
                      nu_held: int, dt: float):
    """One controller period of the compiled loop from the stacked state ``z`` with a
    constant wind ``wind_ned`` (m/s) held over it (the wind of :func:`_period_jacobian`'s
    period; the same stacking)."""
    from copterlab.dynamics import pack_params
    from copterlab.missions.reference import hold_reference
    from copterlab.missions.wind import W_CONST, pack_wind
    from copterlab.sim.loop.closed_loop import closed_loop_run, loop_setup, new_bundle

    P = pack_params(airframe)
    n = ctrl.ctrl_every
    Rp = hold_reference(ref)

    def period(z: np.ndarray, wind_ned: np.ndarray) -> np.ndarray:
        from dataclasses import replace as dc_replace

        W = pack_wind(None)
        W[W_CONST : W_CONST + 3] = wind_ned
        u_held = z[nx + ncs :].copy() if nu_held else u0
        c = dc_replace(ctrl, state0=z[nx : nx + ncs].copy())
        setup = loop_setup(x0=z[:nx].copy(), u0=u_held, P=P, ctrl=c, Rp=Rp, W=W, dt=dt)
        bundle = new_bundle(setup)
        closed_loop_run(setup, bundle, 0, n, n)
        return np.concatenate([bundle.part("x"), bundle.part("controller_state"),
                               bundle.part("u")[:nu_held]])

    return period


def gust_loop(airframe: Airframe, *, controller: str = "pid", gains=None,
              dt: float = DEFAULT_DT, n_grid: int = 600) -> GustLoop:
    """The closed loop of ``controller`` (with ``gains``; None: the shipped ones) at the
    hover trim of the analyses (1 m, :data:`copterlab.trim.START_ALTITUDE_M`), in
    position mode, with the constant wind as its input (module docstring)."""
    from copterlab.control.cascade import REF_POS, REF_SIZE
    from copterlab.control.linear import discrete_response
    from copterlab.control.registry import build_controller
    from copterlab.sim.analyses.analysis import START_ALTITUDE_M, _period_jacobian, at_hover
    from copterlab.trim import hover_trim

    trim = hover_trim(airframe, altitude_m=START_ALTITUDE_M)
    ctrl = at_hover(airframe, build_controller(airframe, controller, dt=dt, mode="position",
                                               gains=gains), trim, "position")
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -START_ALTITUDE_M
    x0 = trim.state(altitude_m=START_ALTITUDE_M)
    Phi, _, z0, keep, _ = _period_jacobian(airframe, ctrl, ref, x0, trim.inputs,
                                           lambda C, r, v: (C, r), dt=dt)
    nx, ncs = x0.size, ctrl.state0.size
    nu_held = trim.inputs.size if airframe.has_propulsion else 0
    period = _period_with_wind(airframe, ctrl, ref, trim.inputs, nx, ncs, nu_held, dt)
    ts = ctrl.ctrl_every * dt
    Pk = Phi[np.ix_(keep, keep)]
    # the quaternion's norm is a mode at 1 that no input moves and no output sees
    # (the minimal realization of discrete_response drops it); anything above is unstable
    rho = float(np.max(np.abs(np.linalg.eigvals(Pk))))
    if not rho < 1.0 + 1e-6:
        raise InputError(f"--controller: the {controller} loop of {airframe.name} is not "
                         f"stable at hover (spectral radius {rho:.6f}); no gust response")
    w = np.geomspace(1e-4, math.pi / ts, n_grid)
    H_pos, H_vel, acc = {}, {}, {}
    hw = 1e-4  # m/s: the loop is linear to ~1e-9 here (central differences)
    for k, axis in enumerate(GUST_AXES):
        e = np.zeros(3)
        e[k] = hw
        Gw = (period(z0, e) - period(z0, -e)) / (2.0 * hw)
        Gk = Gw[keep]
        rows = {}
        for name, idx in (("pos", IDX_POS + k), ("vel", IDX_VEL + k)):
            c = np.zeros(z0.size)
            c[idx] = 1.0
            # discrete_response returns −c(zI − Φ)⁻¹Γ (a loop gain): negate for the transfer
            rows[name] = -discrete_response(Pk, Gk, c[keep], 0.0, ts, w)
        H_pos[axis], H_vel[axis] = rows["pos"], rows["vel"]
        acc[axis] = float(Gw[IDX_VEL + k] / ts)
        if not acc[axis] > 0.0:
            raise InputError(f"--airframe: {airframe.name} has no gust force along {axis} "
                             f"(∂v̇/∂w = {acc[axis]:.3g} 1/s): no disturbance path to rank")
    return GustLoop(airframe.name, controller, ts, w, H_pos, H_vel, acc, rho)


# ---------------------------------------------------------------------------
# The seed missions' specifications
# ---------------------------------------------------------------------------
def spec_limits(mission) -> dict[str, float]:
    """Each requirement's limit for ``mission`` (a :class:`copterlab.missions.Mission`):
    the tolerances of its ``[requirements]`` table and its landing's touchdown limit
    (the tilt limit: the file's, else the 35° of ``evaluate_requirements``; not the
    checks whose limit is the flight's own, ``mission_completed`` and the battery's)."""
    r = mission.requirements
    out = {"hover_altitude_error_max": r.hover_altitude_error_max_m,
           "hover_altitude_error_rms": r.hover_altitude_error_rms_m,
           "circle_radius_error": r.circle_radius_error_m,
           "circle_speed_error": r.circle_speed_error_m_s,
           "cross_track_error": r.cross_track_error_m,
           "yaw_error": math.degrees(r.yaw_error_rad),
           "landing_drift": r.landing_drift_m,
           "ground_contact_before_landing": 0.0,
           "max_tilt": math.degrees(r.max_tilt_rad) if r.max_tilt_rad is not None else 35.0}
    if mission.land is not None:
        out["touchdown_speed"] = mission.land.max_touchdown_m_s
    return out


def mission_windows(mission) -> dict[str, list[Window]]:
    """The windows of each gust-limited specification of ``mission`` (module docstring):
    hover altitude over each hover segment after ``settle_s``; cross-track over each goto
    (the error across the leg: east for a leg flown north or south, north for one flown
    east or west); the circle's radius and speed error over its full-speed time, half on
    each horizontal axis (the radial and along-track directions turn through both); the
    landing drift over the landing (√2 σ: a displacement from the error at its start);
    the touchdown, one instant of the vertical velocity."""
    from copterlab.missions import compile_mission
    from copterlab.missions.mission import Circle, Goto, Hover, Land, Takeoff, Yaw

    comp = compile_mission(mission, start_altitude_m=0.0)
    req = mission.requirements
    out: dict[str, list[Window]] = {}
    alt = 1.0
    heading = 0.0
    for seg, (_, t0, t1) in zip(mission.segments, comp.segments, strict=True):
        if isinstance(seg, Takeoff):
            alt = seg.altitude_m
        elif isinstance(seg, Hover) and math.isfinite(t1):
            d = max(0.0, t1 - t0 - req.settle_s)
            for name in ("hover_altitude_error_max", "hover_altitude_error_rms"):
                out.setdefault(name, []).append(Window("down", "pos", d, 0.0, alt))
        elif isinstance(seg, Yaw) and seg.angle_rad is not None:
            heading += seg.angle_rad
        elif isinstance(seg, Goto):
            across = "east" if abs(math.cos(heading)) >= abs(math.sin(heading)) else "north"
            out.setdefault("cross_track_error", []).append(
                Window(across, "pos", t1 - t0, seg.speed_m_s, alt))
        elif isinstance(seg, Circle):
            d = max(0.0, t1 - t0 - 2.0 * seg.ramp_s)
            a = seg.altitude_m if seg.altitude_m is not None else alt
            for name, output in (("circle_radius_error", "pos"), ("circle_speed_error", "vel")):
                out[name] = [Window(ax, output, 0.5 * d, seg.speed_m_s, a)
                             for ax in ("north", "east")]
        elif isinstance(seg, Land):
            out["landing_drift"] = [Window(ax, "pos", t1 - t0, 0.0, 0.5 * alt, math.sqrt(2.0))
                                    for ax in ("north", "east")]
            out["touchdown_speed"] = [Window("down", "vel", 0.0, 0.0, 0.0)]
    return out


def _window_stats(loop: GustLoop, win: Window, turbulence: str, kappa: float = 1.0
                  ) -> tuple[float, float]:
    """(σ, 2ν₀T_w) of a window's error, the loop's sensitivity scaled κ× in frequency."""
    w = loop.omega_rad_s
    phi = gust_spectrum(win.axis, w, turbulence, altitude_m=win.altitude_m,
                        speed_m_s=win.speed_m_s)
    if kappa == 1.0:
        H = loop.H_pos[win.axis] if win.output == "pos" else loop.H_vel[win.axis]
        g2 = np.abs(H) ** 2
    else:
        # |S(ω/κ)| in log-log: extrapolated along its first slope below the grid (the
        # integrators' S ∝ ω^n), held above a decade below Nyquist (where S stops
        # meaning what it says, GustLoop.sensitivity)
        lw = np.log(w)
        ls = np.log(np.maximum(np.abs(loop.sensitivity(win.axis)), 1e-300))
        keep = w <= w[-1] / 10.0
        x = lw - math.log(kappa)
        slope = (ls[1] - ls[0]) / (lw[1] - lw[0])
        sk = np.exp(np.where(x < lw[0], ls[0] + slope * (x - lw[0]),
                             np.interp(x, lw[keep], ls[keep])))
        g2 = sk ** 2 * loop.disturbance_path(win.axis, win.output)
    m0, m2 = error_moments(w, g2, phi)
    sigma = win.scale * math.sqrt(max(m0, 0.0))
    nu0 = math.sqrt(max(m2, 0.0) / m0) / (2.0 * math.pi) if m0 > 0 else 0.0
    return sigma, 2.0 * nu0 * win.duration_s


def _predict(name: str, windows: list[Window], loop: GustLoop, turbulence: str,
             limit: float, mission, kappa: float = 1.0) -> tuple[float, float, float]:
    """(predicted 95th percentile, predicted pass probability, σ) of specification
    ``name`` over its ``windows``."""
    from scipy.special import ndtr

    stats = [_window_stats(loop, win, turbulence, kappa) for win in windows]
    if name == "touchdown_speed":
        v0 = mission.land.final_approach_m_s
        s = stats[0][0]
        p = 1.0 if s == 0 else float(ndtr((limit - v0) / s))
        return v0 + Z95 * s, p, s
    if name == "hover_altitude_error_rms":
        s = max(st[0] for st in stats)
        n = min(st[1] for st in stats if st[1] > 0) if any(st[1] > 0 for st in stats) else 1.0
        # the rms over a window: mean square σ², spread σ²√(2/N) over the N half-cycles
        spread = math.sqrt(2.0 / max(n, 1.0))
        p95 = s * math.sqrt(1.0 + Z95 * spread)
        p = float(ndtr((limit * limit / (s * s) - 1.0) / spread)) if s > 0 else 1.0
        return p95, p, s
    return max_quantile(stats), max_pass_probability(stats, limit), max(st[0] for st in stats)


def _required_kappa(name, windows, loop, turbulence, limit, mission) -> float:
    """The frequency scale κ of the sensitivity at which the predicted 95th percentile
    meets ``limit`` (bisection in log κ on [1e-3, 1e3]; inf where even 1e3 does not)."""
    def f(k):
        return _predict(name, windows, loop, turbulence, limit, mission, k)[0] - limit

    lo, hi = -3.0, 3.0
    if f(10.0 ** hi) > 0:
        return math.inf
    if f(10.0 ** lo) <= 0:
        return 10.0 ** lo
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if f(10.0 ** mid) > 0:
            lo = mid
        else:
            hi = mid
    return 10.0 ** hi


def _with_final_approach(mission, v_m_s: float):
    """``mission`` with its landing's final approach speed ``v_m_s`` (the touchdown's
    deterministic part, :func:`_predict`)."""
    from dataclasses import replace as dc_replace

    segs = list(mission.segments)
    segs[-1] = dc_replace(segs[-1], final_approach_m_s=v_m_s)
    return dc_replace(mission, segments=tuple(segs))


HEADROOM_LOOPS = {"north": "rate_roll", "east": "rate_roll", "down": "velocity_d"}
HEADROOM_PM_DEG = 30.0  # the phase margin a faster inner loop must keep


def headroom(airframe: Airframe, gains, *, dt: float = DEFAULT_DT) -> dict[str, dict]:
    """How many times faster (κ_max) the PID cascade of ``gains`` can be made on
    ``airframe``, per NED axis, from its innermost loop: the loop opened at hover
    (:func:`copterlab.sim.analyses.margins.hover_loop`; ``rate_roll`` for north and
    east, ``velocity_d`` for down), its plant ``P = L / C`` (L is linear in the loop's
    own gains, C the compiled PID's response) and its shipped crossover ω_c (|L| = 1).
    The same controller κ times faster in frequency keeps its phase at κω_c, so the loop
    then has the phase margin ``180° + ∠P(κω_c) + ∠C(ω_c)``; κ_max is where that falls
    to 30° (the phase the motors' lag, the rotor and heave dynamics and the sample and
    hold take), or where κω_c reaches a decade above the motors' 1/τ_m or a fifth of the
    Nyquist frequency (the loop-shaping tuner's request limits), whichever is lowest.

    Returns per axis ``{"inner_loop", "crossover_rad_s", "max_crossover_rad_s",
    "kappa_max", "bound", "motor_time_constant_s"}``, ``bound`` "motor lag" (the
    phase), "motor time constant" (the decade) or "Nyquist"."""
    from copterlab.budget import motor_time_constant
    from copterlab.control.linear import discrete_response
    from copterlab.sim.analyses.loopshape import _inner_gains, pid_response
    from copterlab.sim.analyses.margins import hover_loop

    tau = motor_time_constant(airframe)
    out: dict[str, dict] = {}
    done: dict[str, dict] = {}
    for axis in GUST_AXES:
        name = HEADROOM_LOOPS[axis]
        if name in done:
            out[axis] = done[name]
            continue
        Phi, Gamma, c, d, ts = hover_loop(airframe, name, gains=gains, dt=dt)
        w = np.geomspace(0.05, math.pi / ts * 0.999, 2000)
        L = discrete_response(Phi, Gamma, c, d, ts, w)
        pid = _inner_gains(gains, "altitude" if name == "velocity_d" else "roll")
        C = np.array([pid_response(pid, ts, x) for x in w])
        above = np.flatnonzero(np.abs(L) >= 1.0)
        i = int(above[-1]) if above.size else 0
        wc = float(w[i])
        pm = (180.0 + np.degrees(np.angle(L / C)) + math.degrees(np.angle(C[i])) + 180.0) \
            % 360.0 - 180.0
        low = np.flatnonzero((w > wc) & (pm < HEADROOM_PM_DEG))
        cands = [(float(w[low[0]]) if low.size else math.inf, "motor lag"),
                 (MOTOR_DECADE / tau, "motor time constant"),
                 (math.pi / ts / NYQUIST_FIFTH, "Nyquist")]
        wmax, bound = min(cands)
        done[name] = out[axis] = {"inner_loop": name, "crossover_rad_s": wc,
                                  "max_crossover_rad_s": wmax, "kappa_max": wmax / wc,
                                  "bound": bound, "motor_time_constant_s": tau}
    return out


def gust_rejection(airframe: Airframe, mission, *, controller: str = "pid",
                   turbulence: str = "light", gains=None, dt: float = DEFAULT_DT,
                   loop: GustLoop | None = None, calm: dict | None = None,
                   pid_loop: GustLoop | None = None, room: dict | None = None) -> dict:
    """The gust-rejection report of ``mission`` (a Mission or a built-in's name) flown by
    ``controller`` on ``airframe`` in ``turbulence`` (module docstring).

    Returns ``{"airframe", "mission", "controller", "turbulence", "axes", "specs"}``:
    ``axes`` per NED axis the achieved bandwidth ω_B (rad/s), the gust-force derivative
    a (1/s) and the ceilings; ``specs`` per gust-limited specification its limit, the
    predicted σ, 95th percentile and pass probability, the required bandwidth (the
    axis's ω_B × κ) and ``limit`` — None where the prediction passes, else what
    prevents it ("motor lag", "motor time constant", "Nyquist", "thrust margin", "tilt
    limit", "calm-air error", "gains"); each with the axis's ceiling (``ceiling_rad_s``,
    ``ceiling_bound``). ``loop``: the :func:`gust_loop` of this airframe, controller and gains when
    already built (it depends on neither the mission nor the level). ``calm``: each
    specification's value in calm air (a flight without wind), the deterministic part the
    gusts add to: the prediction is then calm + the gust part (a worst-case sum; the
    probability is the gust part's within limit − calm); None: the gust part alone
    (a touchdown's base is its calm value, else the landing's final approach speed).
    ``pid_loop`` (the PID's :func:`gust_loop`, for an LQR report) and ``room``
    (:func:`headroom`) when already built: the ceiling of an axis is the bandwidth the
    PID cascade reaches κ_max times faster, ``κ_max ω_B,PID``, the vehicle's limit for
    either controller."""
    from copterlab.budget import compute_budget
    from copterlab.control.config import load_gains
    from copterlab.missions import load_mission
    from copterlab.missions.windspec import TURBULENCE_SIGMA

    if isinstance(mission, str):
        mission = load_mission(mission)
    if turbulence not in ("light", "moderate"):
        raise InputError(f"--wind: {turbulence!r} is not a turbulence level (light or "
                         "moderate)")
    g = load_gains(airframe) if gains is None else gains
    if loop is None:
        loop = gust_loop(airframe, controller=controller, gains=g, dt=dt)
    elif (loop.airframe, loop.controller) != (airframe.name, controller):
        raise ValueError(f"loop: built for {loop.airframe}/{loop.controller}, not "
                         f"{airframe.name}/{controller}")
    if controller == "pid":
        pid_loop = loop
    elif pid_loop is None:
        pid_loop = gust_loop(airframe, controller="pid", gains=g, dt=dt)
    room = headroom(airframe, g, dt=dt) if room is None else room
    sh, sv = TURBULENCE_SIGMA[turbulence]
    tw = compute_budget(airframe).thrust_to_weight
    tilt_max = math.degrees(g.tilt_max_rad)
    axes = {}
    for axis in GUST_AXES:
        a = loop.gust_accel_per_s[axis]
        wb = loop.bandwidth(axis)
        r = room[axis]
        d = {"bandwidth_rad_s": wb if math.isfinite(wb) else None, "gust_accel_per_s": a,
             "ceiling_rad_s": r["kappa_max"] * pid_loop.bandwidth(axis),
             "ceiling_bound": r["bound"], "inner_loop": r["inner_loop"],
             "inner_crossover_rad_s": r["crossover_rad_s"],
             "inner_max_crossover_rad_s": r["max_crossover_rad_s"]}
        if axis == "down":
            d["gust_3sigma_accel_m_s2"] = 3.0 * sv * a
            d["thrust_margin_m_s2"] = (tw - 1.0) * 9.80665
        else:
            d["gust_3sigma_tilt_deg"] = math.degrees(math.atan(3.0 * sh * a / 9.80665))
            d["tilt_limit_deg"] = tilt_max
        axes[axis] = d
    limits = spec_limits(mission)
    specs = []
    for name, windows in mission_windows(mission).items():
        lim = limits[name]
        m_spec = mission
        base = 0.0 if calm is None else float(calm.get(name, 0.0))
        if not math.isfinite(base):
            base = 0.0
        if name == "touchdown_speed":
            # the speed itself, not an error: the calm touchdown (else the planned final
            # approach) is the base the vertical velocity error adds to, in _predict
            if calm is not None and name in calm and math.isfinite(calm[name]):
                m_spec = _with_final_approach(mission, base)
            base_shown, base = m_spec.land.final_approach_m_s, 0.0
            gust_lim = lim - base_shown
        else:
            base_shown = base
            gust_lim = lim - base
        p95, p, sigma = _predict(name, windows, loop, turbulence,
                                 lim if name == "touchdown_speed" else gust_lim, m_spec)
        p95 += base
        # a specification over several axes is limited by the slowest of them
        axis = min(sorted({w.axis for w in windows}),
                   key=lambda a: loop.bandwidth(a))
        ax = axes[axis]
        kappa = (_required_kappa(name, windows, loop, turbulence,
                                 lim if name == "touchdown_speed" else gust_lim, m_spec)
                 if gust_lim > 0 else math.inf)
        wb = loop.bandwidth(axis)
        req = wb * kappa
        why = None
        if p95 > lim:
            if gust_lim <= 0:
                why = "calm-air error"
            elif ax.get("gust_3sigma_accel_m_s2", 0.0) > ax.get("thrust_margin_m_s2", math.inf):
                why = "thrust margin"
            elif ax.get("gust_3sigma_tilt_deg", 0.0) > ax.get("tilt_limit_deg", math.inf):
                why = "tilt limit"
            elif req > ax["ceiling_rad_s"]:
                why = ax["ceiling_bound"]
            else:
                why = "gains"
        specs.append({"spec": name, "axis": axis, "output": windows[0].output,
                      "limit_value": lim, "calm": base_shown, "sigma": sigma, "predicted": p95,
                      "pass_probability": p,
                      "bandwidth_rad_s": wb if math.isfinite(wb) else None,
                      "required_bandwidth_rad_s": req if math.isfinite(req) else None,
                      "ceiling_rad_s": ax["ceiling_rad_s"], "ceiling_bound": ax["ceiling_bound"],
                      "limit": why})
    return {"airframe": airframe.name, "mission": mission.name, "controller": controller,
            "turbulence": turbulence, "axes": axes, "specs": specs}
