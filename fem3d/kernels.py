"""Hex8 element kernels in JAX: finite-strain neo-Hookean with eigenstrain,
Kelvin-Voigt damping, incompatible (enhanced) modes, sparse assembly.

Conventions (SI units; shapes use ne = elements, nq = 8 quadrature points):

* Element: trilinear hex8 (scikit-fem ElementHex1 node order and reference
  coordinates in [0, 1]^3), 2x2x2 Gauss rule in scikit-fem's order
  (``skfem.quadrature.get_quadrature(RefHex, 2)``), so per-quadrature-point
  arrays of shape (ne, nq) here and in ``skfem.asm(..., intorder=2)`` agree.
* Locking: 9 Wilson-Taylor incompatible displacement modes per element
  (Simo-Armero Q1/E9 form, enhanced displacement gradient
  ``H~ = (j0 / j) * a_m (x) dM_m/dxi_m J0^-T-row``), which pass the patch test
  and remove shear locking in bending; they are condensed per element.  The
  9 parameters alpha (ne, 3, 3) are element state (:class:`ModeState`, which
  also carries d alpha / d u for a linear predictor): every assembly solves
  the element equations r_alpha(u, alpha) = 0 by a local Newton loop started
  from the predicted alpha and returns the new state; the condensed residual
  and tangent are then consistent functions of u alone.
* Volumetric locking: F-bar with the element-mean deformation gradient
  (``fbar=True``, default), variationally consistent (symmetric tangent).
* Element unknowns are stored as q (11, 3): 8 nodal displacements (m) then the
  3 mode amplitudes (m), with a shared "shape gradient" B (nq, 11, 3) (1/m).
* Deformation gradient F = I + q^T B (3, 3) per quadrature point.
* Eigenstrain (multiplicative): F = F_e F_s, with
  F_s = I + eps (D (x) D - nu_s (I - D (x) D)), D = e_x (reference rod axis),
  eps (ne, nq) dimensionless (negative = contraction), nu_s the stimulus
  Poisson ratio.  Requires 1 + eps > 0 and 1 - nu_s eps > 0.
* Energy per reference volume: W = J_s * psi(F_e), with the compressible
  neo-Hookean psi(F) = mu/2 (tr C - 3) - mu ln J + lam/2 (ln J)^2
  (C = F^T F, J = det F), which linearises to isotropic linear elasticity with
  Young's modulus E and Poisson ratio nu (mu, lam the Lame constants).
* Kelvin-Voigt damping on the rate of the total strain (enhanced part
  included), measured in the natural (eigenstrained) configuration of the
  material point: Dbar = F_s^-T dE/dt F_s^-1 (E = (C - I)/2 the Green-Lagrange
  strain of the total F), Sbar_v = beta * C : Dbar in that configuration and
  S_v = J_s F_s^-1 Sbar_v F_s^-T in the reference one, C the small-strain
  elasticity tensor of (E, nu).  Why there: the elastic law lives in the
  natural configuration (W = J_s psi(F_s-free part)), so only there is the
  ratio of viscous to elastic modulus beta at every point, i.e. beta is the
  material's retardation time, as in the rod model's linear law
  (n = S (sigma - sigma*) + beta S dsigma/dt).  With the plain reference-
  configuration law beta C : dE/dt that ratio is beta lambda_s^4 / J_s along
  a fibre of eigenstretch lambda_s: 0.44 beta on the surface of the paper's
  rods lit at alpha_t0 = -0.19 (a free lit rod then bent 25% faster than the
  rod model and the 3D light-angle rod rolled 3x faster); at small eigenstrain
  the two are the same.  Optionally (``fem3d.viscous_bbar``) the volumetric
  part of Dbar is the element's mean (B-bar, :func:`element_viscous_piola`), as
  F-bar treats the elastic volume ratio.
* Tangents come from JAX (hessian of the element energy / jacfwd of the
  element residual), never from finite differences.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from rodmodel.stimulus import eigenstretch  # noqa: E402
import skfem  # noqa: E402
from skfem.quadrature import get_quadrature  # noqa: E402
from skfem.refdom import RefHex  # noqa: E402

__all__ = [
    "Material", "material", "ElementGeometry", "SparsePattern",
    "element_geometry", "element_dofs", "sparse_pattern", "quadrature_points",
    "deformation_gradient", "stimulus_stretch", "strain_energy_density",
    "element_energy", "element_elastic_system", "element_elastic_residual", "jacfwd_system", "element_viscous_residual",
    "viscous_piola", "element_viscous_piola", "uniaxial_viscous_piola",
    "make_assembler", "det3", "assemble_elastic", "to_csr", "gravity_load",
    "first_piola", "zero_alpha", "ModeState", "zero_state", "N_MODES", "quadrature_deformation",
    "quadrature_stress", "assemble_elastic_plain",
]

N_NODES = 8
N_MODES = 3  # incompatible mode "nodes", each with 3 components -> 9 parameters
N_Q = N_NODES + N_MODES


class Material(NamedTuple):
    """Material constants (SI). mu, lam: Lame constants (Pa); nu_s: stimulus
    Poisson ratio (-); beta: Kelvin-Voigt damping time (s)."""

    mu: float
    lam: float
    nu_s: float = 0.5
    beta: float = 0.0


def material(E: float, nu: float, nu_s: float = 0.5, beta: float = 0.0) -> Material:
    """Material from Young's modulus E (Pa) and Poisson ratio nu (< 0.5)."""
    if not E > 0:
        raise ValueError(f"E must be > 0, got {E}")
    if not -1.0 < nu < 0.5:
        raise ValueError(f"nu must be in (-1, 0.5), got {nu}")
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    return Material(float(mu), float(lam), float(nu_s), float(beta))


