"""The eigenstrain law (paper eqs. 3-5), defined once for both models.

A source k with unit direction u_k (from the rod toward the source), amplitude
eps_k(t) = alpha_t0 * dT * schedule(t), penetration depth d_k and a mask along the rod
induces the scalar field

    eps*(x) = sum_k eps_k(t) * mask_k(s) * exp(-xi_k(x) / d_k)

with xi_k(x) the depth of x below the body's surface along the ray toward the source,
in the CURRENT configuration. The tensor is eps* (D D - nu_s (I - D D)), D the material
axial direction.

For a slender rod the body near a point is, to leading order, the circular cross-section
through it, extruded along the local axis: the ray toward the source crosses the section
plane at the rate |u_perp| (u_perp the part of u in the section plane), so

    xi = (sqrt(R^2 - |q|^2 + (q.g)^2) - q.g) / |u_perp|,    g = u_perp / |u_perp|,

q the point's offset from the section centre. Both models use exactly this depth: the
rod model integrates it over the disk (below), the 3D model evaluates it at each
quadrature point from the current section centre and axis.

Cross-section reduction. Over a disk of radius R the field of one source yields

    <eps*>  = eps_k * mask * m(z)                       (mean axial eigenstrain)
    kappa*  = -(1/I) int eps* q dA = -(eps_k * mask / R) * c(z) * g

with z = d |u_perp| / R. kappa* here is the curvature vector pointing to the centre of
curvature: with contraction (eps_k < 0) on the lit side the rod turns concave toward
the light. m and c are 1D chord integrals, evaluated once per scene on a table.

Finite eigenstrain (`finite_section`): the 3D model's law is multiplicative,
F = F_e F_s with the eigenstretch F_s = diag(lambda_a, lambda_t, lambda_t),
lambda_a = 1 + eps*, lambda_t = 1 - nu_s eps* (`eigenstretch`), and energy
J_s psi(F_e). Linearised in the elastic strain but exact in eps*, a fibre's nominal
axial stress is E (J_s / lambda_a^2) (lambda - lambda_a) and its lever arm about the
section centre lambda_t q: where the rod is lit at alpha_t0 = -0.19 the material is
~1.5x stiffer per reference strain than the linear law says. `finite_section`
integrates that over the disk; at small eps* it is the linear reduction above.

This module imports no JAX; array functions take an `xp` namespace (numpy or jax.numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene import Scene, effective_depth, source_direction

__all__ = [
    "section_factors", "SectionTable", "section_table", "disk_depth",
    "SourceArrays", "source_arrays", "schedule_factor", "mask_fraction",
    "point_eigenstrain", "eigenstretch", "disk_rule", "finite_section",
    "largest_eigen_curvature",
]


# --------------------------------------------------------------------------- disk integrals
_GL_X, _GL_W = np.polynomial.legendre.leggauss(400)


def section_factors(z: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Mean factor m(z) and curvature factor c(z) of the exponential profile on a disk.

    z = d |u_perp| / R (dimensionless penetration). With x = sin(phi) across the disk
    and the chord half-height h = cos(phi), the depth along the chord is h - y, so

        m(z) = (1/pi)      int_{-1}^{1} z (1 - E) dx,              E = exp(-2h/z)
        c(z) = (4/pi) * int_{-1}^{1} [h z (1 + E) - z^2 (1 - E)] dx

    m -> 1, c -> 0 as z -> inf (uniform field); m ~ 2z/pi, c ~ 2z as z -> 0.
    Gauss-Legendre in phi (400 points): the integrand is smooth in phi.
    """
    z = np.atleast_1d(np.asarray(z, dtype=float))
    phi = 0.5 * math.pi * _GL_X  # [-pi/2, pi/2]
    w = 0.5 * math.pi * _GL_W * np.cos(phi)  # dx = cos(phi) dphi
    h = np.cos(phi)
    zz = np.maximum(z, 1e-300)[:, None]
    E = np.exp(-2.0 * h[None, :] / zz)
    m = (w * zz * (1.0 - E)).sum(axis=1) / math.pi
    c = (4.0 / math.pi) * (w * (h[None, :] * zz * (1.0 + E) - zz**2 * (1.0 - E))).sum(axis=1)
    m = np.where(z > 0, m, 0.0)
    c = np.where(z > 0, c, 0.0)
    return m, c


