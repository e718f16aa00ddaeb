"""Hex8 kernels: patch test, objectivity, tangent, eigenstrain, damping, assembly."""
import math

import numpy as np
import pytest
import skfem

from fem3d import kernels as kn
from fem3d.mesh import MeshResolution, cylinder_mesh
from fem3d.static import ElasticModel

L, R, E = 2e-3, 0.29e-3, 10e6


def _rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _distorted_mesh(seed=0, amount=0.15):
    mesh = cylinder_mesh(L, R, MeshResolution(8, 2, 4))
    p = mesh.p.copy()
    boundary = np.unique(mesh.facets[:, mesh.boundary_facets()])
    interior = np.setdiff1d(np.arange(mesh.nvertices), boundary)
    h = R / 4
    p[:, interior] += amount * h * np.random.default_rng(seed).uniform(-1, 1, (3, interior.size))
    return skfem.MeshHex(p, mesh.t, sort_t=False), interior


@pytest.fixture(scope="module")
def distorted():
    mesh, interior = _distorted_mesh()
    return ElasticModel(mesh, kn.material(E, 0.3)), interior


def _force_scale(model):
    return E * float(np.mean(model.geometry_np.h)) ** 2


def _affine(model, A):
    X = model.mesh.p
    return (A @ X).T.ravel()  # dof = 3 * node + component


@pytest.mark.parametrize("fbar", [True, False])
def test_patch_test_finite_strain(fbar):
    mesh, interior = _distorted_mesh()
    model = ElasticModel(mesh, kn.material(E, 0.45), fbar=fbar)
    Fa = np.array([[1.08, 0.05, -0.03], [0.02, 0.95, 0.04], [-0.06, 0.01, 1.03]])
    u = _affine(model, Fa - np.eye(3))
    alpha0 = model.zero_state()[1]
    Rv, K, alpha = model.assemble(u, alpha0)
    dofs = (3 * interior[:, None] + np.arange(3)).ravel()
    assert np.abs(Rv[dofs]).max() < 1e-10 * _force_scale(model)
    assert np.abs(np.asarray(alpha.alpha)).max() < 1e-12 * R  # modes stay at rest
    P = model.stress(u, alpha)
    P_exact = np.asarray(kn.first_piola(np.asarray(Fa)[None], np.zeros(1), model.mat))[0]
    assert np.abs(P - P_exact).max() < 1e-9 * np.abs(P_exact).max()


def test_quadrature_points_match_scikit_fem(distorted):
    model, _ = distorted
    basis = skfem.Basis(model.mesh, skfem.ElementHex1(), intorder=2)
    x_skfem = basis.mapping.F(basis.X)  # (3, ne, nq)
    assert np.allclose(np.moveaxis(x_skfem, 0, -1), kn.quadrature_points(model.geometry_np),
                       rtol=0, atol=1e-14)
    assert np.allclose(model.geometry_np.wdet, basis.dx, rtol=1e-12)
    vb = skfem.Basis(model.mesh, skfem.ElementVector(skfem.ElementHex1()), intorder=2)
    assert np.array_equal(vb.element_dofs.T, kn.element_dofs(model.mesh))


@pytest.mark.parametrize("eps", [0.0, -0.12])
def test_objectivity_several_turns(distorted, eps):
    """Rigid rotation of 3 turns + 1 rad (after a stress-free eigenstretch):
    zero residual and zero stress to round-off."""
    model, _ = distorted
    Q = _rotation([0.3, -1.0, 0.7], 3 * 2 * math.pi + 1.0)
    Fs = np.asarray(kn.stimulus_stretch(eps, model.mat.nu_s))
    u = _affine(model, Q @ Fs - np.eye(3))
    e = np.full((model.nelements, model.nq), eps)
    Rv, K, alpha = model.assemble(u, model.zero_state()[1], e)
    assert np.abs(Rv).max() < 1e-11 * _force_scale(model)
    assert np.abs(model.stress(u, alpha, e)).max() < 1e-9 * E


def test_tangent_matches_finite_differences(distorted):
    model, _ = distorted
    rng = np.random.default_rng(1)
    u0 = 0.05 * R * rng.standard_normal(model.ndof)
    eps = -0.1 * rng.uniform(size=(model.nelements, model.nq))
    _, _, alpha = model.assemble(u0, model.zero_state()[1], eps)
    R0, K0, alpha = model.assemble(u0, alpha, eps)
    du = 1e-3 * R * rng.standard_normal(model.ndof)
    h = 1e-2
    Rp = model.assemble(u0 + h * du, alpha, eps)[0]
    Rm = model.assemble(u0 - h * du, alpha, eps)[0]
    fd = (Rp - Rm) / (2 * h)
    assert np.linalg.norm(fd - K0 @ du) < 1e-6 * np.linalg.norm(fd)
    assert abs(K0 - K0.T).max() < 1e-12 * abs(K0).max()


