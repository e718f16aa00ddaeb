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
    "point_eigenstrain",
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
                      xp=np):
    """Scalar eigenstrain eps*(x) at points of the current configuration (3D model).

    points, centres: (n, 3) current positions and the current centre of the cross-
    section each point belongs to; axes: (n, 3) unit current rod axis there;
    s_frac: (n,) arc-length fraction (material) of the section; t: time (s).
    Returns (n,) eps* = sum_k eps_k(t) mask_k exp(-xi_k / d_k).
    """
    off = points - centres
    q = off - xp.sum(off * axes, axis=-1, keepdims=True) * axes
    amp = src.amplitude * schedule_factor(src, t, xp)
    masks = mask_fraction(s_frac, s_frac, src.mask, xp)  # (K, n)
    total = xp.zeros(points.shape[0])
    for k in range(src.count):
        u = src.direction[k]
        u_perp = u[None, :] - xp.sum(axes * u[None, :], axis=-1, keepdims=True) * axes
        ob = xp.sqrt(xp.sum(u_perp**2, axis=-1))
        g = u_perp / xp.maximum(ob, 1e-12)[:, None]
        xi = disk_depth(q, g, ob, radius, xp)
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