@dataclass(frozen=True)
class SectionTable:
    """m(z), c(z) tabulated on a uniform grid z in [0, z_max], for linear interpolation."""

    z: np.ndarray  # (n,)
    mean: np.ndarray  # (n,)
    curvature: np.ndarray  # (n,)

    def __call__(self, z, xp=np):
        """(m, c) at z (any shape), clamped to the table range."""
        return xp.interp(z, self.z, self.mean), xp.interp(z, self.z, self.curvature)


def section_table(z_max: float, n: int = 513) -> SectionTable:
    """Table accurate to ~1e-6 relative for linear interpolation (n = 513)."""
    z = np.linspace(0.0, z_max, n)
    m, c = section_factors(z)
    return SectionTable(z, m, c)


def disk_depth(q, g, obliquity, radius, xp=np):
    """Depth xi (m) of section-plane offsets q below the surface along the source ray.

    q: (..., 3) offsets from the section centre, in the section plane (m);
    g: (..., 3) unit in-plane direction toward the source; obliquity: (...) = |u_perp|.
    Points outside the disk get depth 0 (they are at or above the surface).
    """
    qg = xp.sum(q * g, axis=-1)
    disc = radius**2 - xp.sum(q * q, axis=-1) + qg**2
    inside = disc > 0.0
    # sqrt only where positive: its derivative at 0 is infinite, and forward-mode
    # AD (fem3d's Newton step) would turn inf * 0 into NaN for points off the disk
    root = xp.where(inside, xp.sqrt(xp.where(inside, disc, 1.0)), 0.0)
    chord = xp.maximum(root - qg, 0.0)
    return chord / xp.maximum(obliquity, 1e-12)


def polygon_depth(q, g, obliquity, vertices, xp=np):
    """Depth xi (m) of section-plane offsets q below a polygonal section's surface along
    the source ray: the distance to where the ray leaves the polygon, over |u_perp|.

    q: (n, 3) offsets from the section centre, in the section plane (m); g: (n, 3) unit
    in-plane direction toward the source; obliquity: (n,); vertices: (n, m, 3) the
    polygon each point's ray leaves (offsets in the same plane, in order around it).
    The 3D model's section surface where the section swells (fem3d.surface_depth):
    disk_depth's disk of the reference radius is then not the body's surface.
    Points outside get depth 0."""
    a = vertices
    b = xp.roll(vertices, -1, axis=-2)
    # q + t g = a + s e (edge e = b - a): crossed with e, t (g x e) = w x e; crossed
    # with g, s (g x e) = w x g, w = a - q
    e = b - a
    w = a - q[:, None, :]
    n = xp.cross(g[:, None, :], e)  # normal to the plane, |g x e| = |e| sin(angle)
    nn = xp.sum(n * n, axis=-1)
    ok_edge = nn > 1e-30 * xp.sum(e * e, axis=-1) + 1e-300
    den = xp.where(ok_edge, nn, 1.0)
    t = xp.sum(xp.cross(w, e) * n, axis=-1) / den
    s = xp.sum(xp.cross(w, g[:, None, :]) * n, axis=-1) / den
    hit = ok_edge & (s >= 0.0) & (s <= 1.0) & (t >= 0.0)
    big = 1e300
    t_exit = xp.min(xp.where(hit, t, big), axis=-1)
    t_exit = xp.where(t_exit < big, t_exit, 0.0)
    return t_exit / xp.maximum(obliquity, 1e-12)


# --------------------------------------------------------------------------- sources as arrays
@dataclass(frozen=True)
class SourceArrays:
    """All sources of a scene as arrays (K sources), for vectorised evaluation."""

    direction: np.ndarray  # (K, 3) unit, lab frame, toward the source
    amplitude: np.ndarray  # (K,) eps_k before the schedule
    depth: np.ndarray  # (K,) d_k (m)
    mask: np.ndarray  # (K, 2) lit arc-length fractions [start, end]
    schedule_t: np.ndarray  # (K, P) padded, strictly increasing times (s)
    schedule_f: np.ndarray  # (K, P) factors

    @property
    def count(self) -> int:
        return int(self.direction.shape[0])