def test_uniform_eigenstrain_is_stress_free(distorted):
    """A free body takes F = F_s: the residual vanishes there, and Newton from
    the reference configuration (statically determinate supports) finds it."""
    model, _ = distorted
    eps = -0.19
    Fs = np.diag([1 + eps, 1 - 0.5 * eps, 1 - 0.5 * eps])
    e = np.full((model.nelements, model.nq), eps)
    u_exact = _affine(model, Fs - np.eye(3))
    Rv, _, alpha = model.assemble(u_exact, model.zero_state()[1], e)
    assert np.abs(Rv).max() < 1e-11 * _force_scale(model)
    assert np.abs(model.stress(u_exact, alpha, e)).max() < 1e-9 * E
    # statically determinate supports on undistorted boundary nodes: the centre o of
    # the left face (x, y, z), the centre a of the right face (y, z), b = (-L/2, R, 0) (z)
    X = model.mesh.p
    r = np.hypot(X[1], X[2])
    o = np.argmax(-X[0] - 10 * r)
    a = np.argmax(X[0] - 10 * r)
    b = np.argmax(X[1] - 10 * np.abs(X[0] + L / 2) - 10 * np.abs(X[2]))
    fixed = np.array([3 * o, 3 * o + 1, 3 * o + 2, 3 * a + 1, 3 * a + 2, 3 * b + 2])
    sol = model.solve(fixed, eps=e, load_steps=2)
    u_ref = ((Fs - np.eye(3)) @ (X - X[:, [o]])).T.ravel()
    assert np.abs(sol.u - u_ref).max() < 1e-9 * R


def test_viscous_force_vanishes_for_rigid_spin_and_matches_linear_rate(distorted):
    model, _ = distorted
    mat = kn.material(E, 0.3, beta=0.2)
    Q = _rotation([1.0, 0.2, -0.4], 2.5)
    W = np.array([[0.0, -3.0, 1.0], [3.0, 0.0, -2.0], [-1.0, 2.0, 0.0]])  # spin (1/s)
    X = model.mesh.p
    edofs = kn.element_dofs(model.mesh)
    geo = model.geometry_np

    def elem_q(field):
        q = field.T.ravel()[edofs].reshape(-1, 8, 3)
        return np.concatenate([q, np.zeros((q.shape[0], 3, 3))], axis=1)

    import jax
    visc = jax.vmap(lambda q, qd, g: kn.element_viscous_residual(q, qd, g, mat))
    geo_j = kn.ElementGeometry(*geo)
    r = np.asarray(visc(elem_q(Q @ X - X), elem_q(W @ Q @ X), geo_j))
    scale = mat.beta * E * float(np.mean(geo.h)) ** 2
    assert np.abs(r).max() < 1e-12 * scale
    # small uniform axial stretch rate at the reference state: S_v = beta C : Edot
    rate = 1e-3
    r = np.asarray(visc(elem_q(0 * X), elem_q(np.diag([rate, 0, 0]) @ X), geo_j))
    Sxx = mat.beta * (mat.lam + 2 * mat.mu) * rate
    # net force on the right-end face of the assembled body = Sxx * area
    f = np.zeros(3 * model.mesh.nvertices)
    np.add.at(f, edofs.ravel(), r[:, :8].reshape(-1))
    right = X[0] > L / 2 - 1e-12
    area = model.geometry_np.wdet.sum() / L
    assert f[3 * np.flatnonzero(right)].sum() == pytest.approx(Sxx * area, rel=1e-10)


