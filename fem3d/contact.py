"""Frictional contact of the rod's lateral surface with a rigid (inclined) plane.

Contact surface ("virtual circle").  The O-grid's lateral surface is a polygon
of ``n_around`` flat facets; rolling a polygon would add a bump and an impact
per facet (FINDINGS: 2.5 um for 24 segments).  Contact is therefore evaluated
at sample points of the *circle* the polygon approximates: on each lateral
facet, at bilinear coordinates (xi along the axis, eta around), the facet
point x(xi, eta) is offset along the facet's current outward unit normal n_c
by h = (sqrt(R^2 - s^2) - R cos(pi / n)) * (current / reference chord), s the
tangential coordinate from the chord's midpoint; in the reference (and under any
rigid motion) the sample points x_v = x + h n_c lie exactly on the cylinder of
radius R.  Each point carries the circle's surface area element as weight w
(2 Gauss points along the axis, ``n_circ`` midpoint points around per facet,
uniform in s with the arc-length Jacobian R / sqrt(R^2 - s^2)).

Normal law: pressure p = k_n s_g softplus(-g / s_g) (Pa) on the gap g = n . x_v
(the plane passes through the origin with unit normal n), a C-infinity
regularised penalty; s_g = 0.1 * the reference penetration; plus a dashpot
c_n (-dg/dt) acting only while touching (the gap rate over the time step,
from the previous converged positions), with the total kept >= 0.  Without
it the rod rings on the penalty spring (omega_c = sqrt(1.5 g / delta), about
4,000 rad/s for the paper's rods) and an error-controlled step resolves the
ringing forever; c_n is a fraction (``damping``, 1 = critical, as the rod
model's ``rod_model.contact_damping``) of the critical value of the rod
section on its contact strip, c_n = damping * 2 k_n / omega_c.

Stiffness from the scene's scales: the rod of weight per length q = rho g A
resting on a Winkler penalty foundation sinks by delta with
q = k_n (4/3) sqrt(2 R) delta^(3/2) (parabolic gap across the contact width);
k_n is chosen so that delta = ``penetration`` * R (default 2e-3, the rod model's
value); without gravity k_n = 1e-3 E / R. The rod model integrates the same foundation
across its sections (`rodmodel.contact.penalty_foundation` derives k_n and c_n for both).

Friction (Coulomb, mu): per sample point an elastic tangential penalty
k_t = ``stick_ratio`` * k_n (a stick predictor; stick distance = mu * delta /
stick_ratio, a numerical parameter) and a radial return:
tau_trial = tau_n - k_t P (x_v - x_v,n),  P = I - n n,
tau = tau_trial if |tau_trial| <= mu p, else mu p tau_trial / |tau_trial|.
tau (traction, Pa) is the slip history carried per contact point in the time-
step state (:class:`ContactState`); x_v,n is recomputed from the converged
nodal positions of the previous step.

The residual contribution (a force the body feels, moved to the left-hand side)
is r = -(d x_v / d X)^T (w (p n + tau)) per facet; its tangent (12 x 12 per
facet, unsymmetric in slip) comes from jax.jacfwd through the return mapping.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import kernels as kn  # noqa: F401  (enables float64 in JAX)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

__all__ = ["ContactLaw", "ContactSurface", "ContactState", "contact_law", "lateral_quads",
           "csr_positions"]


class ContactLaw(NamedTuple):
    """Parameters of the contact law (SI): normal (3,) unit plane normal; k_n
    (Pa/m) normal penalty; smooth (m) regularisation length of the gap; mu (-);
    k_t (Pa/m) tangential (stick) penalty; c_n (Pa s/m) normal dashpot."""

    normal: jnp.ndarray
    k_n: float
    smooth: float
    mu: float
    k_t: float
    c_n: float = 0.0


class ContactState(NamedTuple):
    """Per-contact-point history: tau (nf, np, 3) tangential traction (Pa) at
    the last converged step."""

    tau: np.ndarray


def contact_law(rod, ground, *, penetration: float = 2e-3, stick_ratio: float = 1.0,
                damping: float = 1.0, normal=None) -> ContactLaw:
    """Contact law of a scene's rod (``scene.rod``) on its ground
    (``scene.ground``), stiffness from the rod's weight, E and R (module doc)."""
    from rodmodel.scene import ground_frame

    from rodmodel.contact import penalty_foundation

    n = np.asarray(ground_frame(ground)[2] if normal is None else normal, dtype=float)
    found = penalty_foundation(rod, ground, penetration, damping)
    return ContactLaw(jnp.asarray(n), float(found.k_n), float(0.1 * found.delta),
                      float(ground.friction), float(stick_ratio * found.k_n), float(found.c_n))