def source_arrays(scene: Scene) -> SourceArrays:
    srcs = scene.stimulus
    P = max([len(s.schedule) for s in srcs], default=1)
    ts = np.zeros((len(srcs), P))
    fs = np.zeros((len(srcs), P))
    for k, s in enumerate(srcs):
        t = [p[0] for p in s.schedule]
        f = [p[1] for p in s.schedule]
        # pad with later times holding the last factor (interp is constant beyond)
        t += [t[-1] + 1.0 + i for i in range(P - len(t))]
        f += [f[-1]] * (P - len(f))
        ts[k], fs[k] = t, f
    return SourceArrays(
        direction=np.array([source_direction(s, scene.ground) for s in srcs]).reshape(-1, 3),
        amplitude=np.array([s.amplitude for s in srcs]),
        depth=np.array([effective_depth(s, scene.rod) for s in srcs]),
        mask=np.array([s.mask for s in srcs]).reshape(-1, 2),
        schedule_t=ts,
        schedule_f=fs,
    )


def steady_source(direction, amplitude: float, depth: float) -> SourceArrays:
    """One source, steady and over the whole rod: unit lab direction (3,) toward it,
    eps_k, d_k (m) (a section studied alone: fem3d.section, validation.section)."""
    return SourceArrays(direction=np.asarray(direction, float).reshape(1, 3),
                        amplitude=np.array([float(amplitude)]), depth=np.array([float(depth)]),
                        mask=np.array([[0.0, 1.0]]), schedule_t=np.array([[0.0, 1.0]]),
                        schedule_f=np.array([[1.0, 1.0]]))


def schedule_factor(src: SourceArrays, t, xp=np):
    """(K,) schedule factors at time t: piecewise linear, constant beyond the ends."""
    return xp.stack([xp.interp(t, src.schedule_t[k], src.schedule_f[k])
                     for k in range(src.count)]) if src.count else xp.zeros((0,))


def mask_fraction(s_lo, s_hi, mask, xp=np):
    """Fraction of each arc-length interval [s_lo, s_hi] (fractions of L) that is lit.

    s_lo, s_hi: (n,); mask: (K, 2). Returns (K, n). With s_lo == s_hi it is the
    pointwise indicator (used by the 3D model at quadrature points).
    """
    lo = xp.maximum(s_lo[None, :], mask[:, :1])
    hi = xp.minimum(s_hi[None, :], mask[:, 1:2])
    width = (s_hi - s_lo)[None, :]
    overlap = xp.maximum(hi - lo, 0.0)
    inside = ((s_lo[None, :] >= mask[:, :1]) & (s_lo[None, :] <= mask[:, 1:2])) * 1.0
    return xp.where(width > 0, overlap / xp.where(width > 0, width, 1.0), inside)


def point_eigenstrain(points, centres, axes, s_frac, t, src: SourceArrays, radius,
                      xp=np, surface=None):
    """Scalar eigenstrain eps*(x) at points of the current configuration (3D model).

    points, centres: (n, 3) current positions and the current centre of the cross-
    section each point belongs to; axes: (n, 3) unit current rod axis there;
    s_frac: (n,) arc-length fraction (material) of the section; t: time (s);
    surface: None (depth through the disk of the reference radius about the centre,
    :func:`disk_depth`) or (n, m, 3) the current positions of the boundary polygon of
    each point's section (:func:`polygon_depth`: to the body's current surface).
    Returns (n,) eps* = sum_k eps_k(t) mask_k exp(-xi_k / d_k).
    """
    off = points - centres
    q = off - xp.sum(off * axes, axis=-1, keepdims=True) * axes
    if surface is not None:
        voff = surface - centres[:, None, :]
        verts = voff - xp.sum(voff * axes[:, None, :], axis=-1, keepdims=True) * axes[:, None, :]
    amp = src.amplitude * schedule_factor(src, t, xp)
    masks = mask_fraction(s_frac, s_frac, src.mask, xp)  # (K, n)
    total = xp.zeros(points.shape[0])
    for k in range(src.count):
        u = src.direction[k]
        u_perp = u[None, :] - xp.sum(axes * u[None, :], axis=-1, keepdims=True) * axes
        ob = xp.sqrt(xp.sum(u_perp**2, axis=-1))
        g = u_perp / xp.maximum(ob, 1e-12)[:, None]
        xi = disk_depth(q, g, ob, radius, xp) if surface is None else \
            polygon_depth(q, g, ob, verts, xp)
        total = total + amp[k] * masks[k] * xp.exp(-xi / src.depth[k])
    return total


