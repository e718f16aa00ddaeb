"""Static equilibrium: Newton-Raphson with line search and load stepping.

The problem is given as a function of the load factor lam in (0, 1]:
``assemble(u, state, lam) -> (R_int (ndof,), K (csr), state_new)`` (``state``
an opaque per-element state such as the incompatible-mode amplitudes) and
``external(lam) -> f_ext (ndof,)``; the solver drives R_int - f_ext to zero on
the free dofs with prescribed values on the Dirichlet dofs.  :class:`ElasticModel`
packs the hex8 model of :mod:`fem3d.kernels` into that form.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import kernels as kn

try:  # pragma: no cover - depends on the platform
    import pypardiso as _pypardiso
except Exception:  # noqa: BLE001
    _pypardiso = None

__all__ = ["linear_solve", "ConvergenceError", "NewtonResult", "newton", "ElasticModel",
           "clamped_dofs"]


def linear_solve(K: sp.spmatrix, b: np.ndarray) -> np.ndarray:
    """Solve K x = b (sparse): pypardiso (MKL) when it imports, SuperLU otherwise."""
    K = sp.csr_matrix(K)
    if _pypardiso is not None:
        return np.asarray(_pypardiso.spsolve(K, np.ascontiguousarray(b)))
    return spla.splu(K.tocsc()).solve(b)


class ConvergenceError(RuntimeError):
    """Newton did not converge; ``step``, ``lam``, ``residual`` say where."""

    def __init__(self, msg, step, lam, residual):
        super().__init__(msg)
        self.step, self.lam, self.residual = step, lam, residual


@dataclass
class NewtonResult:
    u: np.ndarray          # (ndof,) displacement (m)
    state: object          # element state at u (kernels.ModeState for ElasticModel)
    iterations: list = field(default_factory=list)   # Newton iterations per load step
    residuals: list = field(default_factory=list)    # final residual norm per load step


def newton(assemble: Callable, external: Callable, u0: np.ndarray, state0,
           fixed: np.ndarray, fixed_values: Optional[Callable] = None, *,
           load_steps: int = 1, rtol: float = 1e-9, atol: float = 0.0,
           max_iter: int = 30, max_ls: int = 6, solver: Callable = linear_solve,
           predictor: bool = True, verbose: bool = False) -> NewtonResult:
    """Solve R_int(u) = f_ext(lam) for lam = 1/n, 2/n, ..., 1.

    Parameters
    ----------
    assemble : (u, state, lam) -> (R_int (ndof,), K (sparse), state_new)
    external : lam -> f_ext (ndof,) (N)
    u0 : (ndof,) initial displacement (m); state0 its element state
    fixed : (nfix,) Dirichlet dof indices
    fixed_values : lam -> (nfix,) prescribed values (m); default zero
    rtol, atol : converged when ||r_free|| <= max(rtol * ref, atol), ref the
        larger of ||f_ext(lam)|| and lam times the residual norm per unit load
        at the start of step 1 (so the tolerance scales with the scene and
        covers eigenstrain-only loads); atol is a round-off floor (N).
    max_ls : line-search trials per iteration.  The full Newton step is taken
        when its residual is finite, unless the residual grew in the previous
        iteration and grows again; then a secant search on s -> du . r(u + s du)
        (the energy slope for conservative loads) shortens it.  Non-finite
        residuals (inverted elements) quarter the step.
    predictor : start load step n+1 from the secant extrapolation
        2 u_n - u_(n-1) of the converged path (steps >= 2).

    Raises
    ------
    ConvergenceError naming the load step, load factor and residual norm.
    """
    u = np.array(u0, dtype=float)
    state = state0
    ndof = u.size
    free = np.setdiff1d(np.arange(ndof), fixed)
    out = NewtonResult(u, state)
    u_prev = None
    for step in range(1, load_steps + 1):
        lam = step / load_steps
        f = np.asarray(external(lam))
        u_conv = u.copy()
        if predictor and u_prev is not None:  # secant (linear) extrapolation along the path
            u = u + (u - u_prev)
        if fixed_values is not None:
            u[fixed] = fixed_values(lam)
        else:
            u[fixed] = 0.0
        R, K, state = assemble(u, state, lam)
        if not np.all(np.isfinite(R)):
            u = u_conv
            u[fixed] = 0.0 if fixed_values is None else fixed_values(lam)
            R, K, state = assemble(u, state, lam)
        u_prev = u_conv
        r = (np.asarray(R) - f)[free]
        if step == 1:  # residual scale of the whole load, per unit load factor
            ref_per_lam = max(np.linalg.norm(f[free]), np.linalg.norm(r)) / lam
        ref = max(np.linalg.norm(f[free]), lam * ref_per_lam)
        tol = max(rtol * ref, atol)
        rn = np.linalg.norm(r)
        it, grew = 0, False
        while not rn <= tol:
            if it >= max_iter:
                raise ConvergenceError(
                    f"Newton did not converge at load step {step}/{load_steps} "
                    f"(lam={lam:.4g}) after {max_iter} iterations: "
                    f"||r||={rn:.3e} > tol {tol:.3e}", step, lam, rn)
            Kff = K[free][:, free]
            du = np.zeros(ndof)
            du[free] = -solver(Kff, r)
            g0 = du[free] @ r
            s, best = 1.0, None
            for trial in range(max_ls):
                R1, K1, a1 = assemble(u + s * du, state, lam)
                r1 = (np.asarray(R1) - f)[free]
                n1 = np.linalg.norm(r1)
                if not np.isfinite(n1):
                    s *= 0.25
                    continue
                if best is None or n1 < best[0]:
                    best = (n1, s, r1, K1, a1)
                # full Newton step unless the residual grew twice in a row (divergence)
                if trial == 0 and (n1 <= rn or not grew):
                    break
                g1 = du[free] @ r1
                # secant search on the energy slope: stop unless still overshooting
                if g0 >= 0 or g1 <= 0.8 * abs(g0) or n1 <= tol:
                    best = (n1, s, r1, K1, a1)
                    break
                s = float(np.clip(s * g0 / (g0 - g1), 0.1 * s, 0.9 * s))
            if best is None:
                raise ConvergenceError(
                    f"line search failed (non-finite residual, inverted element?) at load "
                    f"step {step}/{load_steps} (lam={lam:.4g}), iteration {it}: "
                    f"||r||={rn:.3e}", step, lam, rn)
            grew = best[0] > rn
            rn, s, r, K, state = best
            u = u + s * du
            it += 1
            if verbose:
                print(f"step {step} it {it} s={s:.3g} |r|={rn:.3e} tol={tol:.2e}")
        out.iterations.append(it)
        out.residuals.append(rn)
    out.u, out.state = u, state
    return out


def clamped_dofs(mesh, boundary: str = "left") -> np.ndarray:
    """All 3 dofs (3 * n_nodes_on_boundary,) of the nodes on a named boundary."""
    nodes = np.unique(mesh.facets[:, mesh.boundaries[boundary]])
    return (3 * nodes[:, None] + np.arange(3)).ravel()


class ElasticModel:
    """Hex8 (incompatible modes) hyperelastic model of a mesh: geometry,
    sparse pattern and a condensing assembler, as plain arrays.

    ``model.assemble(u, state, eps)`` -> (R (ndof,), K (csr), state_new)
    (state a :class:`fem3d.kernels.ModeState`, start from ``zero_state()``);
    eps (ne, nq) eigenstrain at the quadrature points (see
    :func:`fem3d.kernels.quadrature_points`).  ``fbar``: F-bar volumetric
    average (default; needed for nu near 0.5)."""

    def __init__(self, mesh, mat: kn.Material, fbar: bool = True):
        import jax.numpy as jnp
        self.mesh = mesh
        self.fbar = fbar
        self._assembler = kn.assemble_elastic if fbar else kn.assemble_elastic_plain
        self.mat = mat
        self.geometry_np = kn.element_geometry(mesh)
        self.geometry = kn.ElementGeometry(*(jnp.asarray(a) for a in self.geometry_np))
        edofs = kn.element_dofs(mesh)
        self.ndof = 3 * mesh.nvertices
        self.pattern = kn.sparse_pattern(edofs, self.ndof)
        self.edofs = jnp.asarray(edofs)
        self.scatter = jnp.asarray(self.pattern.scatter)
        self.nelements = mesh.nelements
        self.nq = self.geometry_np.wdet.shape[1]

    def zero_state(self):
        """(u (ndof,), ModeState) of the reference configuration."""
        return np.zeros(self.ndof), kn.zero_state(self.nelements, self.ndof)

    def zero_eps(self):
        return np.zeros((self.nelements, self.nq))

    def assemble(self, u, state, eps=None):
        import jax.numpy as jnp
        eps = self.zero_eps() if eps is None else eps
        R, Kd, a, _ = self._assembler(jnp.asarray(u), state, self.geometry, self.edofs,
                                          self.scatter, (jnp.asarray(eps),), self.mat,
                                          nnz=self.pattern.nnz)
        return np.asarray(R), kn.to_csr(Kd, self.pattern), a

    def stress(self, u, state, eps=None):
        """First Piola stress (ne, nq, 3, 3) (Pa) at the quadrature points, for
        u and the mode state assembled at u."""
        import jax.numpy as jnp
        eps = self.zero_eps() if eps is None else eps
        return np.asarray(kn.quadrature_stress(jnp.asarray(u), state.alpha, self.geometry, self.edofs,
                                               jnp.asarray(eps), self.mat, self.fbar))

    def round_off_floor(self) -> float:
        """Residual norm (N) at round-off level for this mesh and material:
        1e-12 * E-like modulus * (element size)^2 * sqrt(ndof)."""
        h = float(np.min(self.geometry_np.h))
        return 1e-12 * (2 * self.mat.mu + self.mat.lam) * h * h * np.sqrt(self.ndof)

    def solve(self, fixed, f_ext=None, eps=None, *, u0=None, state0=None, load_steps=1,
              **kw) -> NewtonResult:
        """Static equilibrium under a load vector f_ext (ndof,) (N) and an
        eigenstrain eps (ne, nq), both ramped linearly in ``load_steps`` steps,
        with zero displacement on the dofs ``fixed``."""
        f_ext = np.zeros(self.ndof) if f_ext is None else np.asarray(f_ext)
        eps = self.zero_eps() if eps is None else np.asarray(eps)
        u_init, a_init = self.zero_state()
        u0 = u_init if u0 is None else u0
        state0 = a_init if state0 is None else state0
        kw.setdefault("atol", self.round_off_floor())
        return newton(lambda u, a, lam: self.assemble(u, a, lam * eps),
                      lambda lam: lam * f_ext, u0, state0, np.asarray(fixed),
                      load_steps=load_steps, **kw)
