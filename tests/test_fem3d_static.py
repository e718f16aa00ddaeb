"""Static reference solutions of the 13 mm rod on the default ("medium") mesh:
cantilever under gravity against beam theory, and eigenstrain-gradient
bending against the closed-form curvature."""
import math

import numpy as np
import pytest

from fem3d import kernels as kn
from fem3d.mesh import cylinder_mesh
from fem3d.static import ConvergenceError, ElasticModel, clamped_dofs, newton

L, R, E, RHO, G = 13e-3, 0.29e-3, 10e6, 1100.0, 9.81


@pytest.fixture(scope="module")
def mesh():
    return cylinder_mesh(L, R, "medium")


def _section(model):
    """Area and second moment about y of the discrete (polygonal) section."""
    g = model.geometry_np
    return g.wdet.sum() / L, (g.wdet * g.xq[..., 2] ** 2).sum() / L


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_cantilever_under_gravity_matches_beam_theory(mesh, nu):
    model = ElasticModel(mesh, kn.material(E, nu))
    f = kn.gravity_load(mesh, RHO, [0.0, 0.0, -G])
    sol = model.solve(clamped_dofs(mesh, "left"), f)
    assert sol.iterations[0] <= 5
    tip = np.unique(mesh.facets[:, mesh.boundaries["right"]])
    w = -sol.u[3 * tip + 2].mean()
    A, I = _section(model)
    q = RHO * G * A
    kappa = 6 * (1 + nu) / (7 + 6 * nu)  # Timoshenko shear coefficient, circle
    w_beam = q * L**4 / (8 * E * I) + q * L**2 / (2 * kappa * E / (2 * (1 + nu)) * A)
    assert w / L < 0.02  # small deflection: linear beam theory applies
    assert w == pytest.approx(w_beam, rel=0.02)


def _circle_fit(x, y):
    """Least-squares (Kasa) circle through points: centre (2,), radius."""
    M = np.stack([x, y, np.ones_like(x)], axis=1)
    c, *_ = np.linalg.lstsq(M, x**2 + y**2, rcond=None)
    xc, yc = c[0] / 2, c[1] / 2
    return np.array([xc, yc]), math.sqrt(c[2] + xc**2 + yc**2)


@pytest.mark.parametrize("nu_s", [0.5, -1.0])
def test_linear_eigenstrain_gradient_gives_curvature_k(nu_s):
    """eps*(y) = k y on a free rod: stress-free arc of curvature k (bent by
    k L = 0.5 rad), concave toward -y; finite rotations, coarse mesh."""
    mesh = cylinder_mesh(L, R, "coarse")
    model = ElasticModel(mesh, kn.material(E, 0.3, nu_s=nu_s))
    k = 0.5 / L
    eps = k * kn.quadrature_points(model.geometry_np)[..., 1]
    X = mesh.p
    r = np.hypot(X[1], X[2])
    o = np.argmax(-X[0] - 10 * r)
    a = np.argmax(X[0] - 10 * r)
    b = np.argmax(X[1] - 10 * np.abs(X[0] + L / 2) - 10 * np.abs(X[2]))
    fixed = np.array([3 * o, 3 * o + 1, 3 * o + 2, 3 * a + 1, 3 * a + 2, 3 * b + 2])
    sol = model.solve(fixed, eps=eps, load_steps=2)
    axis = np.flatnonzero(r < 1e-12 * R)
    x = X[0, axis] + sol.u[3 * axis]
    y = X[1, axis] + sol.u[3 * axis + 1]
    assert np.abs(sol.u[3 * axis + 2]).max() < 1e-9 * L  # stays in the x-y plane
    centre, rho = _circle_fit(x, y)
    assert 1.0 / rho == pytest.approx(k, rel=0.01)
    assert centre[1] < -0.5 * rho  # centre of curvature on the shortened (-y) side
    # nearly stress-free: the stress is small against the unrestrained bending stress E k R
    P = model.stress(sol.u, sol.state, eps)
    assert np.abs(P).max() < 0.05 * E * k * R


def test_newton_reports_the_failing_load_step():
    def assemble(u, alpha, lam):  # a 1-dof softening spring with no root past lam = 0.5
        import scipy.sparse as sp
        return np.array([math.sin(u[0])]), sp.csr_matrix([[math.cos(u[0])]]), alpha

    with pytest.raises(ConvergenceError, match=r"load step 2/2.*lam=1"):
        newton(assemble, lambda lam: np.array([1.5 * lam]), np.zeros(1), None,
               np.array([], dtype=int), load_steps=2, max_iter=8)