def youngs_modulus(mat: Material):
    """Young's modulus E (Pa) of the Lame constants."""
    return mat.mu * (3.0 * mat.lam + 2.0 * mat.mu) / (mat.lam + mat.mu)


class ElementGeometry(NamedTuple):
    """Reference-configuration element data (numpy or jax arrays).

    B : (ne, nq, 11, 3) shape gradients dN_a/dX (1/m); a < 8 nodes, a >= 8 modes.
    wdet : (ne, nq) quadrature weight times |det dX/dxi| (m^3).
    xq : (ne, nq, 3) quadrature-point reference coordinates (m).
    h : (ne,) element size, cube root of the volume (m).
    B0 : (ne, 11, 3) volume-averaged shape gradients (1/V) int dN/dX dV (the
        mode rows vanish), for the F-bar volumetric average.
    """

    B: np.ndarray
    wdet: np.ndarray
    xq: np.ndarray
    h: np.ndarray
    B0: np.ndarray


class SparsePattern(NamedTuple):
    """CSR pattern of the assembled (ndof x ndof) matrix.

    indptr (ndof+1,), indices (nnz,): CSR structure; scatter (ne*24*24,): for
    each element-matrix entry (row-major over the 24 element dofs), its
    position in the CSR data array; nnz, ndof: ints."""

    indptr: np.ndarray
    indices: np.ndarray
    scatter: np.ndarray
    nnz: int
    ndof: int


def _shape(xi):
    """ElementHex1 shape values (n, 8) and reference gradients (n, 8, 3) at
    points xi (n, 3) of [0, 1]^3 (scikit-fem node order, vertex 0 at (1,1,1))."""
    c = skfem.ElementHex1().doflocs[None, :, :]  # (1, 8, 3)
    x = np.asarray(xi, dtype=float)[:, None, :]  # (n, 1, 3)
    f = c * x + (1.0 - c) * (1.0 - x)  # (n, 8, 3) 1D factors
    df = np.broadcast_to(2.0 * c - 1.0, f.shape)
    N = np.prod(f, axis=2)
    dN = np.stack([df[..., 0] * f[..., 1] * f[..., 2],
                   f[..., 0] * df[..., 1] * f[..., 2],
                   f[..., 0] * f[..., 1] * df[..., 2]], axis=-1)
    return N, dN


def element_geometry(mesh: skfem.MeshHex) -> ElementGeometry:
    """Precompute shape gradients (nodal and incompatible modes), weights and
    quadrature points of every element of ``mesh`` (numpy, reference config)."""
    Xq, Wq = get_quadrature(RefHex, 2)
    N, dN = _shape(Xq.T)
    X = mesh.p.T[mesh.t.T]  # (ne, 8, 3)
    J = np.einsum("eak,qad->eqkd", X, dN)  # (ne, nq, 3, 3): dX_k / dxi_d
    detJ = np.linalg.det(J)
    if np.any(detJ * detJ[:, :1] <= 0):
        raise ValueError("mesh has inverted or degenerate elements (det dX/dxi changes sign)")
    dNdX = np.einsum("qad,eqdk->eqak", dN, np.linalg.inv(J))
    # incompatible modes M_m = (1 - eta_m^2)/2, eta = 2 xi - 1, dM_m/dxi_m = -2 eta_m,
    # mapped with the centre Jacobian J0 and scaled by det J0 / det J (patch test)
    _, dN0 = _shape(np.full((1, 3), 0.5))
    J0 = np.einsum("eak,ad->ekd", X, dN0[0])  # (ne, 3, 3)
    eta = 2.0 * Xq.T - 1.0  # (nq, 3)
    dM = np.zeros((Xq.shape[1], N_MODES, 3))
    for m in range(N_MODES):
        dM[:, m, m] = -2.0 * eta[:, m]
    G = np.einsum("qmd,edk->eqmk", dM, np.linalg.inv(J0))
    G *= (np.linalg.det(J0)[:, None] / detJ)[:, :, None, None]
    B = np.concatenate([dNdX, G], axis=2)
    wdet = np.abs(detJ) * Wq[None, :]
    xq = np.einsum("qa,eak->eqk", N, X)
    h = np.cbrt(wdet.sum(axis=1))
    # volume-averaged gradients (the modes average to zero): F-bar with the mean F
    B0 = np.einsum("eq,eqak->eak", wdet, B) / wdet.sum(axis=1)[:, None, None]
    return ElementGeometry(B, wdet, xq, h, B0)


