"""The 3D model's cross-section alone: a one-layer slice of the rod in generalized
plane strain, turning through the lit pattern at a steady spin and curvature.

What it is for: the rolling rod's section couples (elastic, Kelvin-Voigt, and the
latter's uniaxial part) with the 3D model's own law (fem3d.kernels: neo-Hookean with
the multiplicative eigenstretch, F-bar, incompatible modes, the viscous stress in
the natural configuration, pointwise or B-bar), at section resolutions a whole-rod
run cannot afford, so that the mesh question of the 3D reference (README, fem3d:
"The viscous stress's volumetric part") can be asked of the section alone.
validation.section has the same section in linear theory.

The slice: the O-grid section (fem3d.mesh) one hex layer thick, axis x, body frame
(d1, d2, d3) = (y, z, x).  Plane sections: every fibre's axial stretch is linear in
its current in-plane position c, Lambda = lambda_0 + kappa_1 c_2 - kappa_2 c_1 (the
rod's Darboux curvature kappa, the fibre strain of rodmodel.stimulus.finite_section),
so a node at X_x = +-h/2 sits at x = X_x Lambda(c); its in-plane displacement is the
same on both faces.  Unknowns: the in-plane displacements of the section's nodes and
lambda_0 (its axial force is zero); the section's rigid in-plane motions are pinned.
Inertia is left out (the section's own dynamics are ~1e5 times faster than the
rolling); the Kelvin-Voigt rate is BDF2 in time (second order).

Steady rolling in the body frame: the material turns at omega about the axis, so the
lab-steady light direction and curvature turn at -omega: g(t) = R(-omega t) g_0,
kappa(t) = R(-omega t) kappa_0.  The eigenstrain is the Eulerian field of
rodmodel.stimulus.point_eigenstrain at the current quadrature points (depth through the
reference-radius disk about the current centroid, or to the current boundary polygon
with ``surface_depth``, as fem3d.dynamics measures it).
Run from the unstrained section until the couples, turned back to the lab, are
steady.  Units SI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from fem3d import kernels as kn
from fem3d.dynamics import _assembler, _viscous_stresses
from fem3d.mesh import MeshResolution, cylinder_mesh, section_rim
from rodmodel.stimulus import point_eigenstrain, steady_source


@dataclass(frozen=True)
class SectionLoad:
    """The steady rolling kinematics a section sees (body components at t = 0).

    kappa: (2,) bending curvature (Darboux, d1 and d2, 1/m); omega: spin about the
    axis (rad/s); light: (2,) unit in-plane direction toward the source; obliquity:
    |u_perp|; amplitude: eps_k (schedule and mask included); depth: d_k (m)."""

    kappa: tuple
    omega: float
    light: tuple
    obliquity: float
    amplitude: float
    depth: float


def _turn(a, angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * a[0] - s * a[1], s * a[0] + c * a[1]])


class Slice:
    """The one-layer slice (module doc) of radius R and thickness h (m), the O-grid
    section with n_around edges around and n_radial rings, material ``mat``
    (fem3d.kernels.Material, beta its Kelvin-Voigt time), B-bar or pointwise viscous
    volumetric rate."""

    def __init__(self, radius: float, thickness: float, n_around: int, n_radial: int,
                 mat: kn.Material, viscous_bbar: bool = False, surface_depth: bool = True):
        self.radius, self.h, self.mat, self.bbar = radius, thickness, mat, viscous_bbar
        self.surface_depth = surface_depth
        self.mesh = cylinder_mesh(thickness, radius, MeshResolution(n_around, n_radial, 1))
        geo = kn.element_geometry(self.mesh)
        self.geometry_np = geo
        self.geometry = kn.ElementGeometry(*(jnp.asarray(a) for a in geo))
        self.edofs_np = kn.element_dofs(self.mesh)
        self.edofs = jnp.asarray(self.edofs_np)
        self.ndof = 3 * self.mesh.p.shape[1]
        self.pattern = kn.sparse_pattern(self.edofs_np, self.ndof)
        self.scatter = jnp.asarray(self.pattern.scatter)
        self.ne = self.mesh.t.shape[1]
        Xq, _ = kn.get_quadrature(kn.RefHex, 2)
        self.N, _ = kn._shape(Xq.T)  # (nq, 8)
        self.ns = self.mesh.p.shape[1] // 2  # section nodes; layer 0 then layer 1
        P = self.mesh.p
        self.Y, self.Z = P[1, :self.ns], P[2, :self.ns]
        self.Xx = P[0]  # -h/2 or +h/2
        self.rim = section_rim(P.T[:self.ns])  # the lateral nodes, in order around
        centre = int(np.argmin(np.hypot(self.Y, self.Z)))
        # reduced unknowns: (u_y, u_z) of each section node, then lambda_0
        self.n_red = 2 * self.ns + 1
        self.fixed = np.array([2 * centre, 2 * centre + 1])
        self.free = np.setdiff1d(np.arange(self.n_red), self.fixed)
        # the section's mean rotation about the axis is held by a multiplier on the
        # volume-weighted rotation mode (-Z, Y): its reaction is the in-plane force
        # density of a twisting moment that varies along the rod (m_3' + (kappa x m)_3
        # = 0 in the rod's moment balance), not a point load at one node
        vol = np.zeros(self.mesh.p.shape[1])
        np.add.at(vol, self.mesh.t.T, np.einsum("qa,eq->ea", self.N, geo.wdet))
        w = vol[:self.ns] + vol[self.ns:]
        self.rotation = np.zeros(self.n_red)
        self.rotation[0:2 * self.ns:2] = -w * self.Z
        self.rotation[1:2 * self.ns:2] = w * self.Y
        self._assemble = _assembler(True, False, viscous_bbar)
        self.wdet = geo.wdet

    # ------------------------------------------------------------ kinematics
    def _map(self, kappa):
        """u = T r + u0 for the curvature kappa (2,): T (ndof, n_red) sparse, u0 (ndof,)."""
        ns, n = self.ns, 2 * self.ns
        rows, cols, vals = [], [], []
        u0 = np.zeros(self.ndof)
        for layer in (0, 1):
            nodes = np.arange(ns) + layer * ns
            Xx = self.Xx[nodes]
            j = np.arange(ns)
            # in-plane displacements shared by both faces
            rows += [3 * nodes + 1, 3 * nodes + 2]
            cols += [2 * j, 2 * j + 1]
            vals += [np.ones(ns), np.ones(ns)]
            # x = X_x Lambda(c): u_x = X_x (lambda_0 + k1 (Z + u_z) - k2 (Y + u_y) - 1)
            rows += [3 * nodes, 3 * nodes, 3 * nodes]
            cols += [2 * j, 2 * j + 1, np.full(ns, n)]
            vals += [-Xx * kappa[1], Xx * kappa[0], Xx]
            u0[3 * nodes] = Xx * (kappa[0] * self.Z - kappa[1] * self.Y - 1.0)
        T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.ndof, self.n_red))
        return T, u0

    def quadrature_positions(self, u):
        """Current quadrature-point positions (ne, nq, 3) (m)."""
        x = (self.mesh.p.T.ravel() + u).reshape(-1, 3)[self.mesh.t.T]
        return np.einsum("qa,eai->eqi", self.N, x)

    def eigenstrain(self, u, load: SectionLoad, t: float):
        """Eulerian eigenstrain (ne, nq) at the current quadrature points at time t, the
        depth through the reference-radius disk about the current centroid or, with
        ``surface_depth``, to the section's current boundary polygon (as
        fem3d.dynamics measures it)."""
        xq = self.quadrature_positions(u)
        points = xq.reshape(-1, 3)
        n = points.shape[0]
        c = np.sum(self.wdet[..., None] * xq, axis=(0, 1)) / np.sum(self.wdet)
        # the one source, turned into the body frame: in-plane direction g, the rest
        # along the axis x
        g = _turn(load.light, -load.omega * t)
        ob = load.obliquity
        src = steady_source([math.sqrt(max(1.0 - ob**2, 0.0)), ob * g[0], ob * g[1]],
                            load.amplitude, load.depth)
        surface = None
        if self.surface_depth:
            rim = (self.mesh.p.T[:self.ns] + u.reshape(-1, 3)[:self.ns])[self.rim]
            surface = np.broadcast_to(rim, (n,) + rim.shape)
        eps = point_eigenstrain(points, np.broadcast_to(c, (n, 3)),
                                np.broadcast_to([1.0, 0.0, 0.0], (n, 3)), np.full(n, 0.5), t,
                                src, self.radius, np, surface)
        return eps.reshape(xq.shape[:2])

    # ------------------------------------------------------------ stepping
    def _system(self, u, modes, eps, qn, c, w):
        R, Kd, modes, _ = self._assemble(
            jnp.asarray(u), modes, self.geometry, self.edofs, self.scatter,
            (jnp.asarray(eps), jnp.asarray(qn), jnp.asarray(w)), (self.mat, c),
            nnz=self.pattern.nnz)
        return np.asarray(R), kn.to_csr(np.asarray(Kd), self.pattern), modes

    def _q(self, u, modes):
        return np.concatenate([u[self.edofs_np].reshape(self.ne, 8, 3),
                               np.asarray(modes.alpha)], axis=1)

    def roll(self, load: SectionLoad, steps_per_turn: int = 48, turns: float = 1.5,
             tol: float = 1e-9, max_iter: int = 30):
        """Steady rolling from the unstrained section.  Returns a dict of the couples
        (elastic, viscous, viscous_uniaxial: (n_steps, 2), N m, (m_1, m_2) turned back to
        the lab frame of t = 0), t (n_steps,), lambda_0 (n_steps,), the last state's
        eigenstrain (ne, nq) and the Newton iterations per step."""
        dt = 2.0 * math.pi / abs(load.omega) / steps_per_turn
        n_steps = int(round(turns * steps_per_turn))
        r = np.zeros(self.n_red)
        r[-1] = 1.0
        modes = kn.zero_state(self.ne, self.ndof)
        T, u0 = self._map(np.asarray(load.kappa, float))
        u = T @ r + u0
        qn = self._q(u, modes)
        qnn = None
        out = {k: [] for k in ("t", "elastic", "viscous", "viscous_uniaxial", "lambda_0",
                               "iterations")}
        for n in range(1, n_steps + 1):
            t = n * dt
            kap = _turn(load.kappa, -load.omega * t)
            T, u0 = self._map(kap)
            # the rate: BDF2, (3 q - 4 q_n + q_n-1) / 2 dt = c (q - q_n) + w (backward
            # Euler on the first step)
            if qnn is None:
                c, w = 1.0 / dt, np.zeros_like(qn)
            else:
                c, w = 1.5 / dt, (qnn - qn) / (2.0 * dt)
            for it in range(max_iter):
                u = T @ r + u0
                eps = self.eigenstrain(u, load, t)
                R, K, new_modes = self._system(u, modes, eps, qn, c, w)
                Rr = T.T @ R
                Kr = (T.T @ K @ T).tocsc()
                f = self.free
                a = self.rotation[f]
                bordered = sp.bmat([[Kr[f][:, f], a[:, None]], [a[None, :], None]]).tocsc()
                rhs = np.concatenate([-Rr[f], [-a @ r[f]]])
                dr = np.zeros_like(r)
                dr[f] = splu(bordered).solve(rhs)[:-1]
                r = r + dr
                modes = new_modes
                if np.max(np.abs(dr[:-1])) < tol * self.radius and abs(dr[-1]) < tol:
                    break
            else:
                raise RuntimeError(f"section slice: Newton did not converge at step {n}")
            u = T @ r + u0
            eps = self.eigenstrain(u, load, t)
            _, _, modes = self._system(u, modes, eps, qn, c, w)
            q = self._q(u, modes)
            m = self.couples(u, modes, eps, q, c * (q - qn) + w)
            back = lambda a: _turn(a, load.omega * t)  # noqa: E731
            for k in ("elastic", "viscous", "viscous_uniaxial"):
                out[k].append(back(m[k]))
            out["t"].append(t)
            out["lambda_0"].append(r[-1])
            out["iterations"].append(it + 1)
            qnn, qn = qn, q
        res = {k: np.asarray(v) for k, v in out.items()}
        res["eps"] = eps
        return res

    def free_curvature(self, amplitude: float, light=(0.0, 1.0), obliquity: float = 1.0,
                       depth: float = None, guess=None, tol: float = 1e-7):
        """The section's load-free curvature under a steady light (no spin, no rate):
        kappa* (2,) (Darboux, 1/m) where its elastic couple vanishes, and the tangent
        bending stiffness d m / d kappa there (2, 2) (N m^2), by Newton with difference
        derivatives.  depth: d_k (m), default the radius; guess: the start (default the
        linear law's kappa*)."""
        from rodmodel.stimulus import section_factors

        d = self.radius if depth is None else depth

        def couple(k):
            # one quasi-static step: a spin so slow that the Kelvin-Voigt rate vanishes,
            # and one whole turn, so the light and the curvature end where they began
            ld = SectionLoad(tuple(k), 1e-9, tuple(light), obliquity, amplitude, d)
            return self.roll(ld, steps_per_turn=1, turns=1.0)["elastic"][-1]

        if guess is None:
            centre = -(amplitude * section_factors(d * obliquity / self.radius)[1][0]
                       / self.radius) * np.asarray(light, float)
            guess = np.array([-centre[1], centre[0]])
        k = np.asarray(guess, float)
        scale = self.mat.mu * math.pi * self.radius**4 * max(np.linalg.norm(k), 1.0)
        for _ in range(8):
            m = couple(k)
            h = 1e-4 * max(np.linalg.norm(k), 1.0)
            J = np.stack([(couple(k + h * e) - m) / h for e in np.eye(2)], axis=1)
            k = k - np.linalg.solve(J, m)
            if np.linalg.norm(m) < tol * scale:
                return k, J
        raise RuntimeError("section slice: the free curvature did not converge")

    def couples(self, u, modes, eps, q, qd):
        """Bending couples (m_1, m_2) (N m) of the slice's stresses about its centroid:
        elastic (F-bar, as the elements carry it), viscous and its uniaxial part."""
        uj = jnp.asarray(u)
        P_el = np.asarray(kn.quadrature_stress(uj, modes.alpha, self.geometry, self.edofs,
                                               jnp.asarray(eps), self.mat))
        P_v, P_u = (np.asarray(a) for a in _viscous_stresses(
            jnp.asarray(q), jnp.asarray(qd), self.geometry, self.mat, jnp.asarray(eps),
            bbar=self.bbar))
        xq = self.quadrature_positions(u)
        c = np.sum(self.wdet[..., None] * xq, axis=(0, 1)) / np.sum(self.wdet)
        arm = xq - c
        dA = self.wdet / self.h  # the two stations' mean traction over the section

        def couple(P):
            M = np.sum(np.cross(arm, P[..., :, 0]) * dA[..., None], axis=(0, 1))
            return np.array([M[1], M[2]])  # about d1 = y, d2 = z

        return dict(elastic=couple(P_el), viscous=couple(P_v), viscous_uniaxial=couple(P_u))
