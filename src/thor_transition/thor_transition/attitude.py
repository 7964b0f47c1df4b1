"""Quaternion kinematics and heading conventions of the forward transition.

Quaternions are ``(w, x, y, z)``, rotating body-frame vectors into the world frame, as
everywhere in the project (``thor_msgs_py.names``). The world frame of messages is ENU.

Headings
--------
The paper gives headings as 0 rad = north, clockwise positive (Sec. 3.4.2); messages
carry ENU values. The *heading of the craft* is the compass direction it will fly in
cruise: the direction of body z in cruise (the roll axis, Sec. 3.1.1). In hover (body z
up) that is the direction of body y, because FT-b pitches the craft forward about body x
(the starboard axis), which turns body z onto the former body y. An upright attitude with
ENU yaw ``psi`` (``Rz(psi)``: body x at ``psi`` from east) therefore has the paper heading
``-psi``; :func:`paper_heading_of_upright` and :func:`upright_from_paper_heading` convert.

Eq. (42)
--------
``W(q)`` of Eq. (42) satisfies ``1/2 W(q)^T omega == 1/2 q (x) (0, omega)`` (Hamilton
product, body rates) for our (w, x, y, z) body -> world convention, element for element:
no sign change is needed (checked symbolically in the tests). ``W(q) q = 0``, so the
quaternion norm is an invariant of Eq. (41)'s dynamics.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def w_matrix(q: Any) -> list[list[Any]]:
    """Quaternion rate matrix W(q) of Eq. (42), 3x4, as nested lists (numpy or CasADi entries).

    Parameters
    ----------
    q : sequence of 4
        Quaternion (w, x, y, z), body -> world.
    """
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    return [
        [-qx, qw, qz, -qy],
        [-qy, -qz, qw, qx],
        [-qz, qy, -qx, qw],
    ]


def quaternion_rate(q: Any, omega_body: Any) -> list[Any]:
    """``q_dot = 1/2 W(q)^T omega`` (Eq. 41 constraint with Eq. 42).

    Parameters
    ----------
    q : sequence of 4
        Quaternion (w, x, y, z), body -> world.
    omega_body : sequence of 3
        Body rates, rad/s, body frame.

    Returns
    -------
    list of 4
        dq/dt, 1/s.
    """
    w = w_matrix(q)
    return [0.5 * (w[0][i] * omega_body[0] + w[1][i] * omega_body[1] + w[2][i] * omega_body[2]) for i in range(4)]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b`` of (w, x, y, z) quaternions; works on (..., 4) arrays."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:  # one pair (the sequencer's per-tick case): no stacking
        aw, ax, ay, az = a.tolist()
        bw, bx, by, bz = b.tolist()
        return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                         aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion), (..., 4)."""
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def quat_about_z(angle_rad: float) -> np.ndarray:
    """Rotation by ``angle_rad`` about +z (ENU yaw), (w, x, y, z)."""
    return np.array([math.cos(angle_rad / 2), 0.0, 0.0, math.sin(angle_rad / 2)])


def quat_about_x(angle_rad: float) -> np.ndarray:
    """Rotation by ``angle_rad`` about +x, (w, x, y, z)."""
    return np.array([math.cos(angle_rad / 2), math.sin(angle_rad / 2), 0.0, 0.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate body vector ``v`` (3,) into the world frame by unit quaternion ``q``."""
    qv = np.concatenate([[0.0], np.asarray(v, dtype=float)])
    return quat_mul(quat_mul(q, qv), quat_conj(q))[1:]


def angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    """Rotation angle (rad, 0..pi) between two attitudes; sign of either quaternion is irrelevant."""
    d = abs(float(np.dot(q1, q2))) / float(np.linalg.norm(q1) * np.linalg.norm(q2))
    return 2.0 * math.acos(min(1.0, d))


def tilt_of(q: np.ndarray) -> float:
    """Angle (rad) between body z and world +z (0 = upright)."""
    z = rotate(q, np.array([0.0, 0.0, 1.0]))
    return math.acos(max(-1.0, min(1.0, float(z[2]))))


def wrap_pi(angle_rad: float) -> float:
    """Wrap to [-pi, pi] (pi itself stays pi, -pi stays -pi)."""
    if -math.pi <= angle_rad <= math.pi:
        return float(angle_rad)
    return float((angle_rad + math.pi) % (2.0 * math.pi) - math.pi)


def enu_yaw_from_paper_heading(heading_rad: float) -> float:
    """Direction angle in ENU (from east, counter-clockwise) of a paper heading (north, clockwise)."""
    return wrap_pi(math.pi / 2 - heading_rad)


def paper_heading_from_enu_yaw(yaw_rad: float) -> float:
    """Inverse of :func:`enu_yaw_from_paper_heading`."""
    return wrap_pi(math.pi / 2 - yaw_rad)


def paper_heading_of_upright(q: np.ndarray) -> float:
    """Paper heading (rad; 0 north, clockwise) of a near-upright attitude: the compass direction of body y.

    Taken from the horizontal projection of body y, so small tilts do not bias it.
    """
    y = rotate(q, np.array([0.0, 1.0, 0.0]))
    return wrap_pi(math.atan2(float(y[0]), float(y[1])))


def upright_from_paper_heading(heading_rad: float) -> np.ndarray:
    """Upright hover attitude (body z up) whose heading (body y) is ``heading_rad`` (paper convention)."""
    return quat_about_z(-heading_rad)


def cruise_attitude(heading_rad: float) -> np.ndarray:
    """Fixed-wing attitude q_f (world ENU) for a target heading in the paper's convention.

    Body z (roll axis) along the heading, body x (starboard) horizontal to the right, body
    y down: ``q_f = Rz(-heading) (x) Rx(-pi/2)`` (pitch forward about body x from upright).
    """
    return quat_mul(upright_from_paper_heading(heading_rad), quat_about_x(-math.pi / 2))


def nearest_upright(q: np.ndarray) -> np.ndarray:
    """The upright attitude (body z on world +z) reached from ``q`` by the smallest rotation.

    The tilt is removed about the horizontal axis ``z_body x Z``; the heading is kept. Used
    as the attitude target of FT-a and of the abort's levelling, where the yaw is free.
    """
    q = np.asarray(q, dtype=float) / np.linalg.norm(q)
    z = rotate(q, np.array([0.0, 0.0, 1.0]))
    axis = np.cross(z, np.array([0.0, 0.0, 1.0]))
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(z[2]))
    if s < 1e-12:
        if z[2] > 0:
            return q.copy()
        axis, s = rotate(q, np.array([1.0, 0.0, 0.0])), 1.0  # upside down: turn about body x
    axis = axis / s
    corr = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
    return quat_mul(corr, q)