def quadrature_points(geometry: ElementGeometry) -> np.ndarray:
    """Reference coordinates (ne, nq, 3) of the quadrature points (m), the
    points at which a per-quadrature-point eigenstrain (ne, nq) is sampled."""
    return np.asarray(geometry.xq)


def element_dofs(mesh: skfem.MeshHex) -> np.ndarray:
    """Element dof map (ne, 24): dof = 3 * node + component, the ordering of
    ``skfem.Basis(mesh, ElementVector(ElementHex1()))``; local order is
    (node 0 x, y, z, node 1 x, ...)."""
    t = mesh.t.T.astype(np.int64)
    return (3 * t[:, :, None] + np.arange(3)[None, None, :]).reshape(t.shape[0], -1)


def sparse_pattern(edofs: np.ndarray, ndof: int) -> SparsePattern:
    """CSR pattern and element-to-CSR scatter map for an element dof map (ne, nd)."""
    ne, nd = edofs.shape
    rows = np.repeat(edofs, nd, axis=1).ravel()
    cols = np.tile(edofs, (1, nd)).ravel()
    keys = rows * ndof + cols
    ukeys, scatter = np.unique(keys, return_inverse=True)
    urows = ukeys // ndof
    indices = (ukeys % ndof).astype(np.int32)
    indptr = np.zeros(ndof + 1, dtype=np.int64)
    np.add.at(indptr, urows + 1, 1)
    indptr = np.cumsum(indptr)
    return SparsePattern(indptr, indices, scatter.astype(np.int64), int(ukeys.size), int(ndof))


def to_csr(data, pattern: SparsePattern) -> sp.csr_matrix:
    """CSR matrix (ndof, ndof) from assembled data (nnz,) on ``pattern``."""
    return sp.csr_matrix((np.asarray(data), pattern.indices, pattern.indptr),
                         shape=(pattern.ndof, pattern.ndof))


def zero_alpha(n_elements: int) -> jnp.ndarray:
    """Incompatible-mode amplitudes (ne, 3, 3) (m) of the reference state."""
    return jnp.zeros((n_elements, N_MODES, 3))


class ModeState(NamedTuple):
    """Element mode state carried between assemblies (jax arrays).

    u : (ndof,) displacement (m) at which it was computed; alpha : (ne, 3, 3)
    mode amplitudes (m) there; S : (ne, 9, 24) their sensitivity
    d alpha / d u_e = -K_aa^-1 K_au; d : (ne, 9) the Newton correction
    -K_aa^-1 r_a still owed at (u, alpha) (zero when the mode equations were
    solved).  Linear predictor: the next assembly at u' starts from
    alpha + d + S (u'_e - u_e)."""

    u: jnp.ndarray
    alpha: jnp.ndarray
    S: jnp.ndarray
    d: jnp.ndarray


def zero_state(n_elements: int, ndof: int) -> ModeState:
    """Mode state of the reference configuration."""
    return ModeState(jnp.zeros(ndof), zero_alpha(n_elements),
                     jnp.zeros((n_elements, 3 * N_MODES, 3 * N_NODES)),
                     jnp.zeros((n_elements, 3 * N_MODES)))


# ---------------------------------------------------------------- constitutive

def det3(A):
    """Determinant (...) of 3x3 matrices A (..., 3, 3), explicit cofactor form
    (faster than LU under vmap; skfem.autodiff.helpers.det is wrong in 12.0.2)."""
    return (A[..., 0, 0] * (A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
            - A[..., 0, 1] * (A[..., 1, 0] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 0])
            + A[..., 0, 2] * (A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0]))


def deformation_gradient(q, B):
    """F (nq, 3, 3) = I + q^T B from element unknowns q (11, 3) (m) and shape
    gradients B (nq, 11, 3) (1/m)."""
    return jnp.eye(3) + jnp.einsum("ai,qak->qik", q, B)


