"""Rotations and quaternions: the one module that owns every conversion (layer 0).

Conventions (docs/conventions.md):

* quaternions are unit, scalar first ``(w, x, y, z)`` and rotate body vectors
  into the world frame: ``v_w = q ⊗ v_b ⊗ q*``;
* ``R_wb`` is the matching rotation matrix (``v_w = R_wb @ v_b``);
* Euler angles are ZYX (yaw ψ, then pitch θ, then roll φ), body→world:
  ``R_wb = Rz(ψ) @ Ry(θ) @ Rx(φ)``.

All functions are numba-compiled (``cache=True``, no fastmath) so the
simulation kernels can call them; they work unchanged with
``NUMBA_DISABLE_JIT=1``.

The ``*_scalar`` forms take and return plain floats (tuples): the per-step
kernels use them because a small array created inside a compiled loop is a
heap allocation (and a free) every call, which cost more than the arithmetic.
The array-returning functions are thin wrappers over them, so each
conversion still has one implementation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from copterlab.jit import kernel

# Below this |cos(pitch)| the ZYX decomposition is at gimbal lock: roll and yaw
# are not separable, so roll is set to zero and the whole heading goes to yaw.
_GIMBAL_EPS = 1e-9


@kernel
def quat_mul_scalar(p0: float, p1: float, p2: float, p3: float,
                    q0: float, q1: float, q2: float, q3: float
                    ) -> tuple[float, float, float, float]:
    """Hamilton product p ⊗ q (scalar first), as a 4-tuple."""
    return (p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
            p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0)


@njit(cache=True)
def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q (scalar first)."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = quat_mul_scalar(p[0], p[1], p[2], p[3],
                                                     q[0], q[1], q[2], q[3])
    return out


@njit(cache=True)
def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate q* of a quaternion (scalar first): the inverse rotation of a unit one."""
    out = np.empty(4)
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


