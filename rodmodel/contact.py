"""Ground contact and Coulomb friction of the rod's circular cross-sections.

The contact law is the one of the 3D reference (`fem3d.contact`): the plane is a
Winkler penalty foundation, pressure k_n (Pa/m) times the local penetration, plus a
dashpot c_n (Pa s/m) on the touching area (:func:`penalty_foundation` derives both from
the scene, for both models). Integrated across a circular section that sinks by
delta (the gap parabolic across the contact half-width sqrt(2 R delta)), it is the
line load q(delta) = k_n (4/3) sqrt(2 R) delta^(3/2) and the dashpot line load
c_n 2 sqrt(2 R delta) (-v_n). Why not a load linear in delta, scaled to the same
static penetration delta_0: its tangent is 1.5x softer at delta_0 and its load
sqrt(delta / delta_0) times smaller beyond it, so where the rod stood on its tips
(heat-push's arch: only a wedge of the end patch touches) they sank 0.15 mm (11% of
R; now 71 um), and the arch stood 4.5% lower than in 3D.

The rod touches the plane along its N+1 node patches (node i stands for the arc from
the middle of element i-1 to the middle of element i; the end patches are half as
long). Within a patch the centreline is the parabola whose tangent runs linearly from
the director d3 of element i-1 to that of element i,

    c(s) = x_i + s (t_l + t_r)/2 + s^2 (t_r - t_l) / (2 l0),   s in [lo, hi],

and the gap of its sections' lowest points, c(s).n - R |n_perp(s)| (n_perp: the plane
normal projected on the section plane), is interpolated by the quadratic through the
patch's ends and middle. The line load over it is integrated by
:func:`penetration_moments`; its resultant acts at its centroid s_bar.
Why not a fixed point per element: a bent rod rests on one or two contacts narrower
than an element; pinned to fixed points their position is quantised to the element
length, and the rolling speed converged at first order and not monotonically in the
element count (light-angle: 1.4154, 1.3437, 1.3343, 1.3459 mm/s at 8, 12, 16, 24
elements); taking each patch's lowest point instead over-weights contacts wider than
a patch (first order again once l0 is below the contact width). The integral is right
in both regimes. Friction acts on the slip velocity of the material point at s_bar,
the centreline's velocity plus the section's spin, omega x (r - c), so rolling
without slip costs nothing; it is Coulomb's law regularised over the slip speed
v_slip (a numerical parameter: results are reported converged in it). The loads are
the transpose of that velocity map, so contact and friction do exactly the work
their velocities say.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class PenaltyFoundation(NamedTuple):
    """The ground as a Winkler foundation (SI): k_n (Pa/m) pressure per penetration,
    c_n (Pa s/m) dashpot on the touching area, delta (m) the penetration of the rod
    lying flat under its own weight."""

    k_n: float
    c_n: float
    delta: float


def section_factors(radius: float) -> tuple[float, float]:
    """The foundation integrated across a section of radius R that sinks by delta:
    line load = k_n * a * delta^(3/2), line dashpot (and tangent stiffness per k_n) =
    c_n * b * delta^(1/2); returns (a, b) = ((4/3) sqrt(2 R), 2 sqrt(2 R))."""
    return (4.0 / 3.0) * math.sqrt(2.0 * radius), 2.0 * math.sqrt(2.0 * radius)


def penalty_foundation(rod, ground, penetration: float, damping: float) -> PenaltyFoundation:
    """The contact law of both models, from the scene's scales: a rod lying on the plane
    sinks by ``penetration`` * R under its weight per length q = rho g A, with
    q = k_n (4/3) sqrt(2 R) delta^(3/2) (without gravity: k_n = 1e-3 E / R). The
    dashpot is the fraction ``damping`` of critical for the section on its contact strip
    (stiffness per length k_n 2 sqrt(2 R delta), mass per length rho A): critical by
    default, because the contact mode sqrt(g / delta) otherwise rings after every impact
    (it halved the steps of the real-density light-angle transient and left the steady
    velocity unchanged)."""
    R = rod.radius
    delta = penetration * R
    load, tangent = section_factors(R)
    if ground.gravity > 0:
        k_n = rod.density * ground.gravity * rod.area / (load * delta**1.5)
    else:
        k_n = 1e-3 * rod.youngs_modulus / R
    omega_c = math.sqrt(k_n * tangent * math.sqrt(delta) / (rod.density * rod.area))
    return PenaltyFoundation(k_n, damping * 2.0 * k_n / omega_c, delta)


def _safe_divide(num, den, fallback):
    """num / den where |den| > 0, else fallback; safe under forward-mode AD (the
    unselected branch never divides by zero)."""
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), fallback)


# Gauss-Legendre in theta on [0, pi] after s = a + (b - a)(1 - cos theta)/2
_THETA_X, _THETA_W = np.polynomial.legendre.leggauss(6)
_THETA = 0.5 * np.pi * (_THETA_X + 1.0)
_THETA_W = 0.5 * np.pi * _THETA_W * np.sin(_THETA)


def _moment_integrals(q0, q1, q2, lo, hi):
    """Over [lo, hi], for the penetration P(s) = q0 + q1 s + q2 s^2: the integrals of
    P+^(3/2) and s P+^(3/2) (a list of 2), of s^k P+^(1/2) (k = 0..3) and of
    s^k P+^(-1/2) (k = 0..2), each (n,). The real roots of P and its vertex cut
    [lo, hi] into at most four pieces, on each of which P has one sign and is monotone;
    each piece is integrated by Gauss-Legendre in theta after s = a + (b - a)(1 -
    cos theta)/2, under which P vanishes like theta^2 at a root end, so the integrands
    (P^(-1/2) ds too) are smooth."""
    disc = q1**2 - 4.0 * q0 * q2
    root = jnp.sqrt(jnp.where(disc > 0, disc, 0.0))
    # the numerically stable pair of roots: qq / q2 and q0 / qq
    qq = -0.5 * (q1 + jnp.where(q1 >= 0, root, -root))
    real = disc > 0
    r1 = jnp.where(real, jnp.clip(_safe_divide(qq, q2, lo), lo, hi), lo)
    r2 = jnp.where(real, jnp.clip(_safe_divide(q0, qq, lo), lo, hi), lo)
    vertex = jnp.clip(_safe_divide(-q1, 2.0 * q2, lo), lo, hi)
    cuts = jnp.sort(jnp.stack([lo, r1, r2, vertex, hi]), axis=0)
    a, b = cuts[:-1][..., None], cuts[1:][..., None]  # (4, n, 1): the pieces
    s = a + (b - a) * (0.5 - 0.5 * np.cos(_THETA))  # (4, n, points)
    w = 0.5 * (b - a) * _THETA_W
    P = q0[:, None] + s * (q1[:, None] + s * q2[:, None])
    on = P > 0
    sqrt_p = jnp.where(on, jnp.sqrt(jnp.where(on, P, 1.0)), 0.0)
    wh = w * sqrt_p
    wi = jnp.where(on, w / jnp.where(on, sqrt_p, 1.0), 0.0)
    total = lambda f: jnp.sum(f, axis=(0, 2))  # noqa: E731
    return ([total(wh * P), total(wh * P * s)], [total(wh * s**k) for k in range(4)],
            [total(wi * s**k) for k in range(3)])


@jax.custom_jvp
def penetration_moments(q0, q1, q2, lo, hi):
    """int P+^(3/2) ds, int s P+^(3/2) ds and int P+^(1/2) ds over [lo, hi] of the
    penetration P(s) = q0 + q1 s + q2 s^2, each (n,), by `_moment_integrals` (6 points
    per piece: 2e-4 of the largest value over random quadratics, tests/test_contact.py).

    Differentiated as the integrals themselves (Leibniz; P+ vanishes at the roots, so
    only the ends lo, hi add terms): d/dq_k int P+^(3/2) = 3/2 int s^k P+^(1/2) and
    d/dq_k int P+^(1/2) = 1/2 int s^k P+^(-1/2), integrals the primal pass makes
    anyway. A tangent then costs a few products per patch instead of a pass through
    the quadrature's points, which was a quarter of the floating-point work of the
    implicit integrators' Jacobian products (1.2 of 4.6 Mflop at 50 elements). The
    6-point rule gives these derivative integrals less accurately than the moments
    (the P+^(-1/2) one to 7e-3 of the largest value at worst): Newton's iterations and
    the steady solves converge to the same states with it."""
    (m32, m32s), (m12, *_), _ = _moment_integrals(q0, q1, q2, lo, hi)
    return m32, m32s, m12


@penetration_moments.defjvp
def _penetration_moments_jvp(primals, tangents):
    q0, q1, q2, lo, hi = primals
    d0, d1, d2, dlo, dhi = tangents
    (m32, m32s), h, mh = _moment_integrals(q0, q1, q2, lo, hi)

    def ends(s):  # the integrands at an end: P+^(3/2), s P+^(3/2), P+^(1/2)
        sp = jnp.sqrt(jnp.maximum(q0 + s * (q1 + s * q2), 0.0))
        return sp**3, s * sp**3, sp

    end = [i_hi * dhi - i_lo * dlo for i_hi, i_lo in zip(ends(hi), ends(lo))]
    return (m32, m32s, h[0]), (1.5 * (d0 * h[0] + d1 * h[1] + d2 * h[2]) + end[0],
                               1.5 * (d0 * h[1] + d1 * h[2] + d2 * h[3]) + end[1],
                               0.5 * (d0 * mh[0] + d1 * mh[1] + d2 * mh[2]) + end[2])


def _parabola(x, t_l, t_r, s, l0):
    """The patch centreline c(s) (module doc); works on vectors (s broadcast) or on
    their normal components alone."""
    return x + 0.5 * s * (t_l + t_r) + s**2 / (2.0 * l0) * (t_r - t_l)


def _right_weight(s, l0):
    """Weight lambda of the right element at s: 0 at the left element's centre, 1 at
    the right one's."""
    return jnp.clip(0.5 + s / l0, 0.0, 1.0)