def stimulus_stretch(eps, nu_s):
    """Stimulus (eigen)stretch F_s (..., 3, 3) = I + eps (D D - nu_s (I - D D)),
    D = e_x, from eps (...) (dimensionless) and nu_s (-)
    (:func:`rodmodel.stimulus.eigenstretch`, which the rod model's finite section law
    reads too)."""
    lam_a, lam_t, _ = eigenstretch(jnp.asarray(eps), nu_s)
    diag = jnp.stack([lam_a, lam_t, lam_t], axis=-1)
    return diag[..., :, None] * jnp.eye(3)


def _stimulus_inverse(eps, nu_s):
    """diag(F_s^-1) (..., 3) and J_s = det F_s (...)."""
    lam_a, lam_t, J_s = eigenstretch(jnp.asarray(eps), nu_s)
    return jnp.stack([1.0 / lam_a, 1.0 / lam_t, 1.0 / lam_t], axis=-1), J_s


def strain_energy_density(F, eps, mat: Material, Je_bar=None):
    """Elastic energy per reference volume (Pa) J_s psi(F_e), F_e = F F_s^-1,
    F (..., 3, 3), eps (...) eigenstrain, compressible neo-Hookean psi (module
    doc).  With ``Je_bar`` (broadcastable to eps) the volume ratio of F_e is
    replaced by Je_bar (F-bar: F_e -> (Je_bar / J_e)^(1/3) F_e)."""
    inv, Js = _stimulus_inverse(eps, mat.nu_s)
    Fe = F * inv[..., None, :]  # F @ diag(inv)
    Je = det3(Fe)
    I1 = jnp.sum(Fe * Fe, axis=(-2, -1))
    if Je_bar is not None:
        I1 = I1 * (Je_bar / Je) ** (2.0 / 3.0)
        Je = Je_bar * jnp.ones_like(Je)
    lnJ = jnp.log(Je)
    psi = 0.5 * mat.mu * (I1 - 3.0) - mat.mu * lnJ + 0.5 * mat.lam * lnJ**2
    return Js * psi


def first_piola(F, eps, mat: Material):
    """First Piola-Kirchhoff stress P = dW/dF (..., 3, 3) (Pa) of the
    pointwise density (no F-bar average)."""
    f = lambda F_, e_: strain_energy_density(F_, e_, mat)
    g = jax.grad(f)
    for _ in range(F.ndim - 2):
        g = jax.vmap(g)
    return g(F, jnp.broadcast_to(eps, F.shape[:-2]))


def element_energy(q, geo, eps, mat: Material, fbar: bool = True):
    """Elastic energy (J) of one element, sum_q wdet J_s psi(F_e).

    q (11, 3) (m); geo: one element's :class:`ElementGeometry` (B (nq, 11, 3),
    wdet (nq,), B0 (11, 3)); eps (nq,).  ``fbar`` (static): replace the volume
    ratio of F_e by that of the element's mean deformation gradient
    (F-bar, de Souza Neto et al. 1996, with the volume average instead of the
    centre value so that distorted elements pass the patch test;
    J_e0 = det(mean F) / J_s(mean eps)), which removes volumetric locking at
    nu -> 0.5 with an exact, symmetric tangent."""
    F = deformation_gradient(q, geo.B)
    Je_bar = None
    if fbar:
        F0 = jnp.eye(3) + q.T @ geo.B0
        _, Js0 = _stimulus_inverse(jnp.mean(eps), mat.nu_s)
        Je_bar = det3(F0) / Js0
    return jnp.sum(geo.wdet * strain_energy_density(F, eps, mat, Je_bar))


def _qp_energy(z, eps, eps0, mat: Material, fbar: bool):
    """Energy density (Pa) at one quadrature point from z (2, 3, 3) =
    (H = F - I at the point, H0 = mean F - I of the element)."""
    F = jnp.eye(3) + z[0]
    Je_bar = None
    if fbar:
        _, Js0 = _stimulus_inverse(eps0, mat.nu_s)
        Je_bar = det3(jnp.eye(3) + z[1]) / Js0
    return strain_energy_density(F, eps, mat, Je_bar)