@njit(cache=True)
def quat_normalize(q: np.ndarray) -> np.ndarray:
    """``q`` scaled to unit norm."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = np.empty(4)
    for i in range(4):
        out[i] = q[i] / n
    return out


@kernel
def quat_to_rotmat_scalar(w: float, x: float, y: float, z: float):
    """R_wb of a unit quaternion as a row-major 9-tuple (r00, r01, …, r22)."""
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@njit(cache=True)
def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """R_wb of a unit quaternion (body→world)."""
    r = quat_to_rotmat_scalar(q[0], q[1], q[2], q[3])
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = r[0], r[1], r[2]
    R[1, 0], R[1, 1], R[1, 2] = r[3], r[4], r[5]
    R[2, 0], R[2, 1], R[2, 2] = r[6], r[7], r[8]
    return R


@kernel
def rotmat_to_quat_scalar(r00: float, r01: float, r02: float, r10: float, r11: float,
                          r12: float, r20: float, r21: float, r22: float
                          ) -> tuple[float, float, float, float]:
    """Unit quaternion (w >= 0) of the rotation matrix with these entries (Shepperd)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q0 = 0.25 * s
        q1 = (r21 - r12) / s
        q2 = (r02 - r20) / s
        q3 = (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q0 = (r21 - r12) / s
        q1 = 0.25 * s
        q2 = (r01 + r10) / s
        q3 = (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q0 = (r02 - r20) / s
        q1 = (r01 + r10) / s
        q2 = 0.25 * s
        q3 = (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q0 = (r10 - r01) / s
        q1 = (r02 + r20) / s
        q2 = (r12 + r21) / s
        q3 = 0.25 * s
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    # renormalise (the same arithmetic as quat_normalize)
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return q0 / n, q1 / n, q2 / n, q3 / n


@njit(cache=True)
def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix R_wb (Shepperd's method)."""
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = rotmat_to_quat_scalar(R[0, 0], R[0, 1], R[0, 2], R[1, 0],
                                                   R[1, 1], R[1, 2], R[2, 0], R[2, 1],
                                                   R[2, 2])
    return q


@kernel
def euler_to_quat_scalar(roll: float, pitch: float, yaw: float
                         ) -> tuple[float, float, float, float]:
    """Quaternion of ZYX Euler angles (rad), as a 4-tuple."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@njit(cache=True)
def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of ZYX Euler angles (rad)."""
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = euler_to_quat_scalar(roll, pitch, yaw)
    return q


@kernel
def rotmat_to_euler_scalar(r00: float, r01: float, r10: float, r11: float, r20: float,
                           r21: float, r22: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in rad of R_wb given by the entries it needs;
    pitch in [-π/2, π/2]."""
    sp = -r20
    if sp > 1.0:
        sp = 1.0
    elif sp < -1.0:
        sp = -1.0
    cp = math.sqrt(r00 * r00 + r10 * r10)
    pitch = math.atan2(sp, cp)
    if cp > _GIMBAL_EPS:
        return math.atan2(r21, r22), pitch, math.atan2(r10, r00)
    return 0.0, pitch, math.atan2(-r01, r11)


@njit(cache=True)
def rotmat_to_euler(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of R_wb; pitch in [-π/2, π/2]."""
    out = np.empty(3)
    out[0], out[1], out[2] = rotmat_to_euler_scalar(R[0, 0], R[0, 1], R[1, 0], R[1, 1],
                                                    R[2, 0], R[2, 1], R[2, 2])
    return out


@njit(cache=True)
def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of a unit quaternion."""
    return rotmat_to_euler(quat_to_rotmat(q))


@njit(cache=True)
def quats_to_euler(Q: np.ndarray) -> np.ndarray:
    """(n, 3) ZYX Euler angles of each row of an (n, 4) array of unit quaternions
    (:func:`quat_to_euler` per row, in one compiled call; written in scalars: a row
    assigned from an array would bring numba's shape-mismatch message, whose string
    formatting was most of this function's compile, 1.8 of 2.4 s)."""
    out = np.empty((Q.shape[0], 3))
    for k in range(Q.shape[0]):
        r00, r01, _, r10, r11, _, r20, r21, r22 = quat_to_rotmat_scalar(
            Q[k, 0], Q[k, 1], Q[k, 2], Q[k, 3])
        out[k, 0], out[k, 1], out[k, 2] = rotmat_to_euler_scalar(r00, r01, r10, r11, r20,
                                                                 r21, r22)
    return out


@njit(cache=True)
def euler_to_rotmat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_wb (body→world) of ZYX Euler angles roll, pitch, yaw (rad)."""
    return quat_to_rotmat(euler_to_quat(roll, pitch, yaw))


@njit(cache=True)
def axis_angle_rotmat_scalar(x: float, y: float, z: float, angle: float):
    """Entries (row-major 9-tuple) of the rotation by ``angle`` (rad) about unit (x, y, z)."""
    c = math.cos(angle)
    s = math.sin(angle)
    t = 1.0 - c
    return (t * x * x + c, t * x * y - s * z, t * x * z + s * y,
            t * x * y + s * z, t * y * y + c, t * y * z - s * x,
            t * x * z - s * y, t * y * z + s * x, t * z * z + c)


@njit(cache=True)
def axis_angle_rotmat(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of a right-hand rotation by ``angle`` (rad) about unit ``axis``."""
    r = axis_angle_rotmat_scalar(axis[0], axis[1], axis[2], angle)
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = r[0], r[1], r[2]
    R[1, 0], R[1, 1], R[1, 2] = r[3], r[4], r[5]
    R[2, 0], R[2, 1], R[2, 2] = r[6], r[7], r[8]
    return R


@njit(cache=True)
def quat_error_vec(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Three-component attitude error δθ = 2·vec(q_ref⁻¹ ⊗ q), sign-fixed to w >= 0."""
    e0, e1, e2, e3 = quat_mul_scalar(q_ref[0], -q_ref[1], -q_ref[2], -q_ref[3],
                                     q[0], q[1], q[2], q[3])
    s = 2.0 if e0 >= 0.0 else -2.0
    out = np.empty(3)
    out[0] = s * e1
    out[1] = s * e2
    out[2] = s * e3
    return out


@njit(cache=True)
def small_rotation_quat(dtheta: np.ndarray) -> np.ndarray:
    """Quaternion q with 2·vec(q) = dtheta exactly (inverse of :func:`quat_error_vec`)."""
    q = np.empty(4)
    q[1] = 0.5 * dtheta[0]
    q[2] = 0.5 * dtheta[1]
    q[3] = 0.5 * dtheta[2]
    q[0] = math.sqrt(max(0.0, 1.0 - q[1] * q[1] - q[2] * q[2] - q[3] * q[3]))
    return q
