"""Implicit dynamics: generalized-alpha (Chung & Hulbert 1993) with force
averaging, consistent mass, Kelvin-Voigt damping, gravity/pushes, frictional
plane contact and the Eulerian stimulus eigenstrain.

Time stepping from t_n to t_{n+1} = t_n + dt, unknown u_{n+1} (Newmark):

    a_{n+1} = (u_{n+1} - u_n - dt v_n) / (beta dt^2) - (1/(2 beta) - 1) a_n
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})

and the balance, forces averaged between the two ends of the step,

    M ((1 - a_m) a_{n+1} + a_m a_n) + (1 - a_f) G_{n+1} + a_f G_n = 0,
    G = f_int(u, v) + f_contact(u) - f_ext(t),

with a_m = (2 rho_inf - 1)/(rho_inf + 1), a_f = rho_inf/(rho_inf + 1),
gamma = 1/2 - a_m + a_f, beta = (1 - a_m + a_f)^2 / 4 (second order,
unconditionally stable for linear problems, high-frequency spectral radius
rho_inf; rho_inf = 1 is the energy-conserving trapezoidal rule).  G_n is
stored in the state, so the state at t_{n+1} is complete and consistent
(mode amplitudes, contact tractions, stresses all at u_{n+1}).

* f_int: hex8 with incompatible modes + F-bar (:mod:`fem3d.kernels`), elastic
  plus the Kelvin-Voigt viscous force at the Newmark velocity; the 9 mode
  amplitudes per element get their own Newmark rates (massless), so the
  viscous stress acts on the rate of the total (enhanced) strain.
* f_ext = M (g + a_push(t)) (the consistent mass times a uniform acceleration
  is the consistent body load).
* Eigenstrain: the Eulerian field of :func:`rodmodel.stimulus.point_eigenstrain`
  evaluated at the current quadrature points, with section centres (volume-
  weighted centroids of the quadrature points of each axial Gauss station) and
  axes (central differences of those centres) of the current Newton iterate:
  the residual at an iterate uses the field of that iterate (so the converged
  state is exact); the tangent leaves d eps / d u out unless the model is
  built with ``eigenstrain_tangent`` (then a matrix-free JAX product, solved
  by GMRES preconditioned with the factorised sparse tangent: exact Newton,
  but measured not to pay, see :class:`DynamicModel`).
  With a response time tau_r > 0 the material eigenstrain relaxes exactly for
  a field held over the step: eps_{n+1} = f + (eps_n - f) exp(-dt / tau_r).
* Newton with a backtracking line search on ||r|| (full Newton by default;
  with ``reuse_ratio`` > 0, modified Newton: the factorization is kept across
  iterations and steps while the residual falls at least by that factor per
  iteration, refreshed otherwise, invalidated when dt changes), step halving
  on non-convergence, and :class:`ConvergenceError` below ``dt_min``.
* Step size from the local error (Zienkiewicz & Xie 1991,
  :meth:`Integrator.error_ratio`): steps whose error exceeds the tolerance
  are redone shorter; the next step is the one that meets it (growth at most
  ``grow``, none after a step that needed more than ``easy_iterations``).
* Incompatible modes: one element evaluation per assembly, the mode
  equations converging with the global Newton iteration.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import partial
from typing import Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import kernels as kn
from .contact import ContactLaw, ContactState, ContactSurface
from .mesh import section_rim

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

try:  # pragma: no cover - platform dependent
    import pypardiso as _pypardiso
except Exception:  # noqa: BLE001
    _pypardiso = None

__all__ = ["GeneralizedAlpha", "DynState", "StepStats", "ConvergenceError", "Factorization",
           "DynamicModel", "Integrator", "StepControl"]


class ConvergenceError(RuntimeError):
    """The time step fell below the floor without Newton converging; ``t``,
    ``dt`` and ``residual`` say where."""

    def __init__(self, msg, t, dt, residual):
        super().__init__(msg)
        self.t, self.dt, self.residual = t, dt, residual


@dataclass(frozen=True)
class GeneralizedAlpha:
    """Chung-Hulbert parameters from the high-frequency spectral radius rho_inf in [0, 1]."""

    rho_inf: float = 0.8

    def __post_init__(self):
        if not 0.0 <= self.rho_inf <= 1.0:
            raise ValueError(f"rho_inf must be in [0, 1], got {self.rho_inf}")

    @property
    def alpha_m(self):
        return (2 * self.rho_inf - 1) / (self.rho_inf + 1)

    @property
    def alpha_f(self):
        return self.rho_inf / (self.rho_inf + 1)

    @property
    def gamma(self):
        return 0.5 - self.alpha_m + self.alpha_f

    @property
    def beta(self):
        return 0.25 * (1 - self.alpha_m + self.alpha_f) ** 2


class Factorization:
    """LU of a CSR matrix on a fixed pattern, reusable for many solves:
    pypardiso (MKL, symbolic analysis kept across refactorizations) when it
    imports, SuperLU otherwise."""

    def __init__(self):
        self._ps = _pypardiso.PyPardisoSolver(mtype=11) if _pypardiso is not None else None
        self._analysed = False
        self.A = None
        self._lu = None
        self.count = 0

    def factorize(self, A: sp.csr_matrix):
        self.A = A
        self.count += 1
        if self._ps is not None:
            A.sort_indices()
            self._ps.set_iparm(12, 0)
            self._ps.set_phase(22 if self._analysed else 12)
            self._ps._call_pardiso(A, np.zeros((A.shape[0], 1)))
            self._analysed = True
        else:
            self._lu = spla.splu(A.tocsc())

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._ps is not None:
            self._ps.set_phase(33)
            return np.asarray(self._ps._call_pardiso(self.A, np.asfortranarray(b[:, None])))[:, 0]
        return self._lu.solve(b)

    def release(self):
        if self._ps is not None and self._analysed:
            self._ps.free_memory(everything=True)
            self._analysed = False


@dataclass
class DynState:
    """Complete time-step state (numpy arrays, SI).

    t (s); u, v, a (ndof,) displacement (m), velocity, acceleration;
    modes: :class:`fem3d.kernels.ModeState` at u; mode_v, mode_a (ne, 9)
    mode-amplitude rates; eps (ne, nq) material eigenstrain; contact:
    :class:`fem3d.contact.ContactState`; G (ndof,) the force vector
    f_int + f_contact - f_ext at t (force averaging); pressure (nf, np)
    contact pressure at the contact points (Pa, output)."""

    t: float
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    modes: kn.ModeState
    mode_v: np.ndarray
    mode_a: np.ndarray
    eps: np.ndarray
    contact: Optional[ContactState]
    G: np.ndarray
    pressure: Optional[np.ndarray] = None

    def arrays(self) -> dict:
        """Flat dict of numpy arrays (checkpoint)."""
        d = dict(t=np.float64(self.t), u=self.u, v=self.v, a=self.a,
                 mode_u=np.asarray(self.modes.u), mode_alpha=np.asarray(self.modes.alpha),
                 mode_S=np.asarray(self.modes.S), mode_d=np.asarray(self.modes.d),
                 mode_v=self.mode_v, mode_a=self.mode_a, eps=self.eps, G=self.G)
        if self.contact is not None:
            d["contact_tau"] = self.contact.tau
            d["pressure"] = self.pressure
        return d

    @classmethod
    def from_arrays(cls, d, n_elements: int) -> "DynState":
        alpha = jnp.asarray(d["mode_alpha"])
        S = d["mode_S"] if "mode_S" in d else np.zeros(  # checkpoints before 2026-12
            (n_elements, 3 * kn.N_MODES, 3 * kn.N_NODES))
        dd = d["mode_d"] if "mode_d" in d else np.zeros((n_elements, 3 * kn.N_MODES))
        modes = kn.ModeState(jnp.asarray(d["mode_u"]), alpha, jnp.asarray(S), jnp.asarray(dd))
        contact = ContactState(np.asarray(d["contact_tau"])) if "contact_tau" in d else None
        return cls(float(d["t"]), np.asarray(d["u"]), np.asarray(d["v"]), np.asarray(d["a"]),
                   modes, np.asarray(d["mode_v"]), np.asarray(d["mode_a"]), np.asarray(d["eps"]),
                   contact, np.asarray(d["G"]),
                   np.asarray(d["pressure"]) if "pressure" in d else None)


@dataclass
class StepStats:
    steps: int = 0
    rejected: int = 0
    iterations: int = 0
    factorizations: int = 0
    assemblies: int = 0
    time_assembly: float = 0.0
    time_contact: float = 0.0
    time_factor: float = 0.0
    time_solve: float = 0.0
    time_eps: float = 0.0
    krylov_iterations: int = 0


def _dyn_system(visc: bool, eps_jacobian: bool, bbar: bool = False):
    """Element system elastic + Kelvin-Voigt viscous at the Newmark rate
    qdot = c (q - q_n) + w; eargs = (eps, q_n, w), params = (mat, c); with
    ``eps_jacobian`` also the force per unit eigenstrain (33, nq) (elastic and
    viscous: the viscous stress is measured in the eigenstrained configuration).

    The viscous part is structured like the elastic one: per quadrature point
    P_v(H, c (H - H_n) + W, eps) (:func:`fem3d.kernels.viscous_piola`) with its
    9 x 9 derivative from jax.jacfwd, contracted with the shape gradients; with
    ``bbar`` at the element's mean volumetric rate tr, the derivative at fixed tr
    plus the rank-one part through tr, (sum_q wdet B_q dP_q/dtr) (x)
    (sum_p wdet B_p dtr_p/dH_p) / volume (same result as
    :func:`fem3d.kernels.element_viscous_residual` and its
    jacfwd, much cheaper)."""
    def system(q, geo, eargs, params):
        eps, qn, w = eargs
        mat, c = params
        out = kn.element_elastic_system(q, geo, eps, mat, True, eps_jacobian)
        r, K = out[0], out[1]
        rest = tuple(out[2:])
        if visc:
            B = geo.B
            H = jnp.einsum("ai,qak->qik", q, B)
            Hn = jnp.einsum("ai,qak->qik", qn, B)
            W = jnp.einsum("ai,qak->qik", w, B)
            I = jnp.eye(3)
            wd = geo.wdet
            vol = jnp.sum(wd)
            pv = lambda H_, Hn_, W_, e_, t_: kn.viscous_piola(  # noqa: E731
                I + H_, c * (H_ - Hn_) + W_, e_, mat, t_ if bbar else None)
            trace = lambda H_, Hn_, W_, e_: kn.natural_rate_trace(  # noqa: E731
                I + H_, c * (H_ - Hn_) + W_, e_, mat.nu_s)
            tr = (jnp.sum(wd * jax.vmap(trace)(H, Hn, W, eps)) / vol * jnp.ones_like(eps)
                  if bbar else jnp.zeros_like(eps))
            P = jax.vmap(pv)(H, Hn, W, eps, tr)
            D = jax.vmap(jax.jacfwd(pv))(H, Hn, W, eps, tr)  # (nq, 3, 3, 3, 3)
            rv = jnp.einsum("q,qik,qak->ai", wd, P, B)
            Kv = jnp.einsum("q,qak,qikjl,qbl->aibj", wd, B, D, B)
            if bbar:  # the rank-one part through the element's mean volumetric rate
                dP_dtr = jax.vmap(jax.jacfwd(pv, argnums=4))(H, Hn, W, eps, tr)  # (nq, 3, 3)
                dtr_dH = jax.vmap(jax.jacfwd(trace))(H, Hn, W, eps)  # (nq, 3, 3)
                G = jnp.einsum("q,qik,qak->ai", wd, dP_dtr, B)
                Kv = Kv + jnp.einsum("ai,bj->aibj", G,
                                     jnp.einsum("q,qjl,qbl->bj", wd, dtr_dH, B) / vol)
            n = 3 * kn.N_Q
            r = r + rv.reshape(n)
            K = K + Kv.reshape(n, n)
            if eps_jacobian:
                De = jax.vmap(jax.jacfwd(pv, argnums=3))(H, Hn, W, eps, tr)  # (nq, 3, 3)
                Ev = jnp.einsum("q,qik,qak->aiq", wd, De, B)
                if bbar:
                    dtr_de = jax.vmap(jax.grad(trace, argnums=3))(H, Hn, W, eps)  # (nq,)
                    Ev = Ev + jnp.einsum("ai,q->aiq", G, wd * dtr_de / vol)
                rest = (rest[0] + Ev.reshape(n, -1),) + rest[1:]
        return (r, K) + rest
    return system


_ASSEMBLERS = {}


def _assembler(visc: bool, eps_jacobian: bool, bbar: bool = False):
    key = (visc, eps_jacobian, bbar)
    if key not in _ASSEMBLERS:
        # one pass: the modes converge with the global Newton iteration instead of
        # an inner loop per assembly (light-angle, coarse mesh: 2-3 element
        # evaluations per assembly before)
        _ASSEMBLERS[key] = kn.make_assembler(_dyn_system(*key), one_pass=True,
                                             eps_jacobian=eps_jacobian)
    return _ASSEMBLERS[key]


@jax.jit
def _energy(u, alpha, geometry, edofs, eps, mat):
    q = jnp.concatenate([u[edofs].reshape(-1, kn.N_NODES, 3), alpha], axis=1)
    return jnp.sum(jax.vmap(kn.element_energy, in_axes=(0, 0, 0, None))(q, geometry, eps, mat))


_energy_eps = jax.jit(jax.grad(_energy, argnums=4))


@partial(jax.jit, static_argnames="bbar")
def _viscous_forces(q, qd, geometry, mat, eps, bbar=False):
    return jax.vmap(partial(kn.element_viscous_residual, bbar=bbar), in_axes=(0, 0, 0, None, 0))(
        q, qd, geometry, mat, eps)


@partial(jax.jit, static_argnames="bbar")
def _viscous_split(q, qd, geometry, mat, eps, bbar=False):
    return jax.vmap(partial(kn.element_viscous_split, bbar=bbar), in_axes=(0, 0, 0, None, 0))(
        q, qd, geometry, mat, eps)


@partial(jax.jit, static_argnames="bbar")
def _viscous_stresses(q, qd, geometry, mat, eps, bbar=False):
    """The Kelvin-Voigt first Piola stress at each quadrature point (ne, nq, 3, 3) and
    its uniaxial part (:func:`kernels.uniaxial_viscous_piola`)."""
    def one(q, qd, geo, e):
        F = kn.deformation_gradient(q, geo.B)
        Fdot = jnp.einsum("ai,qak->qik", qd, geo.B)
        return (kn.element_viscous_piola(F, Fdot, e, mat, geo.wdet, bbar),
                kn.uniaxial_viscous_piola(F, Fdot, e, mat))
    return jax.vmap(one)(q, qd, geometry, eps)


class DynamicModel:
    """The spatial model of a scene: mesh, material, mass, loads, contact and
    stimulus, with the lab-frame reference coordinates of the mesh.

    Parameters
    ----------
    mesh : skfem.MeshHex in lab coordinates (reference configuration)
    mat : kernels.Material (beta = Kelvin-Voigt time)
    rho : density (kg/m^3)
    gravity : (3,) lab gravity vector (m/s^2)
    law : ContactLaw or None (no ground)
    stimulus : JAX-traceable callable (points (n, 3), centres (n, 3), axes (n, 3),
        s_frac (n,), t, surface=None) -> eps field (n,) at current points whose section
        centres and unit axes are given (e.g. :func:`rodmodel.stimulus.point_eigenstrain`
        with xp = jax.numpy), surface (n, m, 3) each point's section boundary polygon
        (current positions) when ``surface_depth``, or None
    response_time : tau_r (s)
    pushes : list of (start, duration, (3,) lab acceleration)
    radius : rod radius R (m)
    surface_depth : measure the eigenstrain's depth to each section's current
        boundary polygon (``fem3d.surface_depth``) instead of through the disk of the
        reference radius about its current centre
    eigenstrain_tangent : put d f / d eps d eps / d u (the Eulerian eigenstrain
        moves with the material) into the Newton step, by GMRES preconditioned
        with the sparse tangent.  Off by default: measured on light-angle
        (coarse mesh, 0-0.1 s, one core each) it saves 8% of the Newton
        iterations (473 against 514) but costs as much in Krylov solves and the
        element eigenstrain Jacobian (249.5 s against 240.9 s); without it the
        converged state is the same (the residual uses the field of each iterate).
    """

    def __init__(self, mesh, mat: kn.Material, rho: float, gravity, radius: float, *,
                 law: Optional[ContactLaw] = None, stimulus=None, response_time: float = 0.0,
                 pushes=(), n_circ: int = 8, eigenstrain_tangent: bool = False,
                 viscous_bbar: bool = False, surface_depth: bool = True):
        self.mesh = mesh
        self.mat = mat
        self.rho = float(rho)
        self.radius = float(radius)
        self.gravity = np.asarray(gravity, dtype=float)
        self.law = law
        self.stimulus = stimulus
        self.response_time = float(response_time)
        self.pushes = list(pushes)
        self.geometry_np = kn.element_geometry(mesh)
        self.geometry = kn.ElementGeometry(*(jnp.asarray(x) for x in self.geometry_np))
        edofs = kn.element_dofs(mesh)
        self.edofs_np = edofs
        self.ndof = 3 * mesh.nvertices
        self.pattern = kn.sparse_pattern(edofs, self.ndof)
        self.edofs = jnp.asarray(edofs)
        self.scatter = jnp.asarray(self.pattern.scatter)
        self.ne = mesh.nelements
        self.nq = self.geometry_np.wdet.shape[1]
        self.visc = mat.beta > 0
        self.eigenstrain_tangent = bool(eigenstrain_tangent and stimulus is not None)
        self.viscous_bbar = bool(viscous_bbar)
        self._assemble = _assembler(self.visc, self.eigenstrain_tangent, self.viscous_bbar)
        # consistent mass on the same pattern
        from skfem.quadrature import get_quadrature
        from skfem.refdom import RefHex
        Xq, _ = get_quadrature(RefHex, 2)
        self.N, _ = kn._shape(Xq.T)  # (nq, 8)
        Me = self.rho * np.einsum("eq,qa,qb->eab", self.geometry_np.wdet, self.N, self.N)
        Me = np.einsum("eab,ij->eaibj", Me, np.eye(3)).reshape(self.ne, 24, 24)
        self.M_data = np.bincount(self.pattern.scatter, weights=Me.ravel(),
                                  minlength=self.pattern.nnz)
        self.M = kn.to_csr(self.M_data, self.pattern)
        self.mass = float(self.M_data.sum() / 3.0)
        self.node_mass = np.asarray(self.M.sum(axis=1)).ravel()[0::3]
        self.contact = ContactSurface(mesh, radius, self.pattern, n_circ) if law is not None else None
        # Gauss stations along the axis (section centres for the Eulerian field)
        xq = self.geometry_np.xq
        self.xq = xq
        xs = np.round(xq[..., 0] / (np.ptp(mesh.p[0]) * 1e-9)).astype(np.int64)
        ux, self.station = np.unique(xs, return_inverse=True)
        self.station = self.station.reshape(xq.shape[:2])
        self.n_stations = ux.size
        self.station_w = np.bincount(self.station.ravel(), weights=self.geometry_np.wdet.ravel(),
                                     minlength=self.n_stations)
        x0, x1 = mesh.p[0].min(), mesh.p[0].max()
        self.s_frac = (xq[..., 0] - x0) / (x1 - x0)
        # node layers (for the centreline output)
        ns = int(np.sum(np.abs(mesh.p[0] - x0) < 1e-9 * (x1 - x0)))
        self.n_section_nodes = ns
        self.n_layers = mesh.nvertices // ns
        self.surface_depth = bool(surface_depth)
        if self.surface_depth:
            # each Gauss station's boundary polygon: the lateral nodes of its two node
            # layers (in order around), interpolated to the station's place along x
            P = mesh.p.T.reshape(self.n_layers, ns, 3)
            self.rim = section_rim(P[0])
            xl = P[:, 0, 0]
            xs_station = np.bincount(self.station.ravel(), weights=(self.geometry_np.wdet * xq[
                ..., 0]).ravel(), minlength=self.n_stations) / self.station_w
            L = np.clip(np.searchsorted(xl, xs_station) - 1, 0, self.n_layers - 2)
            self.station_layer = L
            self.station_xi = (xs_station - xl[L]) / (xl[L + 1] - xl[L])
        if stimulus is not None:
            self._field = jax.jit(self._field_at)
            self._field_rate = jax.jit(
                lambda u, v, t: jax.jvp(self._field_at, (u, t), (v, jnp.ones_like(t)))[1])

            def coupling(u, t, Ec, du):
                de = jax.jvp(lambda u_: self._field_at(u_, t), (u,), (du,))[1]
                f = jnp.einsum("eaq,eq->ea", Ec, de)
                return jnp.zeros(self.ndof).at[self.edofs.reshape(-1)].add(f.reshape(-1))

            self._coupling = jax.jit(coupling)

    # ----------------------------------------------------------- kinematics
    def positions(self, u) -> np.ndarray:
        """Current nodal positions (n_nodes, 3)."""
        return self.mesh.p.T + u.reshape(-1, 3)

    def sections(self, xq_cur):
        """Section centres and unit axes (n_stations, 3) of the Gauss stations
        from current quadrature-point positions xq_cur (ne, nq, 3) (JAX,
        differentiable): volume-weighted centroids, axes by central
        differences (one-sided at the ends)."""
        w = jnp.asarray(self.geometry_np.wdet.ravel())
        c = jax.ops.segment_sum(w[:, None] * xq_cur.reshape(-1, 3), jnp.asarray(
            self.station.ravel()), num_segments=self.n_stations)
        c = c / jnp.asarray(self.station_w)[:, None]
        d = jnp.concatenate([c[1:2] - c[:1], c[2:] - c[:-2], c[-1:] - c[-2:-1]])
        return c, d / jnp.linalg.norm(d, axis=1, keepdims=True)

    def _field_at(self, u, t):
        """Eigenstrain field (ne, nq) of the stimulus at displacement u (JAX)."""
        Ue = u[self.edofs].reshape(self.ne, 8, 3)
        xq = jnp.asarray(self.xq) + jnp.einsum("qa,eai->eqi", jnp.asarray(self.N), Ue)
        c, d = self.sections(xq)
        st = self.station.ravel()
        surface = None
        if self.surface_depth:
            x = (jnp.asarray(self.mesh.p.T) + u.reshape(-1, 3)).reshape(
                self.n_layers, self.n_section_nodes, 3)[:, self.rim]
            L, xi = self.station_layer, jnp.asarray(self.station_xi)[:, None, None]
            surface = ((1.0 - xi) * x[L] + xi * x[L + 1])[st]
        e = self.stimulus(xq.reshape(-1, 3), c[st], d[st], jnp.asarray(self.s_frac.ravel()), t,
                          surface=surface)
        return e.reshape(self.ne, self.nq)

    def centreline(self, u) -> np.ndarray:
        """Mass-weighted centres (n_layers, 3) of the node layers."""
        x = self.positions(u).reshape(self.n_layers, self.n_section_nodes, 3)
        m = self.node_mass.reshape(self.n_layers, self.n_section_nodes)
        return np.einsum("ln,lni->li", m, x) / m.sum(axis=1)[:, None]

    def layer_loads(self, pressure) -> np.ndarray:
        """The ground's normal load (n_layers,) (N) on each node layer, from the contact
        pressures (nf, npts) of a state; zeros without contact."""
        if self.contact is None or pressure is None:
            return np.zeros(self.n_layers)
        f = self.contact.nodal_force(np.asarray(pressure))
        return f.reshape(self.n_layers, self.n_section_nodes).sum(axis=1)

    def spin(self, u, v) -> float:
        """Mean angular velocity (rad/s) about the rod axis over the node layers."""
        x = self.positions(u).reshape(self.n_layers, self.n_section_nodes, 3)
        vv = v.reshape(self.n_layers, self.n_section_nodes, 3)
        m = self.node_mass.reshape(self.n_layers, self.n_section_nodes)
        c = self.centreline(u)
        d = np.gradient(c, axis=0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        vc = np.einsum("ln,lni->li", m, vv) / m.sum(axis=1)[:, None]
        r = x - c[:, None]
        r -= np.sum(r * d[:, None], axis=2, keepdims=True) * d[:, None]
        L = np.einsum("ln,lni->li", m, np.cross(r, vv - vc[:, None]))
        I = np.einsum("ln,ln->l", m, np.sum(r * r, axis=2))
        return float(np.mean(np.sum(L * d, axis=1) / I))

    def eigenstrain_field(self, u, t) -> np.ndarray:
        """Eigenstrain field eps(x(u), t) (ne, nq) at the quadrature points."""
        if self.stimulus is None:
            return np.zeros((self.ne, self.nq))
        return np.asarray(self._field(jnp.asarray(u), float(t)))

    def eigenstrain_coupling(self, u, t, Ec, du) -> np.ndarray:
        """(d f_int / d eps) (d eps / d u) du (ndof,) (N): the internal force
        that a displacement change du makes through the Eulerian eigenstrain
        (its depth below the lit surface moves with the material); Ec
        (ne, 24, nq) is the condensed force per unit eigenstrain of the
        assembly at u."""
        return np.asarray(self._coupling(jnp.asarray(u), float(t), Ec, jnp.asarray(du)))

    # ----------------------------------------------------------- loads
    def acceleration_field(self, t) -> np.ndarray:
        a = self.gravity.copy()
        for start, dur, acc in self.pushes:
            if start <= t < start + dur:
                a = a + np.asarray(acc)
        return a

    def external(self, t) -> np.ndarray:
        return self.M @ np.tile(self.acceleration_field(t), self.ndof // 3)

    # ----------------------------------------------------------- energies
    def kinetic_energy(self, v) -> float:
        return 0.5 * float(v @ (self.M @ v))

    def elastic_energy(self, u, modes, eps) -> float:
        return float(_energy(jnp.asarray(u), modes.alpha, self.geometry, self.edofs,
                             jnp.asarray(eps), self.mat))

    def potential_energy(self, u) -> float:
        """-f_ext . x of the constant gravity field (J), relative to the reference."""
        return -float(self.M @ np.tile(self.gravity, self.ndof // 3) @ u)

    def _element_rates(self, state: "DynState"):
        u, v = jnp.asarray(state.u), jnp.asarray(state.v)
        mv = jnp.asarray(state.mode_v).reshape(self.ne, kn.N_MODES, 3)
        q = jnp.concatenate([u[self.edofs].reshape(self.ne, 8, 3), state.modes.alpha], axis=1)
        qd = jnp.concatenate([v[self.edofs].reshape(self.ne, 8, 3), mv], axis=1)
        return q, qd

    def viscous_power(self, state: "DynState") -> np.ndarray:
        """Kelvin-Voigt dissipation of each element (ne,) (W) at a state:
        qdot . r_v over its nodal and mode rates (>= 0); zeros without damping."""
        if not self.visc:
            return np.zeros(self.ne)
        q, qd = self._element_rates(state)
        forces = _viscous_forces(q, qd, self.geometry, self.mat, jnp.asarray(state.eps),
                                 bbar=self.viscous_bbar)
        return np.asarray(jnp.sum(forces * qd, axis=(1, 2)))

    def viscous_power_split(self, state: "DynState") -> dict:
        """Each element's dissipation (ne,) (W) split by :func:`kernels.element_viscous_split`:
        total, axial, axial_shear and section (the in-plane rest)."""
        if not self.visc:
            z = np.zeros(self.ne)
            return dict(total=z, axial=z, axial_shear=z, section=z)
        q, qd = self._element_rates(state)
        total, axial, shear = (np.asarray(a) for a in _viscous_split(
            q, qd, self.geometry, self.mat, jnp.asarray(state.eps), bbar=self.viscous_bbar))
        return dict(total=total, axial=axial, axial_shear=shear,
                    section=total - axial - shear)

    def section_moments(self, state: "DynState") -> dict:
        """The stress couples the rod's cross-sections carry (N m, lab frame) at the
        Gauss stations along it: at each station, sum over its quadrature points of
        (x - c) x P e_x dA, the moment about the section's current centre c of the
        traction on the reference cross-section (normal e_x, area element dA = wdet /
        (h / 2) for the 2-point rule along an element of length h). Returns s (ns,)
        (station's reference position / L), centre and axis (ns, 3), and the moments
        (ns, 3) of the elastic stress (as the elements carry it, F-bar),
        of the Kelvin-Voigt stress and of its uniaxial part beta E D_00
        (:func:`kernels.uniaxial_viscous_piola`): what a rod's section law would
        give for the same fibre rates."""
        u = jnp.asarray(state.u)
        eps = jnp.asarray(state.eps)
        P_el = np.asarray(kn.quadrature_stress(u, state.modes.alpha, self.geometry,
                                               self.edofs, eps, self.mat))
        if self.visc:
            q, qd = self._element_rates(state)
            P_v, P_u = (np.asarray(a) for a in _viscous_stresses(
                q, qd, self.geometry, self.mat, eps, bbar=self.viscous_bbar))
        else:
            P_v = P_u = np.zeros_like(P_el)
        xe = self.positions(state.u)[self.mesh.t.T]
        xq = np.einsum("qa,eai->eqi", self.N, xe)
        c, d = (np.asarray(a) for a in self.sections(jnp.asarray(xq)))
        h = np.ptp(self.mesh.p[0][self.mesh.t], axis=0)
        dA = self.geometry_np.wdet / (0.5 * h[:, None])
        arm = xq - c[self.station]
        st = self.station.ravel()

        def moment(P):
            return np.stack([np.bincount(st, weights=m, minlength=self.n_stations) for m in
                             (np.cross(arm, P[..., :, 0]) * dA[..., None]).reshape(-1, 3).T],
                            axis=-1)

        s = np.bincount(st, weights=self.s_frac.ravel(), minlength=self.n_stations) / \
            np.bincount(st, minlength=self.n_stations)
        return dict(s=s, centre=c, axis=d, elastic=moment(P_el), viscous=moment(P_v),
                    viscous_uniaxial=moment(P_u))

    def power_budget(self, state: "DynState") -> dict:
        """Where the mechanical energy comes from and goes at one state (W),
        the rod model's budget (:func:`rodmodel.rod.budget`) in 3D:

        stimulus  dW/d eps . d eps/dt, the power of the elastic stresses on the
                  rate of the eigenstrain (the drive: the Eulerian field moves
                  through the turning material, d eps/dt = (d field/d u) v,
                  or the material relaxes toward it over tau_r);
        viscous   Kelvin-Voigt dissipation qdot . r_v (nodal and mode rates),
                  >= 0;
        contact   power of the ground's pressure, dashpot and friction on the
                  contact points (negative: friction and impact losses);
        push      power of the pushes' body forces.
        d/dt (kinetic + elastic + gravitational) = stimulus - viscous + contact
        + push, up to the integrator's own (generalized-alpha) dissipation."""
        u, v = jnp.asarray(state.u), jnp.asarray(state.v)
        eps = jnp.asarray(state.eps)
        stimulus = 0.0
        if self.stimulus is not None:
            if self.response_time > 0:
                rate = (self._field(u, float(state.t)) - eps) / self.response_time
            else:
                # schedule and motion: d field/dt + (d field/d u) v
                rate = self._field_rate(u, v, jnp.asarray(float(state.t)))
            dW = _energy_eps(u, state.modes.alpha, self.geometry, self.edofs, eps, self.mat)
            stimulus = float(jnp.sum(dW * rate))
        viscous = float(np.sum(self.viscous_power(state))) if self.visc else 0.0
        contact = 0.0
        if self.contact is not None:
            # forces at the state, the dashpot on the current gap rate: previous
            # positions a short time h back along the velocity
            vmax = float(np.max(np.abs(state.v))) + 1e-300
            h = 1e-6 * self.radius / vmax
            x = self.positions(state.u)
            Rc, *_ = self.contact.evaluate(x, x - h * state.v.reshape(-1, 3), state.contact,
                                           self.law, dt=h)
            contact = -float(Rc @ state.v)
        a_push = self.acceleration_field(state.t) - self.gravity
        push = float((self.M @ np.tile(a_push, self.ndof // 3)) @ state.v)
        return dict(stimulus=stimulus, viscous=viscous, contact=contact, push=push)

    # ----------------------------------------------------------- assembly
    def assemble(self, u, modes, eps, qn, w, c):
        """Condensed residual (ndof,), tangent data (nnz,) at fixed eigenstrain,
        the new mode state and, with a stimulus, the condensed force per unit
        eigenstrain Ec (ne, 24, nq) (jax array; None without a stimulus)."""
        out = self._assemble(
            jnp.asarray(u), modes, self.geometry, self.edofs, self.scatter,
            (jnp.asarray(eps), jnp.asarray(qn), jnp.asarray(w)), (self.mat, c),
            nnz=self.pattern.nnz)
        Ec = out[4] if len(out) > 4 else None
        return np.asarray(out[0]), np.asarray(out[1]), out[2], Ec

    def stress(self, state: DynState) -> np.ndarray:
        """First Piola stress (ne, nq, 3, 3) (Pa) at the state (elastic part)."""
        return np.asarray(kn.quadrature_stress(jnp.asarray(state.u), state.modes.alpha,
                                               self.geometry, self.edofs,
                                               jnp.asarray(state.eps), self.mat, True))

    def von_mises(self, state: DynState) -> np.ndarray:
        """Element-mean von Mises Cauchy stress (ne,) (Pa)."""
        P = self.stress(state)
        F, _ = kn.quadrature_deformation(jnp.asarray(state.u), state.modes.alpha,
                                         self.geometry, self.edofs)
        F = np.asarray(F)
        J = np.linalg.det(F)
        s = np.einsum("eqik,eqjk->eqij", P, F) / J[..., None, None]
        dev = s - np.trace(s, axis1=-2, axis2=-1)[..., None, None] / 3 * np.eye(3)
        vm = np.sqrt(1.5 * np.sum(dev * dev, axis=(-2, -1)))
        return np.einsum("eq,eq->e", self.geometry_np.wdet, vm) / self.geometry_np.wdet.sum(axis=1)

    def initial_state(self, t0: float = 0.0, u0=None, v0=None, eps0=None,
                      a0=None) -> DynState:
        """State at rest (or with u0, v0 (ndof,) and, with a response time, the
        lagged eigenstrain eps0 (ne, nq)) at t0, with the acceleration from
        M a0 = -G0 (all forces at t0); or, given a0 (ndof,), the state taken to be
        in dynamic balance with it (G0 = -M a0).

        The second is for a rolling start (:func:`fem3d.simulate.transfer_state`):
        there the incompatible modes are rate-dominated (omega beta ~ 0.7 on the
        light-angle rod), their amplitudes follow from their history, not from
        the state, and the modes solved here for elastic equilibrium give forces
        tens of times the rod's weight (10^5-10^6 m/s^2 from M a0 = -G0, which no
        step survives); the first steps' Newton iterations relax them instead."""
        u = np.zeros(self.ndof) if u0 is None else np.asarray(u0, float)
        v = np.zeros(self.ndof) if v0 is None else np.asarray(v0, float)
        modes = kn.zero_state(self.ne, self.ndof)
        field = self.eigenstrain_field(u, t0)
        if self.response_time <= 0:
            eps = field
        else:
            eps = np.zeros_like(field) if eps0 is None else np.asarray(eps0, float)
        qn = np.zeros((self.ne, kn.N_Q, 3))
        wv = np.concatenate([v[self.edofs_np].reshape(self.ne, 8, 3),
                             np.zeros((self.ne, 3, 3))], axis=1)
        # the mode rates are unknown: solve the modes at u for elastic equilibrium
        # (c = 0, no viscous stress; each one-pass assembly is one element Newton
        # step on the modes). With the nodes' viscous stress in the mode equations
        # but not the modes' rates, a rolling start (transfer_state) asks the modes
        # to balance a viscous stress as large as the elastic one: that diverged.
        rest = np.zeros_like(wv)
        for _ in range(20):
            R, _, modes, _ = self.assemble(u, modes, eps, qn, rest, 0.0)
            if float(jnp.max(jnp.abs(modes.d))) <= 1e-12 * self.radius:
                break
        # their rates follow the nodes' (d alpha/dt = S du_e/dt, S = d alpha / d u_e):
        # without them the viscous stress sees the nodal field's parasitic shear
        # rate, which the modes exist to cancel (a coarse run's rolling carried onto
        # the medium mesh started with forces 50x its weight)
        mode_v = np.einsum("eij,ej->ei", np.asarray(modes.S),
                           v[self.edofs_np].reshape(self.ne, -1))
        if a0 is None and np.any(v):  # the forces with the viscous stress of those rates
            wv[:, 8:] = mode_v.reshape(self.ne, 3, 3)
            R = self.assemble(u, modes, eps, qn, wv, 0.0)[0]
        if not (np.all(np.isfinite(R)) and bool(jnp.all(jnp.isfinite(modes.alpha)))):
            raise ConvergenceError(f"the incompatible modes of the start state at t = "
                                   f"{t0:.6g} s did not converge", t0, 0.0, math.inf)
        contact = None
        pressure = None
        Rc = 0.0
        if self.contact is not None:
            contact = self.contact.zero_state()
            x = self.positions(u)
            Rc, _, tau, pressure, _ = self.contact.evaluate(x, x, contact, self.law)
            contact = ContactState(tau)
        if a0 is None:
            G = R + Rc - self.external(t0)
            a = -_solve_once(self.M, G)
        else:
            a = np.asarray(a0, float)
            G = -(self.M @ a)
        return DynState(t0, u, v, a, modes, mode_v, np.zeros_like(mode_v), eps, contact, G,
                        pressure)


def _solve_once(A, b):
    f = Factorization()
    f.factorize(sp.csr_matrix(A))
    x = f.solve(b)
    f.release()
    return x


@dataclass
class StepControl:
    """Time-step control (s, dimensionless counts)."""

    dt: float
    dt_min: float
    dt_max: float
    grow: float = 2.0            # largest growth of dt per accepted step
    easy_iterations: int = 4     # no growth after a step that took more Newton iterations
    max_iterations: int = 15
    rtol: float = 1e-6           # residual tolerance relative to force_scale
    force_scale: float = 1.0     # N
    length_scale: float = 1.0    # m
    max_line_search: int = 5
    # keep a factorization while ||r|| falls by this factor per iteration; 0 = refresh
    # every iteration (full Newton). The assembly computes the tangent anyway and costs
    # far more than the factorization (coarse mesh: 0.28 s against 0.025 s), so fewer
    # iterations win: phototropic-flat, coarse, 6 ms: 53 iterations / 25.7 s at 0
    # against 98 / 35.9 s at 0.3
    reuse_ratio: float = 0.0
    max_travel: float = 0.5      # fraction of R a node may travel per step (a cap)
    # local displacement error per step allowed, as a fraction of length_scale
    # (see Integrator.error_ratio)
    error_tolerance: float = 1e-3
    krylov_rtol: float = 1e-6    # GMRES tolerance of the eigenstrain-coupled Newton step


class Integrator:
    """Generalized-alpha stepping of a :class:`DynamicModel`.

    ``step(state, dt) -> (new_state, iterations)`` or raises _StepFailed;
    ``advance(state, t_end) -> state`` steps adaptively to exactly t_end."""

    def __init__(self, model: DynamicModel, control: StepControl,
                 scheme: GeneralizedAlpha = GeneralizedAlpha()):
        self.model = model
        self.ctrl = control
        self.scheme = scheme
        self.stats = StepStats()
        self.fact = Factorization()
        self._fact_key = None
        self.verbose = False

    # ----------------------------------------------------------- one step
    def _residual(self, state: DynState, u, dt, t1, modes_guess):
        m, s = self.model, self.scheme
        be, ga = s.beta, s.gamma
        a1 = (u - state.u - dt * state.v) / (be * dt * dt) - (1 / (2 * be) - 1) * state.a
        t0 = time.perf_counter()
        field = m.eigenstrain_field(u, t1)
        if m.response_time > 0:
            eps = field + (state.eps - field) * math.exp(-dt / m.response_time)
        else:
            eps = field
        self.stats.time_eps += time.perf_counter() - t0
        c = ga / (be * dt)
        wv = (1 - ga / be) * state.v + dt * (1 - ga / (2 * be)) * state.a
        wm = (1 - ga / be) * state.mode_v + dt * (1 - ga / (2 * be)) * state.mode_a
        ne = m.ne
        qn = np.concatenate([state.u[m.edofs_np].reshape(ne, 8, 3),
                             np.asarray(state.modes.alpha)], axis=1)
        w = np.concatenate([wv[m.edofs_np].reshape(ne, 8, 3), wm.reshape(ne, 3, 3)], axis=1)
        t0 = time.perf_counter()
        R, Kd, modes, Ec = m.assemble(u, modes_guess, eps, qn, w, c)
        self.stats.time_assembly += time.perf_counter() - t0
        self.stats.assemblies += 1
        tau = p = None
        if m.contact is not None:
            t0 = time.perf_counter()
            Rc, Kc, tau, p, _ = m.contact.evaluate(m.positions(u), m.positions(state.u),
                                                   state.contact, m.law, dt=dt)
            R = R + Rc
            Kd = Kd + Kc
            self.stats.time_contact += time.perf_counter() - t0
        G = R - m.external(t1)
        af, am = s.alpha_f, s.alpha_m
        r = m.M @ ((1 - am) * a1 + am * state.a) + (1 - af) * G + af * state.G
        coupling = None
        if Ec is not None:
            # d r / d eps = (1 - a_f) Ec; d eps / d field = 1 - exp(-dt / tau_r)
            lag = 1.0 - math.exp(-dt / m.response_time) if m.response_time > 0 else 1.0
            coupling = (u, t1, Ec, (1 - af) * lag)
        return r, Kd, dict(a=a1, eps=eps, modes=modes, tau=tau, p=p, G=G, coupling=coupling)

    def _solve(self, r, coupling):
        """Newton increment du with (A + C) du = -r: A the factorised sparse
        matrix, C the eigenstrain coupling (matrix-free, JAX forward mode),
        by GMRES preconditioned with A's factorization (the coupling is a
        perturbation: a few Krylov iterations, each one back-substitution)."""
        t0 = time.perf_counter()
        du = -self.fact.solve(r)
        if coupling is not None:
            u, t1, Ec, w = coupling
            A, m = self.fact.A, self.model
            n = r.size
            op = spla.LinearOperator((n, n), dtype=float, matvec=lambda v: A @ v + w * (
                m.eigenstrain_coupling(u, t1, Ec, v)))
            prec = spla.LinearOperator((n, n), dtype=float, matvec=self.fact.solve)
            count = [0]

            def callback(_):
                count[0] += 1

            x, _ = spla.gmres(op, -r, x0=du, M=prec, rtol=self.ctrl.krylov_rtol, atol=0.0,
                              restart=20, maxiter=2, callback=callback, callback_type="pr_norm")
            self.stats.krylov_iterations += count[0]
            if np.all(np.isfinite(x)):  # else keep the sparse-tangent step
                du = x
        self.stats.time_solve += time.perf_counter() - t0
        return du

    def _matrix(self, Kd, dt):
        s = self.scheme
        cm = (1 - s.alpha_m) / (s.beta * dt * dt)
        return kn.to_csr(cm * self.model.M_data + (1 - s.alpha_f) * Kd, self.model.pattern)

    def _refactor(self, Kd, dt):
        t0 = time.perf_counter()
        self.fact.factorize(self._matrix(Kd, dt))
        self._fact_key = dt
        self.stats.factorizations += 1
        self.stats.time_factor += time.perf_counter() - t0

    def step(self, state: DynState, dt: float):
        m, s, ctrl = self.model, self.scheme, self.ctrl
        t1 = state.t + dt
        u = state.u + dt * state.v + 0.5 * dt * dt * state.a  # a_{n+1} = a_n predictor
        modes_guess = state.modes
        r, Kd, aux = self._residual(state, u, dt, t1, modes_guess)
        rn = np.linalg.norm(r)
        tol = ctrl.rtol * ctrl.force_scale
        if self._fact_key != dt:
            self._fact_key = None
        it = 0
        fresh = False
        while True:
            if not np.isfinite(rn):
                raise _StepFailed(f"non-finite residual at t = {t1:.6g} s", rn)
            if rn <= tol and it > 0:
                break
            if rn <= 0.01 * tol:
                break
            if it >= ctrl.max_iterations:
                raise _StepFailed(f"{it} Newton iterations at t = {t1:.6g} s: ||r|| = {rn:.3e} "
                                  f"> {tol:.3e} N", rn)
            if self._fact_key is None:
                self._refactor(Kd, dt)
                fresh = True
            du = self._solve(r, aux["coupling"])
            s_ls, accepted = 1.0, None
            for trial in range(ctrl.max_line_search):
                u1 = u + s_ls * du
                r1, Kd1, aux1 = self._residual(state, u1, dt, t1, aux["modes"])
                n1 = np.linalg.norm(r1)
                if np.isfinite(n1) and (n1 < (1 - 1e-4 * s_ls) * rn or n1 <= tol):
                    accepted = (u1, r1, Kd1, aux1, n1)
                    break
                if not fresh:  # stale factorization: refresh before shortening the step
                    break
                s_ls *= 0.5 if np.isfinite(n1) else 0.25
            it += 1
            self.stats.iterations += 1
            if accepted is None:
                if not fresh:
                    self._fact_key = None
                    continue
                raise _StepFailed(f"line search failed at t = {t1:.6g} s: ||r|| = {rn:.3e}", rn)
            u, r, Kd, aux, n1 = accepted
            ratio = n1 / rn
            rn = n1
            if ratio > ctrl.reuse_ratio and rn > tol:
                self._fact_key = None  # slow: refresh the tangent next iteration
            fresh = False
            if self.verbose:
                print(f"  t={t1:.5g} it={it} |r|={rn:.3e} tol={tol:.2e} ratio={ratio:.2g}")
        # converged: complete the state
        be, ga = s.beta, s.gamma
        a1 = aux["a"]
        v1 = state.v + dt * ((1 - ga) * state.a + ga * a1)
        modes = aux["modes"]
        al0 = np.asarray(state.modes.alpha).reshape(m.ne, -1)
        al1 = np.asarray(modes.alpha).reshape(m.ne, -1)
        ma1 = (al1 - al0 - dt * state.mode_v) / (be * dt * dt) - (1 / (2 * be) - 1) * state.mode_a
        mv1 = state.mode_v + dt * ((1 - ga) * state.mode_a + ga * ma1)
        contact = ContactState(aux["tau"]) if aux["tau"] is not None else None
        new = DynState(t1, u, v1, a1, modes, mv1, ma1, aux["eps"], contact, aux["G"], aux["p"])
        self.stats.steps += 1
        return new, it

    # ----------------------------------------------------------- adaptive
    def error_ratio(self, old: DynState, new: DynState, dt: float) -> float:
        """Local error of the step over the tolerance (accept <= 1).

        Zienkiewicz & Xie (1991): Newmark's displacement is exact for a
        constant acceleration and its local error is dt^2 (beta - 1/6)
        (a_{n+1} - a_n) to leading order; taken in the max norm over the dofs
        against ``error_tolerance * length_scale``."""
        e = dt * dt * abs(self.scheme.beta - 1.0 / 6.0) * np.max(np.abs(new.a - old.a))
        return float(e / (self.ctrl.error_tolerance * self.ctrl.length_scale))

    def advance(self, state: DynState, t_end: float, stops=()) -> DynState:
        """Step from state.t to exactly t_end, hitting the times in ``stops``."""
        ctrl = self.ctrl
        eps_t = 1e-12 * max(1.0, abs(t_end))
        while state.t < t_end - eps_t:
            dt = ctrl.dt
            vmax = float(np.max(np.abs(state.v))) if state.v.size else 0.0
            if vmax > 0:
                dt = min(dt, ctrl.max_travel * self.model.radius / vmax)
            dt = max(dt, ctrl.dt_min)
            target = t_end
            for s_ in stops:
                if state.t + eps_t < s_ < target:
                    target = s_
            short = False
            if state.t + dt >= target - 1e-9 * dt:
                dt, short = target - state.t, True
            elif state.t + 2 * dt > target:  # avoid a sliver: split what is left in two
                dt = 0.5 * (target - state.t)
            try:
                state_new, its = self.step(state, dt)
            except _StepFailed as err:
                self.stats.rejected += 1
                self._fact_key = None
                ctrl.dt = 0.5 * dt
                if ctrl.dt < ctrl.dt_min:
                    raise ConvergenceError(
                        f"time step fell below {ctrl.dt_min:.3g} s at t = {state.t:.6g} s: "
                        f"{err}", state.t, dt, err.residual) from None
                continue
            err = self.error_ratio(state, state_new, dt)
            if err > 1.0:  # too inaccurate: retry shorter (Newton converged, so no refresh)
                self.stats.rejected += 1
                ctrl.dt = dt * max(0.2, 0.9 * err ** (-1.0 / 3.0))
                if ctrl.dt < ctrl.dt_min:
                    raise ConvergenceError(
                        f"time step fell below {ctrl.dt_min:.3g} s at t = {state.t:.6g} s: "
                        f"local error {err:.3g} x the tolerance", state.t, dt, math.nan)
                continue
            if t_end - state_new.t < eps_t:
                state_new.t = t_end
            state = state_new
            # third-order local error: the step that would meet the tolerance, growth
            # limited (and none after a hard Newton solve or a step cut short by a stop)
            grow = min(ctrl.grow, 0.9 * max(err, 1e-12) ** (-1.0 / 3.0))
            if its > ctrl.easy_iterations:
                grow = min(grow, 1.0)
            if not short:
                ctrl.dt = min(ctrl.dt_max, dt * grow)
            elif grow < 1.0:
                ctrl.dt = min(ctrl.dt, dt * grow)
        return state


class _StepFailed(RuntimeError):
    def __init__(self, msg, residual):
        super().__init__(msg)
        self.residual = residual
