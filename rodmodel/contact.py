"""Ground contact and Coulomb friction of the rod's circular cross-sections.

Each element's mid section, and the two end sections of the rod, touch the plane at
their lowest point r = c - R n_perp/|n_perp| (c the section centre, n_perp the plane
normal projected on the section plane); the end sections carry half an element's
penalty (they stand for half an element) and keep the rod's ends out of the ground. The
normal force is a smoothed penalty on the penetration (stiffness from the rod's weight,
see rod.make_params) plus a contact damping (critical by default) that only acts while
touching, to keep impacts from ringing. Friction acts on the slip velocity of the contact point including the
section's spin, v_c = v + omega x (r - c), so rolling without slip costs nothing; it is
Coulomb's law regularised over the slip speed v_slip (a numerical parameter: results are
reported converged in it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def ground_contact(x, v, R, w_body, p):
    """Contact forces on nodes (N+1, 3) lab and couples on elements (N, 3) body.

    x, v: (N+1, 3) nodes; R: (N, 3, 3) frames; w_body: (N, 3) body angular velocity.
    """
    n = p.normal
    # contact points: the N element mid sections, then the two end sections
    c = jnp.concatenate([0.5 * (x[1:] + x[:-1]), x[:1], x[-1:]])
    vc = jnp.concatenate([0.5 * (v[1:] + v[:-1]), v[:1], v[-1:]])
    R = jnp.concatenate([R, R[:1], R[-1:]])
    w_body = jnp.concatenate([w_body, w_body[:1], w_body[-1:]])
    weight = jnp.concatenate([jnp.ones(p.n), jnp.full(2, 0.5)])
    d3 = R[:, :, 2]
    n_perp = n[None, :] - jnp.sum(d3 * n, axis=-1, keepdims=True) * d3
    n_perp_len = jnp.sqrt(jnp.sum(n_perp**2, axis=-1, keepdims=True) + 1e-30)
    arm = -p.radius * n_perp / n_perp_len  # from the centre to the lowest point
    gap = c @ n - p.radius * n_perp_len[:, 0]
    pen = p.smooth * jax.nn.softplus(-gap / p.smooth)
    w_lab = jnp.einsum("nij,nj->ni", R, w_body)
    v_point = vc + jnp.cross(w_lab, arm)
    vn = v_point @ n
    touching = pen / (pen + p.smooth)
    fn = weight * (p.k_contact * pen - p.c_contact * touching * vn)
    fn = jnp.maximum(fn, 0.0)
    f = fn[:, None] * n[None, :]
    if p.has_friction:
        vt = v_point - vn[:, None] * n[None, :]
        speed = jnp.sqrt(jnp.sum(vt**2, axis=-1) + p.v_slip**2)
        f = f - (p.mu * fn / speed)[:, None] * vt
    fm, fe = f[:-2], f[-2:]
    node_f = jnp.zeros_like(x).at[1:].add(0.5 * fm).at[:-1].add(0.5 * fm)
    node_f = node_f.at[0].add(fe[0]).at[-1].add(fe[1])
    couple = jnp.einsum("nij,ni->nj", R, jnp.cross(arm, f))  # body frame, per point
    couple = couple[:-2].at[0].add(couple[-2]).at[-1].add(couple[-1])
    return node_f, couple