def test_sparse_pattern_matches_scipy_coo():
    mesh = cylinder_mesh(L, R, MeshResolution(8, 1, 2))
    edofs = kn.element_dofs(mesh)
    n = 3 * mesh.nvertices
    pat = kn.sparse_pattern(edofs, n)
    Ke = np.random.default_rng(2).standard_normal((mesh.nelements, 24, 24))
    data = np.bincount(pat.scatter, weights=Ke.ravel(), minlength=pat.nnz)
    rows = np.repeat(edofs, 24, axis=1).ravel()
    cols = np.tile(edofs, (1, 24)).ravel()
    import scipy.sparse as sp
    ref = sp.coo_matrix((Ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    assert abs(kn.to_csr(data, pat) - ref).max() < 1e-12


def test_gravity_load_totals_weight():
    mesh = cylinder_mesh(L, R, MeshResolution(8, 1, 3))
    f = kn.gravity_load(mesh, 1100.0, [0, 0, -9.81])
    vol = skfem.Basis(mesh, skfem.ElementHex1(), intorder=2).dx.sum()
    assert f[2::3].sum() == pytest.approx(-1100.0 * 9.81 * vol, rel=1e-12)
    assert abs(f[0::3].sum()) < 1e-20 and abs(f[1::3].sum()) < 1e-20


def test_material_validation():
    with pytest.raises(ValueError, match="nu"):
        kn.material(E, 0.5)
    with pytest.raises(ValueError, match="E"):
        kn.material(-1.0, 0.3)
    m = kn.material(E, 0.3)
    assert 2 * m.mu * (1 + 0.3) == pytest.approx(E)


@pytest.mark.parametrize("eps,nu_s", [(-0.19, 0.5), (-0.19, 0.0), (0.1, -1.0)])
def test_kelvin_voigt_time_is_beta_at_any_eigenstrain(eps, nu_s):
    """At the natural (stress-free) state F = F_s of a point with eigenstrain
    eps, the viscous tangent dP_v/dFdot is beta times the elastic tangent
    dP/dF of the energy W = J_s psi(F F_s^-1), component by component: beta
    is the material's retardation time however strongly it is lit (the rod
    model's law); a reference-configuration law beta C : dE/dt would give
    beta lambda_s^4 / J_s along the axis instead (0.44 beta at eps = -0.19)."""
    import jax

    mat = kn.material(E, 0.3, nu_s=nu_s, beta=0.07)
    Fs = kn.stimulus_stretch(eps, nu_s)
    elastic = jax.jacfwd(jax.grad(lambda F: kn.strain_energy_density(F, eps, mat)))(Fs)
    viscous = jax.jacfwd(lambda Fd: kn.viscous_piola(Fs, Fd, np.asarray(eps), mat))(
        np.zeros((3, 3)))
    assert np.abs(np.asarray(kn.first_piola(Fs, eps, mat))).max() < 1e-9 * E
    np.testing.assert_allclose(np.asarray(viscous), mat.beta * np.asarray(elastic),
                               rtol=1e-12, atol=1e-12 * E * mat.beta)


@pytest.mark.parametrize("bbar", [False, True])
def test_dynamic_element_tangent_is_the_derivative_of_its_residual(distorted, bbar):
    """The element system the 3D dynamics assembles (elastic + Kelvin-Voigt at the
    Newmark rate qdot = c (q - q_n) + w; pointwise, and with the element's mean
    volumetric rate, fem3d.viscous_bbar): its residual is element_elastic_residual +
    element_viscous_residual
    at that rate, and its tangent and its force per unit eigenstrain are that
    residual's derivatives (central differences; the B-bar rank-one part included),
    on a distorted element with modes, lit at the paper's amplitude."""
    import jax

    from fem3d.dynamics import _dyn_system

    model, _ = distorted
    mat = kn.material(E, 0.45, nu_s=0.5, beta=0.07)
    geo = kn.ElementGeometry(*(np.asarray(a)[3] for a in model.geometry_np))
    rng = np.random.default_rng(1)
    q = 0.02 * R * rng.standard_normal((11, 3))
    qn = q - 1e-3 * R * rng.standard_normal((11, 3))
    w = 0.3 * R * rng.standard_normal((11, 3))
    eps = -0.19 * (1.0 + 0.2 * rng.uniform(-1, 1, 8))
    c = 2.0 / 1e-3
    system = jax.jit(lambda q_, e_: _dyn_system(True, True, bbar)(q_, geo, (e_, qn, w),
                                                                   (mat, c))[:3])
    r, K, Ee = (np.asarray(a) for a in system(q, eps))

    ref = (kn.element_elastic_residual(q, geo, eps, mat).reshape(-1)
           + kn.element_viscous_residual(q, c * (q - qn) + w, geo, mat, eps, bbar).reshape(-1))
    np.testing.assert_allclose(r, np.asarray(ref), rtol=0, atol=1e-10 * np.abs(r).max())

    def central(f, x, h):
        cols = []
        for k in range(x.size):
            d = np.zeros(x.size)
            d[k] = h
            d = d.reshape(x.shape)
            cols.append((np.asarray(f(x + d)) - np.asarray(f(x - d))) / (2 * h))
        return np.stack(cols, axis=-1)

    K_fd = central(lambda x: system(x, eps)[0], q, 1e-6 * R)
    E_fd = central(lambda e: system(q, e)[0], eps, 1e-6)
    np.testing.assert_allclose(K, K_fd, rtol=0, atol=1e-6 * np.abs(K).max())
    np.testing.assert_allclose(Ee, E_fd, rtol=0, atol=1e-6 * np.abs(Ee).max())
