"""Plane contact with Coulomb friction: the tangent against finite differences,
and an unlit cylinder on an incline (rolling without slip, and sliding)."""
import math

import numpy as np
import pytest

from fem3d import kernels as kn
from fem3d.contact import ContactLaw, ContactState, ContactSurface, contact_law
from fem3d.mesh import MeshResolution, cylinder_mesh
from rodmodel.measures import ground_coordinates
from rodmodel.scene import Ground, Rod, Scene, with_updates

R = 1e-3


def _surface():
    mesh = cylinder_mesh(4e-3, R, MeshResolution(8, 1, 2))
    pat = kn.sparse_pattern(kn.element_dofs(mesh), 3 * mesh.nvertices)
    return mesh, ContactSurface(mesh, R, pat, n_circ=4)


def test_contact_points_lie_on_the_circle_and_carry_its_area():
    mesh, cs = _surface()
    P = cs.points(mesh.p.T)
    assert np.allclose(np.hypot(P[..., 1], P[..., 2]), R, rtol=1e-12)
    assert cs.w.sum() == pytest.approx(2 * math.pi * R * 4e-3, rel=2e-3)
    # a rigid rotation about the axis keeps them on the circle
    a = 0.37
    Q = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    P = cs.points((Q @ mesh.p).T)
    assert np.allclose(np.hypot(P[..., 1], P[..., 2]), R, rtol=1e-12)


def test_penalty_from_the_weight_gives_the_target_penetration():
    rod = Rod(length=13e-3, diameter=2 * R, density=1000.0)
    law = contact_law(rod, Ground(), penetration=2e-3)
    q = rod.density * 9.81 * rod.area
    delta = 2e-3 * R
    assert law.k_n * (4 / 3) * math.sqrt(2 * R) * delta**1.5 == pytest.approx(q, rel=1e-12)


@pytest.mark.parametrize("case", ["stick", "slip", "mixed", "mixed-damped"])
def test_contact_tangent_matches_finite_differences(case):
    mesh, cs = _surface()
    n = np.array([0.0, -math.sin(0.2), math.cos(0.2)])
    mu = {"stick": 5.0, "slip": 0.05, "mixed": 0.4, "mixed-damped": 0.4}[case]
    k = 1e9
    # the dashpot: c_n dg/dt comparable to the spring over the step's gap change
    c_n, dt = (1e9 * 1e-4, 1e-4) if case == "mixed-damped" else (0.0, None)
    law = ContactLaw(n, k, 2e-7, mu, k, c_n)
    rng = np.random.default_rng(3)
    x0 = mesh.p.T.copy()
    # sink the rod by ~R/100 below the tilted plane, sheared a little
    x = x0 + 0.99 * R * n[None, :] + 1e-6 * rng.standard_normal(x0.shape)
    x_prev = x + 3e-6 * rng.standard_normal(x0.shape)
    tau0 = ContactState(1e3 * rng.standard_normal((cs.nf, cs.npts, 3)))
    tau0 = ContactState(tau0.tau - (tau0.tau @ n)[..., None] * n)
    r0, Kd, tau, p, g = cs.evaluate(x, x_prev, tau0, law, dt=dt)
    assert (p > 0).sum() > 4
    if case.startswith("mixed"):
        lim = mu * p
        tn = np.linalg.norm(tau, axis=-1)
        act = p > 1e-3 * p.max()
        assert np.any((tn < 0.999 * lim) & act) and np.any((tn > 0.999 * lim) & act)
    K = kn.to_csr(Kd, cs_pattern(mesh))
    d = 1e-8 * rng.standard_normal(x.shape)
    rp = cs.evaluate(x + d, x_prev, tau0, law, dt=dt)[0]
    rm = cs.evaluate(x - d, x_prev, tau0, law, dt=dt)[0]
    fd = (rp - rm) / 2
    assert np.linalg.norm(fd - K @ d.ravel()) < 1e-5 * np.linalg.norm(fd)


def cs_pattern(mesh):
    return kn.sparse_pattern(kn.element_dofs(mesh), 3 * mesh.nvertices)


def _incline_scene(mu, incline=0.3, duration=0.025):
    return with_updates(Scene(), {
        "rod.length": "4 mm", "rod.diameter": "2 mm", "rod.density": 1000.0,
        "rod.youngs_modulus": "10 MPa", "rod.poisson_ratio": 0.3, "damping.time": 1e-3,
        "ground.incline": incline, "ground.friction": mu, "run.duration": duration,
        "run.output_interval": duration / 10, "run.stop_when_steady": False,
        "fem3d.mesh": "coarse"})


def _downhill_acceleration(res, scene):
    g = ground_coordinates(res.x.mean(axis=1), scene)[:, 1]
    sel = res.t >= 0.2 * res.t[-1]  # skip the settling of the first contact
    return -2 * np.polyfit(res.t[sel], g[sel], 2)[0]


def test_cylinder_rolls_down_an_incline_without_slip():
    from fem3d.simulate import simulate
    a, mu = 0.3, 0.5  # mu > tan(a) / 3 = 0.103
    scene = _incline_scene(mu, a)
    res = simulate(scene)
    acc = _downhill_acceleration(res, scene)
    assert acc == pytest.approx(2 / 3 * 9.81 * math.sin(a), rel=0.03)
    # second-order end differences: a first-order one lags the accelerating rod by
    # a dt / 2, about 5% of v here
    v = np.gradient(ground_coordinates(res.x.mean(axis=1), scene)[:, 1], res.t, edge_order=2)
    assert res.spin_rate[-1] * R == pytest.approx(-v[-1], rel=0.03)  # no slip: omega R = v


def test_cylinder_slides_when_friction_is_far_too_small():
    from fem3d.simulate import simulate
    a, mu = 0.3, 0.02
    scene = _incline_scene(mu, a)
    res = simulate(scene)
    acc = _downhill_acceleration(res, scene)
    assert acc == pytest.approx(9.81 * (math.sin(a) - mu * math.cos(a)), rel=0.03)
    v = -np.gradient(ground_coordinates(res.x.mean(axis=1), scene)[:, 1], res.t)[-1]
    assert abs(res.spin_rate[-1]) * R < 0.5 * v  # mostly sliding