def element_elastic_system(q, geo, eps, mat: Material, fbar: bool = True,
                           eps_jacobian: bool = False):
    """Internal force r (33,) (N) and its exact tangent K (33, 33) (N/m) of
    :func:`element_energy`, flattened as q.reshape(-1); with ``eps_jacobian``
    also E = dr/d eps (33, nq) (N), the force per unit change of the
    eigenstrain at each quadrature point.

    Structured automatic differentiation: the energy is sum_q wdet_q W(z_q)
    with z_q = (q^T B_q, q^T B0) linear in q, so r = sum_q wdet M_q^T dW/dz
    and K = sum_q wdet M_q^T d2W/dz2 M_q with the 18x18 Hessian of the
    pointwise density from jax.hessian (cheaper than differentiating the
    33-dof element function; no finite differences).  dW/dz depends on the
    eigenstrain through eps_q and, with F-bar, the element mean eps0, so E
    takes two forward derivatives per point."""
    Bs = jnp.stack([geo.B, jnp.broadcast_to(geo.B0, geo.B.shape)], axis=1)  # (nq, 2, 11, 3)
    z = jnp.einsum("ai,qsak->qsik", q, Bs)  # (nq, 2, 3, 3)
    eps0 = jnp.mean(eps)
    f = lambda z_, e_, e0_: _qp_energy(z_, e_, e0_, mat, fbar)
    g = jax.vmap(jax.grad(f), in_axes=(0, 0, None))(z, eps, eps0)  # (nq, 2, 3, 3)
    H = jax.vmap(jax.hessian(f), in_axes=(0, 0, None))(z, eps, eps0)  # (nq, 2, 3, 3, 2, 3, 3)
    w = geo.wdet
    r = jnp.einsum("q,qsik,qsak->ai", w, g, Bs)
    HB = jnp.einsum("qsiktjl,qtbl->qsikbj", H, Bs)
    K = jnp.einsum("q,qsak,qsikbj->aibj", w, Bs, HB)
    n = 3 * N_Q
    if not eps_jacobian:
        return r.reshape(n), K.reshape(n, n)
    dg = jax.vmap(jax.jacfwd(jax.grad(f), argnums=(1, 2)), in_axes=(0, 0, None))(z, eps, eps0)
    Eq = jnp.einsum("q,qsik,qsak->aiq", w, dg[0], Bs)  # through eps_q itself
    E0 = jnp.einsum("q,qsik,qsak->ai", w, dg[1], Bs)  # through the element mean eps0
    E = Eq + E0[..., None] / eps.shape[0]
    return r.reshape(n), K.reshape(n, n), E.reshape(n, eps.shape[0])


def element_elastic_residual(q, geo, eps, mat: Material, fbar: bool = True):
    """Internal force (11, 3) (N) = d(element_energy)/dq."""
    return jax.grad(element_energy)(q, geo, eps, mat, fbar)


def jacfwd_system(element_residual: Callable) -> Callable:
    """Turn ``element_residual(q (11, 3), geo, eargs, params) -> (11, 3)`` into
    an element system ``(q, geo, eargs, params) -> (r (33,), K (33, 33))`` with
    the tangent from jax.jacfwd (for terms without a structured tangent)."""
    def system(q, geo, eargs, params):
        f = lambda qf: element_residual(qf.reshape(N_Q, 3), geo, eargs, params).reshape(-1)
        qf = q.reshape(-1)
        return f(qf), jax.jacfwd(f)(qf)
    return system


def natural_strain_rate(F, Fdot, eps, nu_s):
    """The total strain rate in the natural configuration, F_s^-T sym(F^T Fdot)
    F_s^-1 (..., 3, 3) (1/s, reference axes: 0 along the rod), with diag(F_s^-1)
    (..., 3) and J_s (...) of the eigenstrain eps (...)."""
    inv, Js = _stimulus_inverse(eps, nu_s)
    FtFd = jnp.einsum("...ki,...kl->...il", F, Fdot)
    Ed = 0.5 * (FtFd + jnp.swapaxes(FtFd, -1, -2))
    return inv[..., :, None] * Ed * inv[..., None, :], inv, Js


def _natural_to_piola(F, Sb, inv, Js):
    """First Piola stress F S (..., 3, 3) of a second Piola stress Sb given in the
    natural configuration, S = J_s F_s^-1 Sb F_s^-T (diag(F_s^-1) inv, J_s Js)."""
    S = (Js[..., None, None] * inv[..., :, None]) * Sb * inv[..., None, :]
    return jnp.einsum("...ik,...kl->...il", F, S)


