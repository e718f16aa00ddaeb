"""Ground contact and Coulomb friction of the rod's circular cross-sections.

The rod touches the plane along its N+1 node patches (node i stands for the arc from
the middle of element i-1 to the middle of element i; the end patches are half as
long). Within a patch the centreline is the parabola whose tangent runs linearly from
the director d3 of element i-1 to that of element i,

    c(s) = x_i + s (t_l + t_r)/2 + s^2 (t_r - t_l) / (2 l0),   s in [lo, hi],

and the gap of its sections' lowest points, c(s).n - R |n_perp(s)| (n_perp: the plane
normal projected on the section plane), is interpolated by the quadratic through the
patch's ends and middle. The penalty pressure (k_contact / l0) max(0, -gap(s)) is
integrated over the patch in closed form; its resultant acts at its centroid s_bar.
Why not a fixed point per element: a bent rod rests on one or two contacts narrower
than an element; pinned to fixed points their position is quantised to the element
length, and the rolling speed converged at first order and not monotonically in the
element count (light-angle: 1.4154, 1.3437, 1.3343, 1.3459 mm/s at 8, 12, 16, 24
elements); taking each patch's lowest point instead over-weights contacts wider than
a patch (first order again once l0 is below the contact width). The integral is right
in both regimes. The normal force also has a contact damping (critical by default)
that acts on the touching part of the patch, to keep impacts from ringing. Friction
acts on the slip velocity of the material point at s_bar, the centreline's velocity
plus the section's spin, omega x (r - c), so rolling without slip costs nothing; it is
Coulomb's law regularised over the slip speed v_slip (a numerical parameter: results
are reported converged in it). The loads are the transpose of that velocity map, so
contact and friction do exactly the work their velocities say.
"""

from __future__ import annotations

import jax.numpy as jnp


def _safe_divide(num, den, fallback):
    """num / den where |den| > 0, else fallback; safe under forward-mode AD (the
    unselected branch never divides by zero)."""
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), fallback)


def positive_part_moments(q0, q1, q2, lo, hi):
    """Zeroth and first moments over [lo, hi] of P+(s) = max(0, q0 + q1 s + q2 s^2),
    in closed form: (int P+ ds, int s P+ ds, length where P > 0), each (n,). The roots
    of P split the interval into at most three pieces of one sign each."""
    disc = q1**2 - 4.0 * q0 * q2
    root = jnp.sqrt(jnp.where(disc > 0, disc, 0.0))
    # the numerically stable pair of roots: qq / q2 and q0 / qq
    qq = -0.5 * (q1 + jnp.where(q1 >= 0, root, -root))
    r1 = jnp.clip(_safe_divide(qq, q2, lo), lo, hi)
    r2 = jnp.clip(_safe_divide(q0, qq, lo), lo, hi)
    real = disc > 0
    r1, r2 = jnp.where(real, r1, lo), jnp.where(real, r2, lo)
    cuts = [lo, jnp.minimum(r1, r2), jnp.maximum(r1, r2), hi]
    # antiderivatives of P and s P (Horner), at the cuts
    F0 = [c * (q0 + c * (0.5 * q1 + c * q2 / 3.0)) for c in cuts]
    F1 = [c * c * (0.5 * q0 + c * (q1 / 3.0 + 0.25 * c * q2)) for c in cuts]
    m0 = m1 = length = 0.0
    for k in range(3):
        a, b = cuts[k], cuts[k + 1]
        mid = 0.5 * (a + b)
        on = (q0 + mid * (q1 + mid * q2) > 0) & (b > a)
        m0 = m0 + jnp.where(on, F0[k + 1] - F0[k], 0.0)
        m1 = m1 + jnp.where(on, F1[k + 1] - F1[k], 0.0)
        length = length + jnp.where(on, b - a, 0.0)
    return m0, m1, length


def _patch_gap(x_n, tl_n, tr_n, tl_tr, s, l0, radius):
    """Gap (n,) of the lowest point of the section at s (n,) of each patch, c(s).n -
    R |n_perp(s)|, from the normal components alone (it runs three times per patch)."""
    lam = jnp.clip(0.5 + s / l0, 0.0, 1.0)
    z = x_n + 0.5 * s * (tl_n + tr_n) + s**2 / (2.0 * l0) * (tr_n - tl_n)
    t_len2 = (1.0 - lam) ** 2 + lam**2 + 2.0 * lam * (1.0 - lam) * tl_tr
    t_n2 = ((1.0 - lam) * tl_n + lam * tr_n) ** 2 / t_len2
    return z - radius * jnp.sqrt(jnp.maximum(1.0 - t_n2, 0.0) + 1e-30)