def _patch_gap(x_n, tl_n, tr_n, tl_tr, s, l0, radius):
    """Gap (n,) of the lowest point of the section at s (n,) of each patch, c(s).n -
    R |n_perp(s)|, from the normal components alone (it runs three times per patch)."""
    lam = _right_weight(s, l0)
    z = _parabola(x_n, tl_n, tr_n, s, l0)
    t_len2 = (1.0 - lam) ** 2 + lam**2 + 2.0 * lam * (1.0 - lam) * tl_tr
    t_n2 = ((1.0 - lam) * tl_n + lam * tr_n) ** 2 / t_len2
    return z - radius * jnp.sqrt(jnp.maximum(1.0 - t_n2, 0.0) + 1e-30)


def _patch_section(x, t_l, t_r, s, l0, n, radius):
    """Centre c(s) (n,3), unit tangent (n,3), weight lambda of the right element (n,)
    and arm from the centre to the section's lowest point (n,3) at s (n,)."""
    c = _parabola(x, t_l, t_r, s[:, None], l0)
    lam = _right_weight(s, l0)
    t = (1.0 - lam)[:, None] * t_l + lam[:, None] * t_r
    t = t / jnp.sqrt(jnp.sum(t**2, axis=-1, keepdims=True))
    n_perp = n[None, :] - jnp.sum(t * n, axis=-1, keepdims=True) * t
    n_perp_len = jnp.sqrt(jnp.sum(n_perp**2, axis=-1, keepdims=True) + 1e-30)
    return c, t, lam, -radius[:, None] * n_perp / n_perp_len


