"""Frame conversions of the importer: source world/body axes to ENU and our body frame.

Quaternions are ``(w, x, y, z)``, body -> world (:mod:`thor_msgs_py.names`), arrays of
shape (N, 4). A mapping gives each frame as the signed source axes of our axes
(:class:`.mapping.Mapping` ``world_axes``, ``body_axes``): column i of ``A`` is our axis i
in source coordinates, so a source vector ``v_s`` is ``A.T @ v_s`` in ours, and a source
attitude ``R_s`` (source body -> source world) is ``A_w.T R_s A_b`` in ours.
"""
from __future__ import annotations

import numpy as np


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation matrix ``m`` (3, 3)."""
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    out = np.array(q)
    return out / np.linalg.norm(out)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of (N, 4) or (4,) quaternion arrays (broadcast)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def to_our_vectors(axes: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Source-frame vectors (N, 3) -> our frame, ``axes.T @ v``.

    An axis the source does not measure is NaN and stays NaN only on the axes it feeds:
    terms with a zero coefficient are left out, so a spin-rate-only gyro (NaN, NaN, r)
    becomes (NaN, NaN, ±r), not all NaN.
    """
    m = axes.T
    out = np.zeros((len(v), 3))
    for i in range(3):
        for j in range(3):
            if m[i, j] != 0.0:
                out[:, i] += m[i, j] * v[:, j]
        if not np.any(m[i] != 0.0):  # pragma: no cover - a rotation has a non-zero per row
            out[:, i] = np.nan
    return out


def to_our_attitude(world_axes: np.ndarray, body_axes: np.ndarray, q_src: np.ndarray) -> np.ndarray:
    """Source attitudes (N, 4) (source body -> source world) -> ours, normalised, w >= 0."""
    q = quat_mul(quat_mul(quat_from_matrix(world_axes.T), q_src), quat_from_matrix(body_axes))
    n = np.linalg.norm(q, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / n
    q[~(n[:, 0] > 0)] = np.nan
    return np.where(q[:, :1] < 0, -q, q)


def slerp(t_src: np.ndarray, q_src: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (N, 4) at ``t_new`` (inside ``t_src``)."""
    if len(t_src) == 1:
        return np.repeat(q_src, len(t_new), axis=0)
    i = np.clip(np.searchsorted(t_src, t_new, side="right") - 1, 0, len(t_src) - 2)
    dt = t_src[i + 1] - t_src[i]
    u = np.where(dt > 0, (t_new - t_src[i]) / np.where(dt > 0, dt, 1.0), 0.0)[:, None]
    q0, q1 = q_src[i], q_src[i + 1].copy()
    dot = np.sum(q0 * q1, axis=1)
    q1[dot < 0] *= -1.0  # the shorter way round
    dot = np.clip(np.abs(dot), -1.0, 1.0)[:, None]
    theta = np.arccos(dot)
    small = theta[:, 0] < 1e-6
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sin(theta)
        out = (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / s
    out[small] = ((1 - u) * q0 + u * q1)[small]
    return out / np.linalg.norm(out, axis=1, keepdims=True)
