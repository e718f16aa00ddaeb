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


def test_finite_section_law_gives_the_stiffness_of_the_eigenstrained_3d_rod():
    """Cross-model: the rod model's finite section law (`rodmodel.stimulus.finite_section`)
    against the 3D hyperelastic law. A cantilever under gravity, its material contracted
    by the paper's exponential profile lit from above and from below (alpha = -0.19
    each: no eigen-curvature, the surface ~1.5x stiffer per reference strain). Beam
    theory on the shortened rod with the section law's bending stiffness B predicts the
    tip deflection over the unstimulated one, (1 + sigma*)^2 E I / B. Measured (3D
    coarse / medium): 0.3812 / 0.3790, finite law 0.3657 (+4.2% / +3.6%: its plane
    sections with local lever arms lambda_t q; +1.9% at -0.1, +0.9% at -0.05), linear
    law 0.6595 (the unstimulated stiffness)."""
    from rodmodel.stimulus import SourceArrays, disk_depth, disk_rule, finite_section

    amp, nu, nu_s = -0.19, 0.45, 0.5
    mesh = cylinder_mesh(L, R, "coarse")
    model = ElasticModel(mesh, kn.material(E, nu, nu_s=nu_s))
    xq = kn.quadrature_points(model.geometry_np)
    off = np.stack([np.zeros_like(xq[..., 1]), xq[..., 1], xq[..., 2]], -1).reshape(-1, 3)
    eps = sum(amp * np.exp(-disk_depth(off, np.array([0.0, 0.0, s]), 1.0, R) / R)
              for s in (1.0, -1.0)).reshape(xq.shape[:-1])
    f = kn.gravity_load(mesh, RHO, [0.0, 0.0, -G])
    tip = 3 * np.unique(mesh.facets[:, mesh.boundaries["right"]]) + 2
    fixed = clamped_dofs(mesh, "left")
    w0 = model.solve(fixed, f).u[tip].mean()
    w_eps = model.solve(fixed, None, eps, load_steps=2).u[tip].mean()
    w = model.solve(fixed, f, eps, load_steps=2).u[tip].mean()
    assert abs(w_eps) < 1e-6 * abs(w0)  # symmetric field: no bending of its own
    ratio_3d = (w - w_eps) / w0

    # the same field on the rod's section: rays along +-d2, bending in the d2 direction
    src = SourceArrays(np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]), np.full(2, amp),
                       np.full(2, R), np.zeros((2, 2)), np.zeros((2, 1)), np.ones((2, 1)))
    mean, kstar, _, bending = finite_section(np.eye(3)[None], 0.0, src, np.ones((2, 1)), R,
                                             nu_s, disk_rule())
    I = math.pi * R**4 / 4
    assert np.abs(kstar).max() < 1e-9 / R
    ratio_finite = (1 + mean[0]) ** 2 * I / bending[0, 0, 0]
    ratio_linear = (1 + mean[0]) ** 2
    assert ratio_3d == pytest.approx(ratio_finite, rel=0.05)
    assert ratio_linear / ratio_3d > 1.5  # the linear law misses it by far


def test_shape_figures_of_a_constructed_arc():
    """fem3d.benchmarks' static-shape figures on a circular arc in a tilted plane
    with straight 1 mm ends: chord and curvatures against the closed forms."""
    from fem3d.benchmarks import _shape_row

    rc, phi = 3e-3, 3.0  # arc radius (m), angle (rad)
    a = np.linspace(-phi / 2, phi / 2, 241)
    arc = np.stack([rc * np.sin(a), np.zeros_like(a), rc * (1 - np.cos(a))], axis=1)
    tilt = np.array([[1, 0, 0], [0, math.cos(0.4), -math.sin(0.4)],
                     [0, math.sin(0.4), math.cos(0.4)]])
    x = arc @ tilt.T
    row = _shape_row("arc", x, ground_normal=(0.0, 0.0, 1.0))
    assert row["chord_mm"] == pytest.approx(2e3 * rc * math.sin(phi / 2), rel=1e-9)
    assert row["middle_curvature_per_mm"] == pytest.approx(1e-3 / rc, rel=1e-6)
    assert row["end_curvature_per_mm"] == pytest.approx(1e-3 / rc, rel=1e-3)
    assert row["middle_height_mm"] == pytest.approx(0.0, abs=1e-9)
    h_end = rc * (1 - math.cos(phi / 2)) * math.cos(0.4)
    assert row["end_height_mm"] == pytest.approx(1e3 * h_end, rel=1e-9)
    # straight 1 mm ends along the arc's end tangents: the end figures see them
    t_start = np.array([math.cos(phi / 2), 0.0, -math.sin(phi / 2)]) @ tilt.T
    t_end = np.array([math.cos(phi / 2), 0.0, math.sin(phi / 2)]) @ tilt.T
    ext = np.linspace(0.0, 1e-3, 41)[1:, None]
    x2 = np.concatenate([x[0] - ext[::-1] * t_start, x, x[-1] + ext * t_end])
    assert _shape_row("arc", x2)["end_curvature_per_mm"] < 0.1e-3 / rc
