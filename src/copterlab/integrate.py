"""Time integration (layer 4): fixed-step RK4 (default) and a solve_ivp reference.

RK4 holds the input constant over a step (zero-order hold) and renormalises
the quaternion after each step; the quaternion's drift from unit norm is a
truncation error of the integrator, not of the model.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

from copterlab.airframe.model import IDX_QUAT
from copterlab.dynamics import derivative, derivative_into
from copterlab.jit import kernel

DEFAULT_DT = 1e-3  # 1 kHz physics


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def normalize_quat_inplace(x: np.ndarray) -> None:
    """Renormalise the quaternion part of state ``x`` to unit norm, in place."""
    n = 0.0
    for k in range(IDX_QUAT, IDX_QUAT + 4):
        n += x[k] * x[k]
    inv_n = 1.0 / np.sqrt(n)
    for k in range(IDX_QUAT, IDX_QUAT + 4):
        x[k] *= inv_n


@kernel(python=True)
def rk4_step(t: float, x: np.ndarray, u: np.ndarray, P: np.ndarray, dt: float,
             work: np.ndarray) -> None:
    """Advance ``x`` in place by one RK4 step; ``work`` is a (5, n_x) scratch array."""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    n = x.shape[0]
    derivative_into(t, x, u, P, k1)
    for i in range(n):
        xt[i] = x[i] + 0.5 * dt * k1[i]
    derivative_into(t + 0.5 * dt, xt, u, P, k2)
    for i in range(n):
        xt[i] = x[i] + 0.5 * dt * k2[i]
    derivative_into(t + 0.5 * dt, xt, u, P, k3)
    for i in range(n):
        xt[i] = x[i] + dt * k3[i]
    derivative_into(t + dt, xt, u, P, k4)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    normalize_quat_inplace(x)


STATUS_OK = 0
STATUS_NONFINITE = 1


@kernel
def _all_finite(x: np.ndarray) -> bool:
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def rk4_run(x0: np.ndarray, U: np.ndarray, P: np.ndarray, dt: float,
            log_every: int) -> tuple[np.ndarray, int, int]:
    """Integrate ``U.shape[0]`` steps with the input row k held over step k.

    Returns ``(X, n_logged, status)``: the states at t = 0, log_every·dt, ...
    (time first, initial state included, shape (n_steps // log_every + 1, n_x)),
    how many rows are valid, and STATUS_OK or STATUS_NONFINITE when the state
    stopped being finite (the run stops there; the last row is the bad state).
    """
    n_steps = U.shape[0]
    n_log = n_steps // log_every + 1
    X = np.empty((n_log, x0.shape[0]))
    x = x0.copy()
    work = np.empty((5, x0.shape[0]))
    X[0] = x
    j = 1
    for k in range(n_steps):
        rk4_step(k * dt, x, U[k], P, dt, work)
        if not _all_finite(x):
            X[j if j < n_log else n_log - 1] = x
            return X, min(j + 1, n_log), STATUS_NONFINITE
        if (k + 1) % log_every == 0:
            X[j] = x
            j += 1
    return X, j, STATUS_OK


def rk4_run_callable(x0: np.ndarray, u_fun: Callable[[float, np.ndarray], np.ndarray],
                     P: np.ndarray, dt: float, n_steps: int, log_every: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """RK4 with a Python input callback ``u(t, x)`` sampled at the start of each step.

    The slow path for user-written controllers; built-in ones run compiled.
    Returns (states, inputs) at the logged samples.
    """
    n_log = n_steps // log_every + 1
    X = np.empty((n_log, x0.shape[0]))
    x = np.array(x0, dtype=float)
    work = np.empty((5, x.shape[0]))
    u = np.asarray(u_fun(0.0, x.copy()), dtype=float)
    Ulog = np.empty((n_log, u.shape[0]))
    X[0] = x
    Ulog[0] = u
    j = 1
    for k in range(n_steps):
        if k > 0:
            u = np.asarray(u_fun(k * dt, x.copy()), dtype=float)
        rk4_step(k * dt, x, u, P, dt, work)
        if (k + 1) % log_every == 0:
            X[j] = x
            Ulog[j] = u
            j += 1
    return X, Ulog


def solve_ivp_reference(x0: np.ndarray, u_fun: Callable[[float], np.ndarray], P: np.ndarray,
                        t_eval: np.ndarray, *, method: str = "DOP853", rtol: float = 1e-12,
                        atol: float = 1e-12) -> np.ndarray:
    """Adaptive reference solution with inputs ``u(t)`` given as a smooth function of time.

    For validation (convergence order, conservation); returns states at
    ``t_eval``, time first. The quaternion is not renormalised here.
    """
    from scipy.integrate import solve_ivp  # imported here: only validation needs it

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return derivative(t, x, np.asarray(u_fun(t), dtype=float), P)

    sol = solve_ivp(f, (float(t_eval[0]), float(t_eval[-1])), np.asarray(x0, dtype=float),
                    method=method, rtol=rtol, atol=atol, t_eval=t_eval)
    if not sol.success:
        raise RuntimeError(f"solve_ivp reference failed: {sol.message}")
    return sol.y.T
