"""Ground contact and Coulomb friction of the rod's circular cross-sections.

Each element's section touches the plane at its lowest point r = c - R n_perp/|n_perp|
(c the section centre, n_perp the plane normal projected on the section plane). The
normal force is a smoothed penalty on the penetration (stiffness from the rod's weight,
see rod.make_params) plus a light contact damping that only acts while touching, to keep
impacts stable. Friction acts on the slip velocity of the contact point including the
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
    c = 0.5 * (x[1:] + x[:-1])
    vc = 0.5 * (v[1:] + v[:-1])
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
    fn = p.k_contact * pen - p.c_contact * touching * vn
    fn = jnp.maximum(fn, 0.0)
    f = fn[:, None] * n[None, :]
    if p.has_friction:
        vt = v_point - vn[:, None] * n[None, :]
        speed = jnp.sqrt(jnp.sum(vt**2, axis=-1) + p.v_slip**2)
        f = f - (p.mu * fn / speed)[:, None] * vt
    node_f = jnp.zeros_like(x).at[1:].add(0.5 * f).at[:-1].add(0.5 * f)
    couple_lab = jnp.cross(arm, f)
    couple = jnp.einsum("nij,ni->nj", R, couple_lab)
    return node_f, couple
