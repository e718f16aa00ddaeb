"""Unit quaternions (w, x, y, z) for element frames; JAX, batched over leading axes.

A frame R has the directors as columns: R = [d1 d2 d3], mapping material (body)
components to lab components. Body angular velocity omega: dR/dt = R [omega]x,
dq/dt = q (x) (0, omega) / 2.
"""

from __future__ import annotations

import jax.numpy as jnp


def normalize(q):
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def multiply(p, q):
    """Hamilton product p (x) q, shapes (..., 4)."""
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - jnp.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + jnp.cross(pv, qv)
    return jnp.concatenate([w, v], axis=-1)


def conjugate(q):
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def to_matrix(q):
    """(..., 4) unit quaternion -> (..., 3, 3) rotation matrix with directors as columns."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = jnp.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=-1)
    return r.reshape(q.shape[:-1] + (3, 3))


def from_matrix(r):
    """Rotation matrix (3, 3) -> unit quaternion (4,) (Shepperd's method, numpy-safe)."""
    import numpy as np

    r = np.asarray(r, dtype=float)
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def small_rotation(phi):
    """Quaternion of the rotation vector phi, exact to first order (for variations at 0)."""
    return normalize(jnp.concatenate([jnp.ones(phi.shape[:-1] + (1,)), 0.5 * phi], axis=-1))


def log(q):
    """Rotation vector of a unit quaternion (shortest rotation), smooth at the identity."""
    w = q[..., :1]
    v = q[..., 1:] * jnp.sign(jnp.where(w == 0, 1.0, w))
    w = jnp.abs(w)
    n2 = jnp.sum(v * v, axis=-1, keepdims=True)
    small = n2 < 1e-12
    n = jnp.sqrt(jnp.where(small, 1.0, n2))
    # atan2(n, w) / n, with its series 1/w (1 - n^2 / (3 w^2)) near the identity
    f = jnp.where(small, (1.0 - n2 / (3.0 * w * w)) / w, jnp.arctan2(n, w) / n)
    return 2.0 * f * v


def rotate(q, v):
    """Rotate lab vectors: R(q) v, shapes (..., 4), (..., 3)."""
    return jnp.einsum("...ij,...j->...i", to_matrix(q), v)