def lateral_quads(mesh) -> tuple[np.ndarray, int]:
    """Lateral facets as node quadruples (nf, 4) in tensor order
    (layer l, k), (l, k+1), (l+1, k), (l+1, k+1), k counter-clockwise about +x
    in the reference section, and n_around.  Relies on the layer-major node
    numbering of :func:`fem3d.mesh.cylinder_mesh` (node = layer * ns + j)."""
    X = mesh.p
    x0 = X[0].min()
    first = np.flatnonzero(np.abs(X[0] - x0) < 1e-9 * np.ptp(X[0]))
    ns = first.size
    if not np.array_equal(first, np.arange(ns)):
        raise ValueError("mesh nodes are not numbered layer by layer (use cylinder_mesh)")
    n_layers = X.shape[1] // ns
    c = X[:, :ns].mean(axis=1)  # the section centre (the O-grid is symmetric)
    y, z = X[1, :ns] - c[1], X[2, :ns] - c[2]
    r = np.hypot(y, z)
    outer = np.flatnonzero(r > (1 - 1e-9) * r.max())
    ang = np.mod(np.arctan2(z[outer], y[outer]) + math.pi / 4 + 1e-9, 2 * math.pi)
    outer = outer[np.argsort(ang)]
    na = outer.size
    lay = np.arange(n_layers - 1)[:, None] * ns
    o0, o1 = outer[None, :], np.roll(outer, -1)[None, :]
    quads = np.stack([lay + o0, lay + o1, lay + ns + o0, lay + ns + o1], axis=-1)
    return quads.reshape(-1, 4), na