def _patch_section(x, t_l, t_r, s, l0, n, radius):
    """Centre c(s) (n,3), unit tangent (n,3), weight lambda of the right element (n,)
    and arm from the centre to the section's lowest point (n,3) at s (n,)."""
    c = x + s[:, None] * 0.5 * (t_l + t_r) + (s**2 / (2.0 * l0))[:, None] * (t_r - t_l)
    lam = jnp.clip(0.5 + s / l0, 0.0, 1.0)  # 0 at the left element's centre, 1 at the right
    t = (1.0 - lam)[:, None] * t_l + lam[:, None] * t_r
    t = t / jnp.sqrt(jnp.sum(t**2, axis=-1, keepdims=True))
    n_perp = n[None, :] - jnp.sum(t * n, axis=-1, keepdims=True) * t
    n_perp_len = jnp.sqrt(jnp.sum(n_perp**2, axis=-1, keepdims=True) + 1e-30)
    return c, t, lam, -radius * n_perp / n_perp_len


def ground_contact(x, v, R, w_body, p):
    """Contact forces on nodes (N+1, 3) lab and couples on elements (N, 3) body.

    x, v: (N+1, 3) nodes; R: (N, 3, 3) frames; w_body: (N, 3) body angular velocity.
    """
    n, l0, N = p.normal, p.l0, p.n
    d3 = R[:, :, 2]
    w_lab = jnp.einsum("nij,nj->ni", R, w_body)
    # patch i: left element i-1, right element i (the end patches have one element)
    t_l, t_r = jnp.concatenate([d3[:1], d3]), jnp.concatenate([d3, d3[-1:]])
    w_l, w_r = jnp.concatenate([w_lab[:1], w_lab]), jnp.concatenate([w_lab, w_lab[-1:]])
    half = 0.5 * l0 * jnp.ones(N)
    lo = jnp.concatenate([jnp.zeros(1), -half])
    hi = jnp.concatenate([half, jnp.zeros(1)])

    # the gap along each patch, the quadratic through its ends and middle
    mid = 0.5 * (lo + hi)
    g_lo, g_mid, g_hi = (_patch_gap(x @ n, t_l @ n, t_r @ n, jnp.sum(t_l * t_r, -1), s,
                                    l0, p.radius) for s in (lo, mid, hi))
    h = hi - lo
    g1 = (g_hi - g_lo) / h
    g2 = 2.0 * (g_hi - 2.0 * g_mid + g_lo) / h**2
    # penetration -gap as a polynomial in s (about the node), and its moments
    q2 = -g2
    q1 = -(g1 - 2.0 * g2 * mid)
    q0 = -(g_mid - g1 * mid + g2 * mid**2)
    m0, m1, touched = positive_part_moments(q0, q1, q2, lo, hi)
    # the resultant's point (the patch middle while it does not touch)
    eps = 1e-6 * p.smooth * l0
    s = (m1 + eps * mid) / (m0 + eps)
    c, t, lam, arm = _patch_section(x, t_l, t_r, s, l0, n, p.radius)

    # velocity of the material point at the contact, a linear map of (v_i, w_l, w_r):
    # dc/dt at fixed s (the tangents turn with their elements) + the section's spin
    a_l = 0.5 * s - s**2 / (2.0 * l0)
    a_r = 0.5 * s + s**2 / (2.0 * l0)
    w_sec = (1.0 - lam)[:, None] * w_l + lam[:, None] * w_r
    v_point = (v + a_l[:, None] * jnp.cross(w_l, t_l) + a_r[:, None] * jnp.cross(w_r, t_r)
               + jnp.cross(w_sec, arm))
    vn = v_point @ n
    fn = (p.k_contact * m0 - p.c_contact * touched * vn) / l0
    fn = jnp.maximum(fn, 0.0)
    f = fn[:, None] * n[None, :]
    if p.has_friction:
        vt = v_point - vn[:, None] * n[None, :]
        speed = jnp.sqrt(jnp.sum(vt**2, axis=-1) + p.v_slip**2)
        f = f - (p.mu * fn / speed)[:, None] * vt

    # the transpose of the velocity map: lab torques on the left and right elements
    arm_f = jnp.cross(arm, f)
    tau_l = a_l[:, None] * jnp.cross(t_l, f) + (1.0 - lam)[:, None] * arm_f
    tau_r = a_r[:, None] * jnp.cross(t_r, f) + lam[:, None] * arm_f
    # element k is the right one of patch k and the left one of patch k+1; the end
    # patches have only their end element
    end_l = jnp.zeros((N, 3)).at[0].set(tau_l[0])
    end_r = jnp.zeros((N, 3)).at[-1].set(tau_r[-1])
    tau = tau_r[:-1] + tau_l[1:] + end_l + end_r
    couple = jnp.einsum("nij,ni->nj", R, tau)  # body frame
    return f, couple