def viscous_piola(F, Fdot, eps, mat: Material, tr_mean=None):
    """Kelvin-Voigt first Piola stress F S_v (..., 3, 3) (Pa) at points with
    deformation gradient F, its rate Fdot (1/s) and eigenstrain eps (...)
    (module doc: the total strain rate in the natural configuration).  With
    ``tr_mean`` (broadcastable to eps) the volumetric part of the rate is that
    mean (B-bar, :func:`element_viscous_piola`): Sbar_v = beta (K tr_mean I +
    2 mu dev D), K = lam + 2 mu / 3; without it the point's own."""
    Db, inv, Js = natural_strain_rate(F, Fdot, eps, mat.nu_s)
    tr = jnp.trace(Db, axis1=-2, axis2=-1)
    if tr_mean is None:
        Sb = mat.beta * (mat.lam * tr[..., None, None] * jnp.eye(3) + 2.0 * mat.mu * Db)
    else:
        K = mat.lam + 2.0 * mat.mu / 3.0
        dev = Db - (tr / 3.0)[..., None, None] * jnp.eye(3)
        Sb = mat.beta * (K * jnp.asarray(tr_mean)[..., None, None] * jnp.eye(3) + 2.0 * mat.mu * dev)
    return _natural_to_piola(F, Sb, inv, Js)


def natural_rate_trace(F, Fdot, eps, nu_s):
    """tr of :func:`natural_strain_rate` (...) (1/s): the volumetric rate."""
    return jnp.trace(natural_strain_rate(F, Fdot, eps, nu_s)[0], axis1=-2, axis2=-1)


def element_viscous_piola(F, Fdot, eps, mat: Material, wdet, bbar: bool = False):
    """The Kelvin-Voigt stress (nq, 3, 3) an element carries: :func:`viscous_piola`
    at each point, or with ``bbar`` (static) with the volumetric rate replaced by its
    element mean (weights wdet (nq,)), as F-bar does for the elastic stress
    (``fem3d.viscous_bbar``).  Why the option: pointwise, a hex's parasitic
    volumetric rate in bending meets lam (9 mu at nu = 0.45): on Saint-Venant's pure
    bending (modes solved for elastic equilibrium) the pointwise viscous couple is
    1.093 beta E I kdot on a 16x2x8 rod, the B-bar one 1.026, the F-bar elastic one
    1.026 E I k (in the dynamics, where the modes follow the rates, plain bending
    creeps the same with either).  Why not the default: in rolling it moves the 3D
    speed by -1.7% on 16x1x14 and by +31% on the medium mesh, while the rolling
    section solved alone (fem3d.section) carries the same couples with either to 0.1%;
    the B-bar rod's sections carry 18-51% less than that section does at their
    kinematics, the pointwise rod's the same to 2% (README, fem3d): B-bar's speed-up
    is an artefact of the whole rod's elongated hexes."""
    if not bbar:
        return viscous_piola(F, Fdot, eps, mat)
    tr = natural_rate_trace(F, Fdot, eps, mat.nu_s)
    return viscous_piola(F, Fdot, eps, mat, jnp.sum(wdet * tr) / jnp.sum(wdet))


def uniaxial_viscous_piola(F, Fdot, eps, mat: Material):
    """The part of :func:`viscous_piola` a rod's section law has: the fibre stress
    beta E D_00 along the reference axis of the natural configuration alone (what
    the viscous stress would be if the lateral rates were -nu D_00, the uniaxial
    stress state both of the rod model's section laws assume)."""
    Db, inv, Js = natural_strain_rate(F, Fdot, eps, mat.nu_s)
    Sb = jnp.zeros_like(Db).at[..., 0, 0].set(mat.beta * youngs_modulus(mat) * Db[..., 0, 0])
    return _natural_to_piola(F, Sb, inv, Js)


def element_viscous_split(q, qdot, geo, mat: Material, eps, bbar: bool = False):
    """One element's Kelvin-Voigt dissipation (W) split as a rod would see it:
    (total, axial, axial shear), the axial part beta E J_s D_00^2 and the shear part
    beta 4 mu J_s (D_01^2 + D_02^2) of the natural strain rate D (what a rod's fibre
    stretch and shear rates dissipate); the rest, total - axial - shear, is the
    section's in-plane straining, which a rod's rigid sections cannot have."""
    F = deformation_gradient(q, geo.B)
    Fdot = jnp.einsum("ai,qak->qik", qdot, geo.B)
    P = element_viscous_piola(F, Fdot, eps, mat, geo.wdet, bbar)
    total = jnp.sum(geo.wdet * jnp.einsum("qij,qij->q", P, Fdot))
    # the axial part is the power of the uniaxial stress, beta E J_s D_00^2
    axial = jnp.sum(geo.wdet * jnp.einsum(
        "qij,qij->q", uniaxial_viscous_piola(F, Fdot, eps, mat), Fdot))
    D, _, Js = natural_strain_rate(F, Fdot, eps, mat.nu_s)
    shear = jnp.sum(geo.wdet * mat.beta * 4.0 * mat.mu * Js * (D[:, 0, 1] ** 2 + D[:, 0, 2] ** 2))
    return total, axial, shear


