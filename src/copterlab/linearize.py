"""Linear models of the nonlinear dynamics and python-control export (layer 5).

:func:`linearize` differentiates :func:`copterlab.dynamics.derivative` at the
hover trim on an *error state* (docs/linearize.md)::

    δx = (δp_w, δv_w, δθ, δω_b, δΩ_1..n, δα_1..m)

where position, velocity, body rates, rotor speeds and servo angles are
deviations from the trim and the attitude error is three-component,
``δθ = 2·vec(q0⁻¹ ⊗ q)`` (body axes of the trim attitude), i.e. the full state
is ``x = x0 ⊕ δx`` with ``q = q0 ⊗ small_rotation_quat(δθ)``. The battery's
charge state is left out (held at its trim value): on an ideal supply it is an
uncontrollable integrator, on the LiPo a barely controllable slow mode, either
of which would spoil controllability tests and LQR.

``inputs="actuators"`` uses the airframe's own inputs (rotor speed commands
or throttles, then servo commands); ``inputs="wrench"`` is the decoupled
input of the papers: total thrust ``T`` (N, along body −z) and body moments
``L, M, N`` (N·m) acting on the rigid body alone (no rotors, no servos).

The Jacobians are numerical (the derivative is numba-compiled float64, so
complex-step is not available): a second-order central difference
(``method="central"``) or a fourth-order five-point stencil
(``method="five-point"``); :func:`jacobian_agreement` compares the two.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import matrix_balance, schur, solve_sylvester

from copterlab.aero import A_BODY_CD
from copterlab.airframe.model import (
    IDX_OMEGA,
    IDX_POS,
    IDX_QUAT,
    IDX_ROTOR,
    IDX_VEL,
    Airframe,
)
from copterlab.dynamics import (
    MOTOR_LAG,
    P_DRAG_QUAD,
    P_GLOBAL_SIZE,
    P_INERTIA_INV,
    P_MASS,
    P_MOTOR_KIND,
    R_B,
    R_J,
    R_K,
    ROTOR_STRIDE,
    aero_base,
    derivative,
    pack_params,
)
from copterlab.errors import InputError
from copterlab.frames import (
    quat_conj,
    quat_error_vec,
    quat_mul,
    quat_to_euler,
    quat_to_rotmat,
    small_rotation_quat,
)
from copterlab.units import G0

INPUT_KINDS = ("actuators", "wrench")
METHODS = ("central", "five-point")
DEFAULT_OUTPUTS = ("z", "roll", "pitch", "yaw")
ATT_NAMES = ("att_x_rad", "att_y_rad", "att_z_rad")
WRENCH_INPUT_NAMES = ("thrust_n", "moment_x_n_m", "moment_y_n_m", "moment_z_n_m")
RIGID_STATE_NAMES = (
    "pos_n_m", "pos_e_m", "pos_d_m",
    "vel_n_m_s", "vel_e_m_s", "vel_d_m_s",
    "q_w", "q_x", "q_y", "q_z",
    "p_rad_s", "q_rad_s", "r_rad_s",
)

# Relative step of each method, times the variable's scale: the step that
# balances truncation against rounding, eps^(1/3) and eps^(1/5).
_EPS = np.finfo(float).eps
_REL_STEP = {"central": _EPS ** (1.0 / 3.0), "five-point": _EPS ** (1.0 / 5.0)}

# Eigenvalues this close (relative) are one cluster: a defective eigenvalue of
# multiplicity k (the integrator chains at s = 0) is computed only to ~eps^(1/k).
_CLUSTER_RTOL = 1e-3

# Transfer-function coefficients below this fraction of the polynomial's largest
# one are rounding residue of ss2tf (exact zeros, e.g. the integrators at s = 0).
_POLY_RTOL = 1e-12

# Named outputs besides any state name: (description, function of the full state).
_ALIASES: dict[str, tuple[str, Callable[[np.ndarray], float]]] = {
    "z": ("altitude −pos_d, m (positive up)", lambda x: -x[IDX_POS + 2]),
    "altitude": ("altitude −pos_d, m (positive up)", lambda x: -x[IDX_POS + 2]),
    "x": ("north position, m", lambda x: x[IDX_POS]),
    "north": ("north position, m", lambda x: x[IDX_POS]),
    "y": ("east position, m", lambda x: x[IDX_POS + 1]),
    "east": ("east position, m", lambda x: x[IDX_POS + 1]),
    "vx": ("north velocity, m/s", lambda x: x[IDX_VEL]),
    "vy": ("east velocity, m/s", lambda x: x[IDX_VEL + 1]),
    "vz": ("climb rate −vel_d, m/s (positive up, = dz/dt)", lambda x: -x[IDX_VEL + 2]),
    "roll": ("ZYX Euler roll φ, rad", lambda x: quat_to_euler(x[IDX_QUAT : IDX_QUAT + 4])[0]),
    "pitch": ("ZYX Euler pitch θ, rad", lambda x: quat_to_euler(x[IDX_QUAT : IDX_QUAT + 4])[1]),
    "yaw": ("ZYX Euler yaw ψ, rad", lambda x: quat_to_euler(x[IDX_QUAT : IDX_QUAT + 4])[2]),
    "p": ("body roll rate, rad/s", lambda x: x[IDX_OMEGA]),
    "q": ("body pitch rate, rad/s", lambda x: x[IDX_OMEGA + 1]),
    "r": ("body yaw rate, rad/s", lambda x: x[IDX_OMEGA + 2]),
}


# ---------------------------------------------------------------------------
# the error-state plant
@dataclass
class _Plant:
    """f(δx, δu) -> dδx/dt on the error state, and the map δx -> full state."""

    P: np.ndarray
    x0: np.ndarray  # airframe-shaped full state the derivative reads
    u0: np.ndarray  # nominal input of the error system
    u_air0: np.ndarray  # airframe input vector held (wrench: zeros)
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    full_state_names: tuple[str, ...]  # names accepted as outputs (full nonlinear state)
    x_scale: np.ndarray
    u_scale: np.ndarray
    n_tail: int  # rotor + servo states after the rigid body
    wrench: bool

    @property
    def nx(self) -> int:
        return 12 + self.n_tail

    def compose(self, dx: np.ndarray) -> np.ndarray:
        """Full state x0 ⊕ δx (the energy state, if any, stays at the trim value)."""
        x = self.x0.copy()
        x[IDX_POS : IDX_POS + 6] += dx[0:6]
        x[IDX_QUAT : IDX_QUAT + 4] = quat_mul(self.x0[IDX_QUAT : IDX_QUAT + 4],
                                              small_rotation_quat(dx[6:9]))
        x[IDX_OMEGA : IDX_OMEGA + 3] += dx[9:12]
        x[IDX_ROTOR : IDX_ROTOR + self.n_tail] += dx[12:]
        return x

    def error_of(self, x: np.ndarray) -> np.ndarray:
        """δx of a full state x (inverse of :meth:`compose`); works on (n, n_x) arrays."""
        X = np.atleast_2d(x)
        q0 = self.x0[IDX_QUAT : IDX_QUAT + 4]
        out = np.empty((X.shape[0], self.nx))
        out[:, 0:6] = X[:, IDX_POS : IDX_POS + 6] - self.x0[IDX_POS : IDX_POS + 6]
        for k in range(X.shape[0]):
            out[k, 6:9] = quat_error_vec(q0, np.ascontiguousarray(X[k, IDX_QUAT : IDX_QUAT + 4]))
        out[:, 9:12] = X[:, IDX_OMEGA : IDX_OMEGA + 3] - self.x0[IDX_OMEGA : IDX_OMEGA + 3]
        out[:, 12:] = (X[:, IDX_ROTOR : IDX_ROTOR + self.n_tail]
                       - self.x0[IDX_ROTOR : IDX_ROTOR + self.n_tail])
        return out if np.ndim(x) == 2 else out[0]

    def f(self, z: np.ndarray) -> np.ndarray:
        """dδx/dt at z = (δx, δu)."""
        nx = self.nx
        dx, du = z[:nx], z[nx:]
        x = self.compose(dx)
        if self.wrench:
            xd = derivative(0.0, x, self.u_air0, self.P)
            T, L, M, N = self.u0 + du
            R = quat_to_rotmat(x[IDX_QUAT : IDX_QUAT + 4])
            m = self.P[P_MASS]
            xd[IDX_VEL : IDX_VEL + 3] += R[:, 2] * (-T / m)
            Iinv = self.P[P_INERTIA_INV : P_INERTIA_INV + 9].reshape(3, 3)
            xd[IDX_OMEGA : IDX_OMEGA + 3] += Iinv @ np.array([L, M, N])
        else:
            xd = derivative(0.0, x, self.u0 + du, self.P)
        out = np.empty(nx)
        out[0:6] = xd[IDX_POS : IDX_POS + 6]
        # δθ = 2·vec(q0⁻¹ ⊗ q) with q0 constant, so dδθ/dt = 2·vec(q0⁻¹ ⊗ q̇) exactly.
        out[6:9] = 2.0 * quat_mul(quat_conj(self.x0[IDX_QUAT : IDX_QUAT + 4]),
                                  xd[IDX_QUAT : IDX_QUAT + 4])[1:]
        out[9:12] = xd[IDX_OMEGA : IDX_OMEGA + 3]
        out[12:] = xd[IDX_ROTOR : IDX_ROTOR + self.n_tail]
        return out

    def output_fn(self, name: str) -> Callable[[np.ndarray], float]:
        """y = h(z) for one named output (a function of the state only)."""
        nx = self.nx
        if name in _ALIASES:
            g = _ALIASES[name][1]
            return lambda z: float(g(self.compose(z[:nx])))
        if name in ATT_NAMES:
            k = ATT_NAMES.index(name)
            return lambda z: float(z[6 + k])
        if name in self.full_state_names:
            k = self.full_state_names.index(name)
            return lambda z: float(self.compose(z[:nx])[k])
        raise InputError(f"outputs: unknown output {name!r}; known: "
                         f"{', '.join(self.output_catalogue())}")

    def output_catalogue(self) -> tuple[str, ...]:
        names = list(_ALIASES) + list(ATT_NAMES) + list(self.full_state_names)
        return tuple(dict.fromkeys(names))


def _check_kind(inputs: str) -> None:
    if inputs not in INPUT_KINDS:
        raise InputError(f"inputs: must be one of {', '.join(INPUT_KINDS)}, got {inputs!r}")


def _plant(airframe: Airframe, inputs: str, trim, drag: bool,
           ideal_supply_v: float | None) -> tuple[_Plant, object]:
    _check_kind(inputs)
    nr, ns = airframe.n_rotors, airframe.n_servos
    in_ground = trim is not None and getattr(trim, "altitude_m", None) is not None
    P = pack_params(airframe, contact=False, drag=drag, ideal_supply_v=ideal_supply_v,
                    ground_effect=in_ground)
    # At hover the air-relative velocity is zero, where c₂|v|v has zero slope but is not
    # twice differentiable: a finite difference would see an O(h) error there, so the
    # quadratic drag (which contributes exactly nothing to the Jacobian) is switched off,
    # and so is the aero model's body drag |v| c_D v, for the same reason.
    P[P_DRAG_QUAD : P_DRAG_QUAD + 3] = 0.0
    P[aero_base(P) + A_BODY_CD : aero_base(P) + A_BODY_CD + 3] = 0.0
    err_names = (RIGID_STATE_NAMES[:6] + ATT_NAMES + RIGID_STATE_NAMES[10:13])
    rigid_scale = np.ones(12)
    if inputs == "wrench":
        if trim is not None:
            raise InputError("trim: not used with inputs='wrench' (the rigid body hovers "
                             "level with thrust m·g and zero moments)")
        # The rigid body alone: rotors contribute no thrust, torque or momentum.
        for i in range(nr):
            o = P_GLOBAL_SIZE + i * ROTOR_STRIDE
            P[o + R_K] = 0.0
            P[o + R_B] = 0.0
            P[o + R_J] = 0.0
        P[P_MOTOR_KIND] = MOTOR_LAG
        x0 = np.zeros(airframe.n_states)
        x0[IDX_POS + 2] = -1.0
        x0[IDX_QUAT] = 1.0
        weight = airframe.mass_kg * G0
        u0 = np.array([weight, 0.0, 0.0, 0.0])
        plant = _Plant(P=P, x0=x0, u0=u0, u_air0=np.zeros(airframe.n_inputs),
                       state_names=err_names, input_names=WRENCH_INPUT_NAMES,
                       full_state_names=RIGID_STATE_NAMES, x_scale=rigid_scale,
                       u_scale=np.array([weight, 1.0, 1.0, 1.0]), n_tail=0, wrench=True)
        return plant, None
    if trim is None:
        from copterlab.trim import hover_trim

        trim = hover_trim(airframe, ideal_supply_v=ideal_supply_v)
    x0 = np.asarray(trim.state(), dtype=float)
    u0 = np.asarray(trim.inputs, dtype=float).copy()
    if x0.shape != (airframe.n_states,) or u0.shape != (airframe.n_inputs,):
        raise InputError(f"trim: does not match airframe {airframe.name} "
                         f"({airframe.n_states} states, {airframe.n_inputs} inputs)")
    names = err_names + airframe.state_names[IDX_ROTOR : IDX_ROTOR + nr + ns]
    x_scale = np.concatenate([rigid_scale,
                              np.maximum(1.0, np.abs(x0[IDX_ROTOR : IDX_ROTOR + nr])),
                              np.ones(ns)])
    plant = _Plant(P=P, x0=x0, u0=u0, u_air0=u0, state_names=names,
                   input_names=airframe.input_names, full_state_names=airframe.state_names,
                   x_scale=x_scale, u_scale=np.maximum(1.0, np.abs(u0)), n_tail=nr + ns,
                   wrench=False)
    return plant, trim


def _jacobian(f: Callable[[np.ndarray], np.ndarray], z0: np.ndarray, scale: np.ndarray,
              method: str) -> np.ndarray:
    """∂f/∂z at z0, column by column, with the step rel_step·scale[j]."""
    f0 = np.atleast_1d(f(z0))
    J = np.empty((f0.size, z0.size))
    for j in range(z0.size):
        h = _REL_STEP[method] * scale[j]
        e = np.zeros_like(z0)
        e[j] = h
        if method == "central":
            J[:, j] = (np.atleast_1d(f(z0 + e)) - np.atleast_1d(f(z0 - e))) / (2.0 * h)
        else:
            J[:, j] = (-np.atleast_1d(f(z0 + 2 * e)) + 8.0 * np.atleast_1d(f(z0 + e))
                       - 8.0 * np.atleast_1d(f(z0 - e)) + np.atleast_1d(f(z0 - 2 * e))) / (12 * h)
    return J


def available_outputs(airframe: Airframe, *, inputs: str = "actuators") -> tuple[str, ...]:
    """Every output name :func:`linearize` accepts for ``airframe`` and ``inputs``."""
    _check_kind(inputs)
    full = RIGID_STATE_NAMES if inputs == "wrench" else airframe.state_names
    return tuple(dict.fromkeys(list(_ALIASES) + list(ATT_NAMES) + list(full)))


def _normalise_outputs(outputs: str | Sequence[str]) -> tuple[str, ...]:
    if isinstance(outputs, str):
        outputs = [s.strip() for s in outputs.split(",")]
    names = tuple(outputs)
    if not names or any(not n for n in names):
        raise InputError("outputs: give one or more output names, e.g. z,roll,pitch,yaw")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"outputs: each output once, repeated: {', '.join(dup)}")
    return names


# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Mode:
    """One eigenvalue of A (one per complex-conjugate pair, Im ≥ 0)."""

    eigenvalue: complex
    frequency_rad_s: float  # natural frequency |λ|
    damping: float  # −Re λ / |λ| (nan for λ = 0)
    dominant_states: tuple[str, ...]  # largest participation (spectral projector diagonal)

    def to_dict(self) -> dict:
        """The mode as a JSON-ready dict: eigenvalue as [re, im] (1/s), natural frequency
        (rad/s), damping ratio (None for λ = 0) and dominant states."""
        return {"eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag],
                "frequency_rad_s": self.frequency_rad_s,
                "damping": None if math.isnan(self.damping) else self.damping,
                "dominant_states": list(self.dominant_states)}


# The stability derivatives a hover linearization names (Padfield's notation, per unit
# mass or inertia, body axes u v w = FRD velocity, p q r body rates): (name, the row's
# quantity, the column's, unit, meaning). Force rows are the body accelerations u̇ v̇ ẇ;
# moment rows the angular accelerations ṗ q̇ ṙ.
STABILITY_DERIVATIVES = (
    ("X_u", "u", "u", "1/s", "surge damping (rotor H-force and body drag)"),
    ("Y_v", "v", "v", "1/s", "sway damping"),
    ("Z_w", "w", "w", "1/s", "heave damping (the rotors' inflow change, body drag)"),
    ("X_w", "u", "w", "1/s", "surge from heave"),
    ("Z_u", "w", "u", "1/s", "heave from surge (translational lift)"),
    ("M_u", "q", "u", "rad/(m·s)", "pitch speed stability (flapping and H-force at the hubs)"),
    ("L_v", "p", "v", "rad/(m·s)", "roll speed stability (dihedral effect)"),
    ("N_w", "r", "w", "rad/(m·s)", "yaw from heave (the rotors' torque change)"),
    ("L_p", "p", "p", "1/s", "roll damping"),
    ("M_q", "q", "q", "1/s", "pitch damping"),
    ("N_r", "r", "r", "1/s", "yaw damping"),
)
_BODY_ROW = {"u": ("vel", 0), "v": ("vel", 1), "w": ("vel", 2),
             "p": ("rate", 0), "q": ("rate", 1), "r": ("rate", 2)}


@dataclass(frozen=True, eq=False)
class LinearModel:
    """δẋ = A δx + B δu, δy = C δx + D δu about the trim ``x0``, ``u0`` (output ``y0``).

    ``x0`` is the full nonlinear state at the linearisation point (the airframe's
    state layout; with ``inputs="wrench"`` the 13 rigid-body states), altitude 1 m.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    x0: np.ndarray
    u0: np.ndarray
    y0: np.ndarray
    airframe_name: str = ""
    inputs: str = "actuators"
    method: str = "central"
    drag: bool = True
    _plant: _Plant | None = field(default=None, repr=False)

    # --- python-control export -------------------------------------------------
    def to_statespace(self):
        """The model as a ``control.StateSpace`` with named states, inputs and outputs."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names),
                          name=self.airframe_name or None)

    def measured(self, SP: np.ndarray):
        """The model as the flight board's estimate sees it: a discrete-time
        ``control.StateSpace`` at the physics step ``SP[SP_DT]`` — the plant sampled
        with a zero-order hold on its inputs, each output followed by the sensor chain
        (:func:`sensor_chain_tf`: the IMU's low-pass filter and its sample hold).

        The estimators add no delay of their own (docs/sensors.md, "The margins with a
        board"): above their fusion bandwidth every estimated state moves with the IMU
        samples that propagate it, so one chain serves every output. ``SP``: a packed
        sensor suite (:func:`copterlab.sensors.pack_sensors`)."""
        import control

        chain = sensor_chain_tf(SP)
        G = control.sample_system(self.to_statespace(), chain.dt, method="zoh")
        n = len(self.output_names)
        H = control.append(*[control.tf2ss(chain) for _ in range(n)])
        out = control.series(G, H)
        return control.ss(out.A, out.B, out.C, out.D, chain.dt,
                          inputs=list(self.input_names), outputs=list(self.output_names),
                          name=f"{self.airframe_name or 'model'} (measured)")

    def transfer_functions(self, *, minimal: bool = True, tol: float = 1e-9):
        """The transfer matrix G(s) = C (sI − A)⁻¹ B + D as a (MIMO) ``control.TransferFunction``.

        With ``minimal`` each channel is first reduced to its minimal realisation
        (orthogonal staircase, relative rank tolerance ``tol``), so the uncontrollable
        and unobservable modes cancel exactly instead of leaving nearly cancelling
        pole-zero pairs (the integrator clusters at s = 0 cannot be cancelled
        reliably from polynomial roots).
        """
        import control
        from scipy.signal import ss2tf

        A, B, C, D, _ = _balanced(self.A, self.B, self.C, self.D)
        ny, nu = C.shape[0], B.shape[1]
        num = [[None] * nu for _ in range(ny)]
        den = [[None] * nu for _ in range(ny)]
        for i in range(ny):
            for j in range(nu):
                a, b, c = A, B[:, [j]], C[[i], :]
                if minimal:
                    a, b, c = minimal_realization(a, b, c, tol)
                if a.shape[0] == 0:
                    num[i][j], den[i][j] = np.array([D[i, j]]), np.array([1.0])
                    continue
                n_ij, d_ij = ss2tf(a, b, c, D[[i], :][:, [j]])
                n_ij, d_ij = np.atleast_2d(n_ij)[0], np.asarray(d_ij, dtype=float)
                # ss2tf leaves rounding-level coefficients (~1e-16 of the largest)
                # where the exact polynomial has zeros: drop them
                n_ij[np.abs(n_ij) < _POLY_RTOL * np.abs(n_ij).max(initial=0.0)] = 0.0
                d_ij[np.abs(d_ij) < _POLY_RTOL * np.abs(d_ij).max()] = 0.0
                n_ij = np.trim_zeros(n_ij, "f")
                num[i][j] = n_ij if n_ij.size else np.array([0.0])
                den[i][j] = d_ij
        return control.tf(num, den, inputs=list(self.input_names),
                          outputs=list(self.output_names))

    # --- analysis -----------------------------------------------------------------
    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A, sorted by real part then imaginary part; those below
        1e-12·‖A‖₁ in magnitude (rounding around the integrators) are reported as 0."""
        ev = np.linalg.eigvals(self.A)
        ev[np.abs(ev) <= 1e-12 * max(1.0, float(np.linalg.norm(self.A, 1)))] = 0.0
        return ev[np.lexsort((ev.imag, ev.real))]

    def modes(self, *, n_dominant: int = 6) -> list[Mode]:
        """Eigenvalues (one per complex-conjugate pair) with natural frequency, damping
        and the states that take part most: the diagonal of the spectral projector of
        the eigenvalue's cluster (participation factors |v_k w_k| for a simple
        eigenvalue; the projector also handles the defective integrator cluster at
        s = 0), largest first, at least 10 % of the largest."""
        ev = self.eigenvalues
        part_of: dict[complex, np.ndarray] = {}
        out = []
        for lam in ev:
            lam = complex(lam)
            if lam.imag < 0 and np.any(np.abs(ev - lam.conjugate()) < 1e-12 * (1 + abs(lam))):
                continue
            key = next((c for c in part_of
                        if abs(c - lam) <= _CLUSTER_RTOL * (1 + abs(c))), None)
            if key is None:
                key = lam
                part_of[key] = _participation(self.A, lam)
            part = part_of[key]
            idx = [i for i in np.argsort(-part, kind="stable") if part[i] >= 0.1][:n_dominant]
            wn = abs(lam)
            out.append(Mode(lam, float(wn), float(-lam.real / wn) if wn > 0 else math.nan,
                            tuple(self.state_names[i] for i in idx)))
        return out

    def controllability(self, *, tol: float = 1e-8) -> dict:
        """PBH test on the balanced system, and the rank of the controllability matrix.

        PBH: rank [A − λI, B] = n at every eigenvalue cluster λ (σ_min above
        ``tol``·‖[A, B]‖₂, B's columns at unit norm). Kalman: rank of ``control.ctrb``
        of (A/‖A‖, B) with numpy's tolerance (n·eps·σ_max); the wide spread of A's
        time scales (1/τ_motor against drag and integrators) defeats it, so both are
        reported and PBH is the answer.
        """
        import control

        A, B, _, _, _ = _balanced(self.A, self.B, self.C, self.D)
        bad, smin = _pbh(A, B, tol)
        # ctrb of A/‖A‖ spans the same space and keeps A^k B from overflowing the scale
        wc = control.ctrb(A / max(np.linalg.norm(A, 2), 1e-300), B)
        rank = int(np.linalg.matrix_rank(wc))
        return {"controllable": not bad, "uncontrollable_eigenvalues": bad,
                "pbh_min_sigma": smin, "ctrb_rank": rank, "n_states": self.A.shape[0],
                "ctrb_full_rank": rank == self.A.shape[0]}

    def observability(self, *, tol: float = 1e-8) -> dict:
        """The dual of :meth:`controllability` for (A, C)."""
        import control

        A, _, C, _, _ = _balanced(self.A, self.B, self.C, self.D)
        bad, smin = _pbh(A.T, C.T, tol)
        wo = control.obsv(A / max(np.linalg.norm(A, 2), 1e-300), C)
        rank = int(np.linalg.matrix_rank(wo))
        return {"observable": not bad, "unobservable_eigenvalues": bad,
                "pbh_min_sigma": smin, "obsv_rank": rank, "n_states": self.A.shape[0],
                "obsv_full_rank": rank == self.A.shape[0]}

    @property
    def is_controllable(self) -> bool:
        """PBH controllability (see :meth:`controllability`)."""
        return self.controllability()["controllable"]

    @property
    def is_observable(self) -> bool:
        """PBH observability from the chosen outputs (see :meth:`observability`)."""
        return self.observability()["observable"]

    # --- conversions ----------------------------------------------------------------
    def compose(self, dx: np.ndarray) -> np.ndarray:
        """Full nonlinear state x0 ⊕ δx (airframe layout)."""
        return self._plant.compose(np.asarray(dx, dtype=float))

    def error_of(self, x: np.ndarray) -> np.ndarray:
        """Error state δx of full state(s) x, shape (n_x,) or (n_samples, n_x)."""
        return self._plant.error_of(np.asarray(x, dtype=float))

    def stability_derivatives(self) -> dict[str, dict]:
        """The aerodynamic (stability) derivatives of :data:`STABILITY_DERIVATIVES` read
        from A in body axes: name → {"value", "unit", "meaning"}. The velocity block of A
        is in NED; at the trim's attitude R (body → NED) the body one is Rᵀ A_vv R, and a
        rate row's velocity columns are A_ωv R. Rotor speeds are states, so each is the
        derivative at fixed rotor speed (the rotors' own lag is their own modes)."""
        names = list(self.state_names)
        iv = [names.index(n) for n in ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")]
        iw = [names.index(n) for n in ("p_rad_s", "q_rad_s", "r_rad_s")]
        from copterlab.frames import quat_to_rotmat

        R = quat_to_rotmat(np.asarray(self.x0[6:10], dtype=float))
        A = self.A
        rows = {"vel": R.T @ A[np.ix_(iv, iv)] @ R, "rate": A[np.ix_(iw, iv)] @ R}
        rate_rate = A[np.ix_(iw, iw)]
        tiny = _ROUNDOFF * max(1.0, float(np.abs(A).max()))  # symmetry's exact zeros
        out = {}
        for name, row, col, unit, meaning in STABILITY_DERIVATIVES:
            kind, i = _BODY_ROW[row]
            ckind, j = _BODY_ROW[col]
            value = float(rate_rate[i, j] if ckind == "rate" else rows[kind][i, j])
            out[name] = {"value": 0.0 if abs(value) < tiny else value, "unit": unit,
                         "meaning": meaning}
        return out

    def to_dict(self) -> dict:
        """The model as a JSON-ready dict: A, B, C, D, the operating point (x0, u0, y0)
        and the names, eigenvalues and modes, the controllability and observability
        tests, and the stability derivatives."""
        ctrb = self.controllability()
        obsv = self.observability()
        return {
            "airframe": self.airframe_name,
            "inputs": self.inputs,
            "method": self.method,
            "drag": self.drag,
            "state_names": list(self.state_names),
            "input_names": list(self.input_names),
            "output_names": list(self.output_names),
            "A": self.A.tolist(), "B": self.B.tolist(),
            "C": self.C.tolist(), "D": self.D.tolist(),
            "x0": self.x0.tolist(), "u0": self.u0.tolist(), "y0": self.y0.tolist(),
            "eigenvalues": [[float(v.real), float(v.imag)] for v in self.eigenvalues],
            "modes": [m.to_dict() for m in self.modes()],
            "controllable": ctrb["controllable"],
            "uncontrollable_eigenvalues": [[v.real, v.imag]
                                           for v in ctrb["uncontrollable_eigenvalues"]],
            "ctrb_rank": ctrb["ctrb_rank"],
            "observable": obsv["observable"],
            "unobservable_eigenvalues": [[v.real, v.imag]
                                         for v in obsv["unobservable_eigenvalues"]],
            "obsv_rank": obsv["obsv_rank"],
            "stability_derivatives": self.stability_derivatives(),
        }


# ---------------------------------------------------------------------------
_ROUNDOFF = 1e3 * np.finfo(float).eps  # of a matrix's largest entry


def _without_roundoff(M: np.ndarray) -> np.ndarray:
    """``M`` with the entries below _ROUNDOFF of its largest set to 0: products of exact
    zeros and round-off in the Jacobian (1e-29 … 1e-81 where a coupling is structurally
    absent) that the balancing would otherwise scale up to order one."""
    m = float(np.abs(M).max()) if M.size else 0.0
    return np.where(np.abs(M) <= _ROUNDOFF * m, 0.0, M)


def _balanced(A, B, C, D):
    """Permutation and diagonal similarity T⁻¹AT, T⁻¹B, CT (scipy matrix_balance, with the
    permutation so a zero column such as the yaw angle's is isolated rather than scaled
    without bound), of A and B cleared of round-off (:func:`_without_roundoff`): changes
    no rank, eigenvalue or transfer function beyond round-off. Without the clearing, a
    structural zero computed as 1e-37 on one machine and 0 on another balanced into a
    different, rank-deficient matrix (quad-x-f450's PBH σ 2e-17 instead of 1e-4)."""
    A = _without_roundoff(A)
    B = _without_roundoff(B)
    Ab, T = matrix_balance(A, permute=True, separate=False)
    return Ab, np.linalg.solve(T, B), C @ T, D, T


def _clusters(ev: np.ndarray, rtol: float = _CLUSTER_RTOL) -> list[complex]:
    """Means of groups of nearly equal eigenvalues: a defective eigenvalue of
    multiplicity k is computed only to ~eps^(1/k), but the cluster mean is accurate."""
    left = list(ev)
    out = []
    while left:
        lam = left.pop(0)
        grp = [lam] + [v for v in left if abs(v - lam) <= rtol * (1 + abs(lam))]
        left = [v for v in left if abs(v - lam) > rtol * (1 + abs(lam))]
        out.append(complex(np.mean(grp)))
    return out


def _participation(A: np.ndarray, lam: complex) -> np.ndarray:
    """|diag| of the spectral projector onto the eigenvalues of A near ``lam``, scaled
    to a largest entry of 1. Reordered complex Schur form A = Z T Zᴴ with the cluster
    in T11, then T11 X − X T22 = −T12 splits it off: P = Z [[I, −X], [0, 0]] Zᴴ."""
    n = A.shape[0]

    def near(z: complex) -> bool:
        return abs(z - lam) <= _CLUSTER_RTOL * (1 + abs(lam))

    T, Z, k = schur(A.astype(complex), output="complex", sort=near)
    if k == 0:
        return np.zeros(n)
    if k < n:
        X = solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])
        Pm = Z[:, :k] @ (Z[:, :k].conj().T - X @ Z[:, k:].conj().T)
    else:
        Pm = np.eye(n)
    d = np.abs(np.diag(Pm))
    return d / max(d.max(), 1e-300)


def _pbh(A: np.ndarray, B: np.ndarray, tol: float) -> tuple[list[complex], float]:
    """Eigenvalue clusters λ of A where [A − λI, B] loses rank: σ_min ≤ tol·‖[A, B]‖₂
    with B's columns at unit norm. Returns them and the smallest σ_min/‖[A, B]‖₂ met."""
    n = A.shape[0]
    if n == 0:
        return [], math.inf
    Bn = B / np.maximum(np.linalg.norm(B, axis=0), 1e-300)
    scale = max(float(np.linalg.norm(np.hstack([A, Bn]), 2)), 1e-300)
    bad = []
    smin_all = math.inf
    for lam in _clusters(np.linalg.eigvals(A)):
        M = np.hstack([A - lam * np.eye(n), Bn])
        s = float(np.linalg.svd(M, compute_uv=False)[-1]) / scale
        smin_all = min(smin_all, s)
        if s <= tol:
            bad.append(lam)
    return bad, smin_all


def _reachable_basis(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of the controllable subspace (Krylov with re-orthogonalisation)."""
    n = A.shape[0]
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), 1e-300)
    Q = np.zeros((n, 0))
    W = B
    while Q.shape[1] < n:
        W = W - Q @ (Q.T @ W)
        W = W - Q @ (Q.T @ W)
        if W.size == 0:
            break
        U, s, _ = np.linalg.svd(W, full_matrices=False)
        r = int(np.sum(s > tol * scale))
        if r == 0:
            break
        new = U[:, :r]
        Q = np.hstack([Q, new])
        W = A @ new
    return Q


def minimal_realization(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float):
    """Minimal realisation of (A, B, C): controllable part, then its observable part."""
    Q = _reachable_basis(A, B, tol)
    A1, B1, C1 = Q.T @ A @ Q, Q.T @ B, C @ Q
    Qo = _reachable_basis(A1.T, C1.T, tol)
    return Qo.T @ A1 @ Qo, Qo.T @ B1, C1 @ Qo


# ---------------------------------------------------------------------------
def linearize(
    airframe: Airframe,
    *,
    trim=None,
    outputs: str | Sequence[str] = DEFAULT_OUTPUTS,
    inputs: str = "actuators",
    method: str = "central",
    drag: bool = True,
    ideal_supply_v: float | None = None,
) -> LinearModel:
    """Linearise ``airframe`` at hover on the error state (module docstring).

    ``trim``: a :class:`copterlab.trim.TrimResult` (default: ``hover_trim``); not
    used with ``inputs="wrench"``, whose rigid body hovers level with thrust m·g.
    ``outputs``: names from :func:`available_outputs` (aliases z = altitude up,
    x/north, y/east, vx, vy, vz = climb rate, roll/pitch/yaw = ZYX Euler angles of
    q0 ⊗ δq, p, q, r; any error-state or full-state name). Ground contact is off,
    body drag on unless ``drag=False``; ``ideal_supply_v`` flies a propulsion
    airframe on a constant-voltage supply.
    """
    if method not in METHODS:
        raise InputError(f"method: must be one of {', '.join(METHODS)}, got {method!r}")
    names = _normalise_outputs(outputs)
    plant, trim = _plant(airframe, inputs, trim, drag, ideal_supply_v)
    hs = [plant.output_fn(n) for n in names]  # raises on unknown names before any work
    nx, nu = plant.nx, plant.u0.size
    z0 = np.zeros(nx + nu)
    scale = np.concatenate([plant.x_scale, plant.u_scale])
    J = _jacobian(plant.f, z0, scale, method)
    H = _jacobian(lambda z: np.array([h(z) for h in hs]), z0, scale, method)
    y0 = np.array([h(z0) for h in hs])
    x0 = plant.x0[: len(RIGID_STATE_NAMES)].copy() if plant.wrench else plant.x0.copy()
    return LinearModel(
        A=J[:, :nx], B=J[:, nx:], C=H[:, :nx], D=H[:, nx:],
        state_names=plant.state_names, input_names=tuple(plant.input_names),
        output_names=names, x0=x0, u0=plant.u0.copy(), y0=y0,
        airframe_name=airframe.name, inputs=inputs, method=method, drag=drag, _plant=plant)


def jacobian_agreement(airframe: Airframe, **kwargs) -> dict:
    """Linearise with both methods and compare A, B, C.

    Returns, per matrix, the largest entry difference relative to the matrix's
    largest entry (``*_rel_max``) and the largest entry-wise relative difference
    over entries above 1e-6 of the largest (``*_rel_entry``).
    """
    kwargs.pop("method", None)
    if kwargs.get("inputs", "actuators") == "actuators" and kwargs.get("trim") is None:
        from copterlab.trim import hover_trim

        kwargs["trim"] = hover_trim(airframe, ideal_supply_v=kwargs.get("ideal_supply_v"))
    a = linearize(airframe, method="central", **kwargs)
    b = linearize(airframe, method="five-point", **kwargs)
    out = {}
    for key in ("A", "B", "C"):
        m1, m2 = getattr(a, key), getattr(b, key)
        big = max(np.abs(m2).max(), 1e-300)
        diff = np.abs(m1 - m2)
        sel = np.abs(m2) > 1e-6 * big
        out[f"{key}_rel_max"] = float(diff.max() / big)
        out[f"{key}_rel_entry"] = float((diff[sel] / np.abs(m2[sel])).max()) if sel.any() else 0.0
    return out


def to_iosystem(airframe: Airframe, **pack_kwargs):
    """The airframe's full nonlinear model as a ``control.NonlinearIOSystem``.

    States, inputs and outputs (= the full state) carry the airframe's names;
    the update function is :func:`copterlab.dynamics.derivative` itself, so
    python-control simulates exactly the model copterlab integrates.
    ``pack_kwargs`` go to :func:`copterlab.dynamics.pack_params`.
    """
    import control

    P = pack_params(airframe, **pack_kwargs)

    def updfcn(t, x, u, params):
        return derivative(float(t), np.asarray(x, dtype=float), np.asarray(u, dtype=float), P)

    return control.NonlinearIOSystem(
        updfcn, None, inputs=list(airframe.input_names), outputs=list(airframe.state_names),
        states=list(airframe.state_names), name=airframe.name)


def imu_chain(SP: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The sensor chain's numbers in a packed sensor suite: the IMU low-pass filter's
    coefficients at the physics rate (numerator b, denominator a, in z⁻¹; a pass-through
    without an IMU or a filter), the mean delay of its sample hold in seconds
    ((f_phys/f_imu − 1)/2 physics steps) and the physics step ``dt`` (s)."""
    from copterlab.sensors.pack import SN_IMU, SP_DT, SP_LPF, SP_LPF_C, SP_ON, SP_RATIO

    dt = float(SP[SP_DT])
    on = SP[SP_ON + SN_IMU] > 0.0
    if on and int(SP[SP_LPF]) > 0:
        b0, b1, b2, a1, a2 = (float(v) for v in SP[SP_LPF_C : SP_LPF_C + 5])
        b, a = np.array([b0, b1, b2]), np.array([1.0, a1, a2])
    else:
        b, a = np.array([1.0]), np.array([1.0])
    ratio = float(SP[SP_RATIO + SN_IMU]) if on else 1.0
    return b, a, 0.5 * max(ratio - 1.0, 0.0) * dt, dt


def sensor_chain_tf(SP: np.ndarray):
    """The sensor chain (:func:`imu_chain`) as a discrete SISO ``control.TransferFunction``
    at the physics step: the IMU's filter times its sample hold's delay D = τ/dt steps,
    as a first-order Thiran all-pass (z⁻¹ + a)/(1 + a z⁻¹), a = (1 − D)/(1 + D), whose
    group delay at 0 Hz is D exactly (D is fractional: 0.75 steps for a 400 Hz IMU at
    1 kHz; D = 0 is 1)."""
    import control

    b, a, tau, dt = imu_chain(SP)
    D = tau / dt
    c = (1.0 - D) / (1.0 + D)
    # polynomials in z (numerator and denominator of equal degree: causal, proper)
    num = np.polymul(b, [c, 1.0]) if D > 0.0 else b
    den = np.polymul(a, [1.0, c]) if D > 0.0 else a
    return control.tf(num, den, dt)