def ground_contact(x, v, R, w_body, p, radius=None):
    """Contact forces on nodes (N+1, 3) lab and couples on elements (N, 3) body.

    x, v: (N+1, 3) nodes; R: (N, 3, 3) frames; w_body: (N, 3) body angular velocity;
    radius: (N,) section radius of each element (m), None: p.radius (a patch takes
    the mean of its elements').
    """
    n, l0, N = p.normal, p.l0, p.n
    if radius is None:
        radius = p.radius * jnp.ones(N + 1)
    else:
        radius = jnp.concatenate([radius[:1], 0.5 * (radius[:-1] + radius[1:]),
                                  radius[-1:]])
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
    normal_parts = (x @ n, t_l @ n, t_r @ n, jnp.sum(t_l * t_r, -1))
    g_lo, g_mid, g_hi = (_patch_gap(*normal_parts, s, l0, radius) for s in (lo, mid, hi))
    h = hi - lo
    g1 = (g_hi - g_lo) / h
    g2 = 2.0 * (g_hi - 2.0 * g_mid + g_lo) / h**2
    # penetration -gap as a polynomial in s (about the node), and its moments
    q2 = -g2
    q1 = -(g1 - 2.0 * g2 * mid)
    q0 = -(g_mid - g1 * mid + g2 * mid**2)
    m32, m32s, m12 = penetration_moments(q0, q1, q2, lo, hi)
    # the resultant's point (the patch middle while it does not touch)
    eps = 1e-6 * p.smooth**1.5 * l0
    s = (m32s + eps * mid) / (m32 + eps)
    c, t, lam, arm = _patch_section(x, t_l, t_r, s, l0, n, radius)

    # velocity of the material point at the contact, a linear map of (v_i, w_l, w_r):
    # dc/dt at fixed s (the tangents turn with their elements) + the section's spin
    a_l = 0.5 * s - s**2 / (2.0 * l0)
    a_r = 0.5 * s + s**2 / (2.0 * l0)
    w_sec = (1.0 - lam)[:, None] * w_l + lam[:, None] * w_r
    v_point = (v + a_l[:, None] * jnp.cross(w_l, t_l) + a_r[:, None] * jnp.cross(w_r, t_r)
               + jnp.cross(w_sec, arm))
    vn = v_point @ n
    fn = p.k_contact * m32 - p.c_contact * m12 * vn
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