def element_viscous_residual(q, qdot, geo, mat: Material, eps=None, bbar: bool = False):
    """Kelvin-Voigt viscous force (11, 3) (N) of one element.

    F from q and Fdot = qdot^T B (qdot (11, 3) in m/s, including the mode
    rates), geo one element's :class:`ElementGeometry`, eps (nq,) the material
    eigenstrain (None: zero); the force is r[a, i] = sum_q wdet P_v[q, i, K]
    B[q, a, K] with P_v = :func:`element_viscous_piola`.  Its power qdot . r is the
    element's dissipation (W), >= 0."""
    B, wdet = geo.B, geo.wdet
    F = deformation_gradient(q, B)
    Fdot = jnp.einsum("ai,qak->qik", qdot, B)
    eps = jnp.zeros(B.shape[0]) if eps is None else eps
    P = element_viscous_piola(F, Fdot, eps, mat, wdet, bbar)
    return jnp.einsum("q,qil,qal->ai", wdet, P, B)


# ---------------------------------------------------------------- assembly

def make_assembler(element_system: Callable, *, max_inner: int = 25,
                   inner_tol: float = 1e-8, max_mode_step: float = 0.25,
                   one_pass: bool = False, eps_jacobian: bool = False):
    """Build a jitted condensing assembler for an element system.

    ``element_system(q, geo, elem_args, params) -> (r (33,), K (33, 33))``: the
    full element residual (nodal forces then mode equations) and its tangent,
    for element unknowns q (11, 3) (8 nodes then 3 modes), geo one element's
    :class:`ElementGeometry`; ``elem_args`` is a tuple of per-element arrays
    (vmapped over the leading axis), ``params`` any pytree shared by all
    elements.  Statics: :func:`element_elastic_system`; an implicit dynamics
    step sums systems (elastic + inertia + viscous via :func:`jacfwd_system`).

    The returned function
    ``assemble(u, state, geometry, edofs, scatter, elem_args, params, nnz)``
    takes u (ndof,) (m), a :class:`ModeState` (from a previous assembly, or
    :func:`zero_state`), the :class:`ElementGeometry` (jax arrays), the
    element dofs (ne, 24), ``pattern.scatter`` and nnz (static).  Per element it
    predicts alpha = state.alpha + S (u_e - state.u_e), solves the mode
    equations r_a = 0 by Newton (at most ``max_inner`` steps, each limited to
    ``max_mode_step * h``, until the next step max|d alpha| <= inner_tol * h; the
    condensed residual below is then exact to O(inner_tol^2)).  With
    ``one_pass`` the element is evaluated once, at the predicted alpha, and
    the mode equations are left to converge with the global Newton iteration
    (Simo & Armero 1992: the condensed residual below carries the mode
    residual, and the correction it owes goes into the next prediction as
    ``state.d``), which halves the cost of an assembly inside a Newton loop.
    With ``eps_jacobian`` the element system returns a third output, the
    force per unit eigenstrain E (33, nq), and the assembly returns its
    condensed form Ec = E_u - K_ua K_aa^-1 E_a (ne, 24, nq) as a fifth value.
    It returns
    ``(R (ndof,), K_data (nnz,), new_state, owed (ne,))``: the condensed
    residual R = r_u - K_ua K_aa^-1 r_a and tangent K = K_uu - K_ua K_aa^-1 K_au
    in CSR data order, the new :class:`ModeState` at u, and the mode correction
    still owed relative to the element size (diagnostics; ~0 unless one_pass).
    """
    nu = 3 * N_NODES
    n_out = 3 if eps_jacobian else 2

    def elem(ue, ae, geo, eargs, params):
        def system(a):
            out = element_system(jnp.concatenate([ue, a]).reshape(N_Q, 3), geo, eargs, params)
            return out[0], out[1]

        def mode_step(r, K):
            da = -jnp.linalg.solve(K[nu:, nu:], r[nu:])
            size = jnp.max(jnp.abs(da))
            return da * jnp.minimum(1.0, max_mode_step * geo.h / (size + 1e-300))

        def body(state):
            a, da, it, _, _ = state
            a = a + da
            r, K = system(a)
            return a, mode_step(r, K), it + 1, r, K

        def cond(state):
            _, da, it, _, _ = state
            return (it < max_inner) & (jnp.max(jnp.abs(da)) > inner_tol * geo.h)

        if one_pass:
            a = ae
            out = element_system(jnp.concatenate([ue, a]).reshape(N_Q, 3), geo, eargs, params)
        else:
            r0, K0 = system(ae)
            a, _, _, r, K = jax.lax.while_loop(cond, body, (ae, mode_step(r0, K0), 0, r0, K0))
            out = (r, K) if n_out == 2 else element_system(
                jnp.concatenate([ue, a]).reshape(N_Q, 3), geo, eargs, params)
        r, K = out[0], out[1]
        cols = [K[nu:, :nu], r[nu:, None]] + ([out[2][nu:]] if n_out == 3 else [])
        X = jnp.linalg.solve(K[nu:, nu:], jnp.concatenate(cols, axis=1))
        Kc = K[:nu, :nu] - K[:nu, nu:] @ X[:, :nu]
        rc = r[:nu] - K[:nu, nu:] @ X[:, nu]
        owed = -X[:, nu]
        Ec = (out[2][:nu] - K[:nu, nu:] @ X[:, nu + 1:]) if n_out == 3 else jnp.zeros(())
        return rc, Kc, a, -X[:, :nu], owed, Ec

    velem = jax.vmap(elem, in_axes=(0, 0, 0, 0, None))

    def assemble(u, state, geometry, edofs, scatter, elem_args, params, nnz):
        ue = u[edofs]  # (ne, 24)
        guess = state.alpha.reshape(-1, 3 * N_MODES) + state.d + jnp.einsum(
            "emn,en->em", state.S, ue - state.u[edofs])
        rc, Kc, a, S, owed, Ec = velem(ue, guess, geometry, elem_args, params)
        R = jnp.zeros(u.shape[0], dtype=rc.dtype).at[edofs.reshape(-1)].add(rc.reshape(-1))
        Kd = jax.ops.segment_sum(Kc.reshape(-1), scatter, num_segments=nnz)
        step = jnp.max(jnp.abs(owed), axis=1) / geometry.h
        new = ModeState(u, a.reshape(-1, N_MODES, 3), S, owed)
        return (R, Kd, new, step) if n_out == 2 else (R, Kd, new, step, Ec)

    return jax.jit(assemble, static_argnames=("nnz",))