def section_eigenstrain(frames, t, src: SourceArrays, lit, table: SectionTable, radius,
                        xp=np):
    """Cross-section-reduced eigenstrain of each rod element (rod model).

    frames: (N, 3, 3) current element frames (columns d1, d2, d3 in lab components);
    lit: (K, N) lit fraction of each element per source; t: time (s).
    Returns mean axial eigenstrain (N,) and the eigen-curvature vector toward the
    centre of curvature in body components (N, 2) (its d1, d2 parts), in 1/m.
    """
    amp = src.amplitude * schedule_factor(src, t, xp)  # (K,)
    n = frames.shape[0]
    mean = xp.zeros(n)
    curv = xp.zeros((n, 2))
    for k in range(src.count):
        ub = xp.einsum("nij,i->nj", frames, src.direction[k])  # body components of u_k
        u_perp = ub[:, :2]
        ob2 = xp.sum(u_perp**2, axis=-1)
        ob = xp.sqrt(xp.where(ob2 > 1e-24, ob2, 1e-24))
        g = u_perp / ob[:, None]
        m, c = table(src.depth[k] * ob / radius, xp)
        e = amp[k] * lit[k]
        mean = mean + e * m
        curv = curv - (e * c / radius)[:, None] * g
    return mean, curv


def largest_eigen_curvature(scene: Scene) -> float:
    """The largest eigen-curvature (1/m) the scene's sources can give a section together
    (linear law, any obliquity, the schedules' largest factor): sum_k |eps_k| max c / R.
    How far a lit rod can curl, which a discretisation along it must follow."""
    R = scene.rod.radius
    ob = np.linspace(0.0, 1.0, 41)
    return sum(max(abs(f) for _, f in src.schedule) * abs(src.amplitude)
               * section_factors(effective_depth(src, scene.rod) * ob / R)[1].max() / R
               for src in scene.stimulus)


# --------------------------------------------------------------------------- finite eigenstrain
def eigenstretch(eps, nu_s):
    """Principal stretches of the eigenstrain tensor eps (D D - nu_s (I - D D)) taken as
    the stretch F_s = I + that tensor (the 3D model's multiplicative split): axial
    lambda_a = 1 + eps, transverse lambda_t = 1 - nu_s eps, and J_s = det F_s, each of
    eps's shape. Both models take F_s from here."""
    lam_a = 1.0 + eps
    lam_t = 1.0 - nu_s * eps
    return lam_a, lam_t, lam_a * lam_t**2


@dataclass(frozen=True)
class DiskRule:
    """A product rule on the unit disk in coordinates aligned with a source: x = sin(phi)
    across the ray (Gauss-Legendre in phi, weight cos(phi)) and y = cos(phi) eta along it
    (Gauss-Legendre in eta), so that the depth h - y of the exponential profile is
    smooth in both. Weights sum to pi."""

    x: np.ndarray  # (J,) across the ray
    y: np.ndarray  # (J,) along the ray (toward the source)
    w: np.ndarray  # (J,)


def disk_rule(n_phi: int = 12, n_eta: int = 10) -> DiskRule:
    """`DiskRule` with n_phi x n_eta points (the defaults reproduce the linear law's
    reduction to ~1e-6 for z >= 0.3, tests/test_stimulus.py)."""
    a, wa = np.polynomial.legendre.leggauss(n_phi)
    b, wb = np.polynomial.legendre.leggauss(n_eta)
    phi = 0.5 * math.pi * a
    h = np.cos(phi)
    x = np.repeat(np.sin(phi), n_eta)
    y = np.outer(h, b).ravel()
    # dA = dx dy = (cos(phi) dphi) (h deta)
    w = np.outer(0.5 * math.pi * wa * h * h, wb).ravel()
    return DiskRule(x, y, w)