def csr_positions(pattern, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Positions in the CSR data array of the (rows, cols) entries (same shape);
    every pair must be in the pattern."""
    ndof = pattern.ndof
    keys = np.repeat(np.arange(ndof, dtype=np.int64), np.diff(pattern.indptr)) * ndof \
        + pattern.indices.astype(np.int64)
    want = rows.astype(np.int64) * ndof + cols.astype(np.int64)
    pos = np.searchsorted(keys, want)
    if not np.all(keys[np.minimum(pos, keys.size - 1)] == want):
        raise ValueError("contact entries outside the sparse pattern")
    return pos


def _facet_points(Xf, pts, h0, chord0):
    """Virtual-circle points (np, 3) of one facet with current nodes Xf (4, 3)."""
    xi, eta = pts[:, 0], pts[:, 1]
    N = jnp.stack([(1 - xi) * (1 - eta), (1 - xi) * eta, xi * (1 - eta), xi * eta], axis=1)
    dxi = jnp.stack([-(1 - eta), -eta, 1 - eta, eta], axis=1)
    deta = jnp.stack([-(1 - xi), 1 - xi, -xi, xi], axis=1)
    x = N @ Xf
    tx = dxi @ Xf
    te = deta @ Xf
    nc = jnp.cross(te, tx)
    nc = nc / jnp.sqrt(jnp.sum(nc * nc, axis=1, keepdims=True))
    scale = jnp.sqrt(jnp.sum(te * te, axis=1)) / chord0
    return x + (h0 * scale)[:, None] * nc


def _facet_residual(Xf, Xp, tau_n, pts, h0, w, chord0, law: ContactLaw, friction: bool,
                    inv_dt=0.0):
    xv = _facet_points(Xf, pts, h0, chord0)
    xvp = _facet_points(Xp, pts, h0, chord0)
    n = law.normal
    g = xv @ n
    pen = law.smooth * jax.nn.softplus(-g / law.smooth)
    touching = pen / (pen + law.smooth)
    p = law.k_n * pen - law.c_n * touching * (g - xvp @ n) * inv_dt
    p = jnp.maximum(p, 0.0)
    f = p[:, None] * n[None, :]
    tau = jnp.zeros_like(tau_n)
    if friction:
        d = xv - xvp
        dt_ = d - (d @ n)[:, None] * n[None, :]
        trial = tau_n - law.k_t * dt_  # the traction opposes the slip
        tn = jnp.sqrt(jnp.sum(trial * trial, axis=1) + (1e-30 * law.k_n * law.smooth) ** 2)
        lim = law.mu * p
        tau = jnp.where((tn <= lim)[:, None], trial, (lim / tn)[:, None] * trial)
        f = f + tau
    _, vjp = jax.vjp(lambda X: _facet_points(X, pts, h0, chord0), Xf)
    r = -vjp(w[:, None] * f)[0]
    return r.reshape(-1), (tau, p, g)


class ContactSurface:
    """The lateral surface's contact points on a mesh, their weights and the
    CSR scatter into a :class:`fem3d.kernels.SparsePattern`.

    ``surface.evaluate(x_nodes, x_prev, state, law)`` ->
    (r (ndof,), K_data (nnz,), tau (nf, np, 3), p (nf, np), gap (nf, np)) with
    x_nodes, x_prev (n_nodes, 3) current and previous-step positions (m)."""

    def __init__(self, mesh, radius: float, pattern, n_circ: int = 8):
        self.quads, self.n_around = lateral_quads(mesh)
        X = mesh.p.T
        nf = self.quads.shape[0]
        g = 0.5 / math.sqrt(3.0)
        eta = (np.arange(n_circ) + 0.5) / n_circ
        xi = np.array([0.5 - g, 0.5 + g])
        XI, ETA = np.meshgrid(xi, eta, indexing="ij")
        self.pts = np.stack([XI.ravel(), ETA.ravel()], axis=1)  # (np, 2)
        half = math.pi / self.n_around
        chord = 2 * radius * math.sin(half)
        s = (self.pts[:, 1] - 0.5) * chord
        self.h0 = np.sqrt(radius**2 - s**2) - radius * math.cos(half)
        self.chord0 = chord
        Q = X[self.quads]  # (nf, 4, 3)
        dx = np.linalg.norm(Q[:, 2] - Q[:, 0], axis=1)  # axial length of each facet
        w_pt = (0.5 / n_circ) * chord * radius / np.sqrt(radius**2 - s**2)  # (np,)
        self.w = dx[:, None] * w_pt[None, :]  # (nf, np) m^2
        self.npts = self.pts.shape[0]
        self.nf = nf
        self.radius = radius
        dofs = (3 * self.quads[:, :, None] + np.arange(3)).reshape(nf, 12)
        self.dofs = dofs
        rows = np.repeat(dofs[:, :, None], 12, axis=2)
        cols = np.repeat(dofs[:, None, :], 12, axis=1)
        self.pos = csr_positions(pattern, rows, cols).reshape(-1)
        self.nnz = pattern.nnz
        self.ndof = pattern.ndof
        self._fns = {}

    def zero_state(self) -> ContactState:
        return ContactState(np.zeros((self.nf, self.npts, 3)))

    def points(self, x_nodes) -> np.ndarray:
        """Virtual-circle contact points (nf, np, 3) at nodal positions (n, 3)."""
        f = jax.vmap(_facet_points, in_axes=(0, None, None, None))
        return np.asarray(f(jnp.asarray(x_nodes)[self.quads], self.pts, self.h0, self.chord0))

    def _fn(self, friction: bool):
        if friction not in self._fns:
            def one(Xf, Xp, tau_n, w, law, inv_dt):
                def fun(X):
                    r, aux = _facet_residual(X, Xp, tau_n, self.pts, self.h0, w, self.chord0,
                                             law, friction, inv_dt)
                    return r, (r, aux)
                K, (r, aux) = jax.jacfwd(fun, has_aux=True)(Xf)
                return r, K.reshape(12, 12), aux
            self._fns[friction] = jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, None, None)))
        return self._fns[friction]

    def evaluate(self, x_nodes, x_prev, state: ContactState, law: ContactLaw,
                 margin: float = 0.1, dt=None):
        """Contact residual and tangent over a time step dt (s) from the
        positions x_prev (``dt=None``: no normal damping, a static evaluation).
        Only facets with a node closer to the
        plane than ``margin`` * R are evaluated (padded to a multiple of 32 so
        that few shapes are compiled); the others carry no force and their
        tractions are reset to zero (they are out of contact)."""
        friction = law.mu > 0
        x_nodes = np.asarray(x_nodes)
        n = np.asarray(law.normal)
        fmin = (x_nodes @ n)[self.quads].min(axis=1)
        cand = np.flatnonzero(fmin < margin * self.radius)
        nc = cand.size
        tau_full = np.zeros((self.nf, self.npts, 3))
        p_full = np.zeros((self.nf, self.npts))
        g_full = np.full((self.nf, self.npts), np.inf)
        if nc == 0:
            return np.zeros(self.ndof), np.zeros(self.nnz), tau_full, p_full, g_full
        size = min(self.nf, -(-nc // 32) * 32) if nc <= self.nf else nc
        idx = np.concatenate([cand, np.full(size - nc, cand[0])])
        w = self.w[idx].copy()
        w[nc:] = 0.0
        Xf = jnp.asarray(x_nodes[self.quads[idx]])
        Xp = jnp.asarray(np.asarray(x_prev)[self.quads[idx]])
        inv_dt = 0.0 if dt is None else 1.0 / dt
        r, K, (tau, p, g) = self._fn(friction)(Xf, Xp, jnp.asarray(state.tau[idx]),
                                               jnp.asarray(w), law, inv_dt)
        r, K = np.asarray(r)[:nc], np.asarray(K)[:nc]
        R = np.bincount(self.dofs[cand].ravel(), weights=r.ravel(), minlength=self.ndof)
        Kd = np.bincount(self.pos.reshape(self.nf, -1)[cand].ravel(), weights=K.ravel(),
                         minlength=self.nnz)
        tau_full[cand] = np.asarray(tau)[:nc]
        p_full[cand] = np.asarray(p)[:nc]
        g_full[cand] = np.asarray(g)[:nc]
        return R, Kd, tau_full, p_full, g_full

    def _lumped(self, per_facet) -> np.ndarray:
        """(nf,) facet totals shared equally by each facet's four nodes: (n_nodes,)."""
        share = np.repeat(per_facet[:, None], 4, axis=1) / 4
        return np.bincount(self.quads.ravel(), weights=share.ravel(),
                           minlength=self.ndof // 3)

    def nodal_force(self, p) -> np.ndarray:
        """The ground's normal load (n_nodes,) (N) of pressures p (nf, npts), lumped to
        the facet nodes: where the rod stands (`rodmodel.measures.feet`)."""
        return self._lumped((p * self.w).sum(axis=1))

    def nodal_pressure(self, p) -> np.ndarray:
        """Contact pressure (n_nodes,) (Pa) averaged to the facet nodes
        (area-weighted), for output."""
        A = self._lumped(self.w.sum(axis=1))
        return np.where(A > 0, self.nodal_force(p) / np.maximum(A, 1e-300), 0.0)