def _static_system(q, geo, eargs, mat):
    return element_elastic_system(q, geo, eargs[0], mat, True)


def _static_system_plain(q, geo, eargs, mat):
    return element_elastic_system(q, geo, eargs[0], mat, False)


#: condensing assembler of the static elastic problem (incompatible modes and
#: F-bar): elem_args = (eps (ne, nq),), params = Material; see :func:`make_assembler`.
assemble_elastic = make_assembler(_static_system)
#: the same without F-bar (incompatible modes only), for comparison
assemble_elastic_plain = make_assembler(_static_system_plain)


@jax.jit
def quadrature_deformation(u, alpha, geometry: ElementGeometry, edofs):
    """Deformation gradients at the quadrature points, F (ne, nq, 3, 3), and
    their element volume averages F0 (ne, 3, 3), from u (ndof,) and alpha (ne, 3, 3)."""
    q = jnp.concatenate([u[edofs].reshape(-1, N_NODES, 3), alpha], axis=1)
    F = jnp.eye(3) + jnp.einsum("eai,eqak->eqik", q, geometry.B)
    F0 = jnp.eye(3) + jnp.einsum("eai,eak->eik", q, geometry.B0)
    return F, F0


def quadrature_stress(u, alpha, geometry: ElementGeometry, edofs, eps, mat: Material,
                      fbar: bool = True):
    """First Piola-Kirchhoff stress P (ne, nq, 3, 3) (Pa) at the quadrature
    points: P = dW/dF at F-bar (F scaled so that det F_e = J_e0 of the
    element's mean F) when ``fbar``, the stress the element actually carries."""
    F, F0 = quadrature_deformation(u, alpha, geometry, edofs)
    eps = jnp.asarray(eps)
    if fbar:
        inv, Js = _stimulus_inverse(eps, mat.nu_s)
        _, Js0 = _stimulus_inverse(jnp.mean(eps, axis=1), mat.nu_s)
        Je0 = det3(F0) / Js0
        Je = det3(F) / Js
        F = F * ((Je0[:, None] / Je) ** (1.0 / 3.0))[..., None, None]
    return first_piola(F, eps, mat)


def gravity_load(mesh: skfem.MeshHex, rho: float, g) -> np.ndarray:
    """Consistent body-force load vector (ndof,) (N) of density rho (kg/m^3)
    in the gravity field g (3,) (m/s^2), on the reference volume (mass is
    conserved, so eigenstrain does not change it); scikit-fem assembly, 2x2x2."""
    g = np.asarray(g, dtype=float)
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementHex1()), intorder=2)

    @skfem.LinearForm
    def body(v, w):
        return rho * (g[0] * v[0] + g[1] * v[1] + g[2] * v[2])

    return skfem.asm(body, basis)