def finite_section(frames, t, src: SourceArrays, lit, radius, nu_s, rule: DiskRule,
                   xp=np):
    """The 3D model's finite-eigenstrain law reduced to each rod element's section.

    frames: (N, 3, 3) element frames (columns d1, d2, d3, lab components); lit: (K, N);
    t: time (s); radius (m); nu_s: stimulus Poisson ratio; rule: points on the disk,
    aligned with the first source's ray in each section.

    A fibre at reference offset q (body components) sits at lambda_t q; with the
    section strains s = (kappa_1, kappa_2, sigma_3) its stretch is
    1 + b(q).s, b = (lambda_t q_2, -lambda_t q_1, 1), its nominal stress
    E w (b.s - eps*), w = J_s / lambda_a^2, so the section's loads (m_1, m_2, n_3) are
    K s - f with K = E int w b b^T dA, f = E int w eps* b dA. Returns, per element,

      mean (N,)        sigma_3 of the load-free section (the linear law's <eps*>),
      kstar (N, 3)     its curvature (kappa_1, kappa_2, 0), 1/m (the linear law's kappa*),
      axial (N,)       K_33 / E: the stretch stiffness over E (m^2; A when eps* = 0),
      bending (N, 2, 2)  the Schur complement K_bb - K_b3 K_3b / K_33 over E (m^4;
                       I 1 when eps* = 0): the bending stiffness with the stretch at
                       its own equilibrium (the rod is nearly inextensible, so the
                       stiffness centroid's shift off the axis costs no stretch energy).

    Relative to the linear law the loads are then m = E bending (kappa - kstar),
    n_3 = E axial (sigma_3 - mean), up to the coupling of the stretch to the bending about
    the shifted centroid, which is left out: the energy of a bent section is exact with
    the Schur complement, only the centreline's stretch under it is missed (the
    centroid shift times kappa - kstar: 0.057 R times it for one source at -0.19, a
    strain of ~3e-3 on the paper's rolling rod).

    A section whose first source's ray runs along its axis (|u_perp| = 0) takes its
    rule in the d1, d2 axes."""
    n = frames.shape[0]
    if src.count == 0:
        return (xp.zeros(n), xp.zeros((n, 3)), xp.full(n, math.pi * radius**2),
                xp.broadcast_to(math.pi * radius**4 / 4 * xp.eye(2), (n, 2, 2)))
    amp = src.amplitude * schedule_factor(src, t, xp)
    ub = [xp.einsum("nij,i->nj", frames, src.direction[k]) for k in range(src.count)]
    # the rule's frame: the first source's in-plane direction g and its normal e
    u0 = ub[0][:, :2]
    ob0 = xp.sqrt(xp.maximum(xp.sum(u0**2, axis=-1), 1e-24))
    g0 = xp.where((ob0 > 1e-9)[:, None], u0 / ob0[:, None], xp.array([0.0, 1.0]))
    e0 = xp.stack([g0[:, 1], -g0[:, 0]], axis=-1)
    q = radius * (rule.x[None, :, None] * e0[:, None, :]
                  + rule.y[None, :, None] * g0[:, None, :])  # (N, J, 2)
    q3 = xp.concatenate([q, xp.zeros(q.shape[:2] + (1,))], axis=-1)
    eps = xp.zeros(q.shape[:2])
    for k in range(src.count):
        u_perp = ub[k][:, :2]
        ob = xp.sqrt(xp.maximum(xp.sum(u_perp**2, axis=-1), 1e-24))
        g = xp.concatenate([u_perp / ob[:, None], xp.zeros((n, 1))], axis=-1)
        xi = disk_depth(q3, g[:, None, :], ob[:, None], radius, xp)
        eps = eps + (amp[k] * lit[k])[:, None] * xp.exp(-xi / src.depth[k])
    lam_a, lam_t, J_s = eigenstretch(eps, nu_s)
    wq = rule.w[None, :] * radius**2 * J_s / lam_a**2  # (N, J): weight x dA
    b = xp.stack([lam_t * q[..., 1], -lam_t * q[..., 0], xp.ones_like(eps)], axis=-1)
    K = xp.einsum("nj,nja,njb->nab", wq, b, b)
    f = xp.einsum("nj,nj,nja->na", wq, eps, b)
    s = xp.linalg.solve(K, f[..., None])[..., 0]
    bending = K[:, :2, :2] - K[:, :2, 2:3] * K[:, 2:3, :2] / K[:, 2:3, 2:3]
    kstar = xp.concatenate([s[:, :2], xp.zeros((n, 1))], axis=-1)
    return s[:, 2], kstar, K[:, 2, 2], bending
