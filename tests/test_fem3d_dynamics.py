"""Generalized-alpha dynamics: energy of a free tumbling, vibrating rod; the
scheme's parameters; the step floor; a free rod bent by the Eulerian field."""
import math

import numpy as np
import pytest

from fem3d import kernels as kn
from fem3d.dynamics import (ConvergenceError, DynamicModel, GeneralizedAlpha, Integrator,
                            StepControl)
from fem3d.mesh import MeshResolution, cylinder_mesh

L, R, E, RHO = 4e-3, 0.5e-3, 1e6, 1000.0


def test_chung_hulbert_parameters():
    s = GeneralizedAlpha(1.0)
    assert (s.alpha_m, s.alpha_f, s.gamma, s.beta) == pytest.approx((0.5, 0.5, 0.5, 0.25))
    s = GeneralizedAlpha(0.0)
    assert (s.alpha_m, s.alpha_f, s.gamma, s.beta) == pytest.approx((-1.0, 0.0, 1.5, 1.0))
    with pytest.raises(ValueError, match="rho_inf"):
        GeneralizedAlpha(1.2)


def _free_model(beta=0.0):
    mesh = cylinder_mesh(L, R, MeshResolution(8, 1, 4))
    return DynamicModel(mesh, kn.material(E, 0.3, beta=beta), RHO, np.zeros(3), R)


def _tumbling_velocity(model):
    """Rigid spin about a transverse axis + about the rod axis, plus a bending
    velocity field: a free body that tumbles and vibrates."""
    X = model.mesh.p.T
    w = np.array([30.0, 0.0, 80.0])  # rad/s
    v = np.cross(w, X)
    v[:, 1] += 0.05 * math.sqrt(E / RHO) * 1e-2 * np.cos(math.pi * X[:, 0] / L)
    return v.ravel()


def _energy(model, s):
    return model.kinetic_energy(s.v) + model.elastic_energy(s.u, s.modes, s.eps)


@pytest.fixture(scope="module")
def free():
    return _free_model()


def test_energy_stays_bounded_without_damping(free):
    model = free
    v0 = _tumbling_velocity(model)
    T1 = 2 * math.pi * L**2 / (4.73**2 * math.sqrt(E * R**2 / 4 / RHO))  # 1st free bending period
    for rho_inf, band in ((1.0, 0.02), (0.8, None)):
        ctrl = StepControl(dt=T1 / 20, dt_min=T1 / 2000, dt_max=T1 / 20, force_scale=1e-6,
                           rtol=1e-8, max_travel=1.0)
        integ = Integrator(model, ctrl, GeneralizedAlpha(rho_inf))
        s = model.initial_state(0.0, v0=v0)
        e0 = _energy(model, s)
        energies = []
        for k in range(12):
            s = integ.advance(s, (k + 1) * T1 / 4)
            energies.append(_energy(model, s))
        energies = np.array(energies) / e0
        assert np.all(np.isfinite(energies))
        assert energies.max() < 1.0 + 1e-3 if band is None else abs(energies - 1).max() < band
        assert energies.min() > 0.9
        # a free symmetric top keeps its spin about the symmetry (rod) axis: 30 rad/s
        assert model.spin(s.u, s.v) == pytest.approx(30.0, rel=0.02)


def test_step_floor_raises_convergence_error(free):
    model = free
    ctrl = StepControl(dt=1e-3, dt_min=0.9e-3, dt_max=1e-3, max_iterations=1, rtol=1e-14,
                       force_scale=1.0)
    integ = Integrator(model, ctrl)
    s = model.initial_state(0.0, v0=_tumbling_velocity(model))
    with pytest.raises(ConvergenceError, match="time step fell below"):
        integ.advance(s, 0.01)


def test_free_rod_takes_the_section_integral_curvature():
    """Light from above (d = R), small amplitude, no ground and no gravity: the
    rod bends to kappa = c(z) |amp| / R, z = d / R = 1, measured on the middle
    half of its centreline, concave toward the light."""
    from rodmodel.scene import Scene, with_updates
    from rodmodel.stimulus import section_factors
    from fem3d.simulate import simulate

    amp = -0.01
    scene = with_updates(Scene(), {
        "rod.length": "6 mm", "rod.diameter": "1 mm", "rod.density": 1000.0,
        "rod.youngs_modulus": "1 MPa", "rod.poisson_ratio": 0.3, "damping.time": 2e-3,
        "ground.enabled": False, "ground.gravity": 0.0, "run.duration": 0.03,
        "run.output_interval": 0.01, "run.stop_when_steady": False})
    d = {"name": "free", "stimulus": [{"kind": "light", "amplitude": amp, "elevation": math.pi / 2,
                                       "schedule": [[0.0, 0.0], [0.005, 1.0]]}]}
    from rodmodel.scene import scene_from_dict, scene_to_dict
    sd = scene_to_dict(scene, units=False)
    sd.update(d)
    scene = scene_from_dict(sd)
    res = simulate(scene, mesh=MeshResolution(16, 2, 12))
    c = res.x[-1]
    m = c.shape[0]
    mid = c[m // 4: m - m // 4]
    # circle through the middle part, in the x-z plane
    x, z = mid[:, 0], mid[:, 2]
    A = np.stack([x, z, np.ones_like(x)], axis=1)
    sol, *_ = np.linalg.lstsq(A, x**2 + z**2, rcond=None)
    xc, zc = sol[0] / 2, sol[1] / 2
    rho = math.sqrt(sol[2] + xc**2 + zc**2)
    kappa_rod = section_factors(1.0)[1][0] * abs(amp) / (0.5e-3)
    assert 1 / rho == pytest.approx(kappa_rod, rel=0.03)
    assert zc > mid[:, 2].mean()  # centre of curvature above: concave toward the light


def _kelvin_voigt_creep(t, beta, ramp):
    """Fraction of the final strain that a Kelvin-Voigt solid (retardation time
    beta) has reached at t under a load ramped linearly over ``ramp``:
    e + beta de/dt = min(t / ramp, 1)."""
    def up(t):
        return (t - beta * (1.0 - math.exp(-t / beta))) / ramp
    if t <= ramp:
        return up(t)
    a = math.exp(-(t - ramp) / beta)
    return up(ramp) * a + (1.0 - a)


def test_free_rod_creeps_into_its_bend_with_the_kelvin_voigt_time():
    """Light from above switched on over 5 ms, small amplitude, no ground and
    no gravity, beta = 10 ms (overdamped: the bending period is ~1 ms): the
    curvature of the middle half follows the Kelvin-Voigt creep
    kappa(t) = kappa* c(t) of the closed form, c from _kelvin_voigt_creep,
    kappa* the section-integral curvature (measured 1.6% behind at 8 ms: the
    finite-strain law's rate depends on the elastic stretch)."""
    from rodmodel.measures import circle_radius
    from rodmodel.scene import Scene, scene_from_dict, scene_to_dict, with_updates
    from rodmodel.stimulus import section_factors
    from fem3d.simulate import simulate

    amp, beta = -0.01, 0.01
    scene = with_updates(Scene(), {
        "rod.length": "6 mm", "rod.diameter": "1 mm", "rod.density": 1000.0,
        "rod.youngs_modulus": "1 MPa", "rod.poisson_ratio": 0.3, "damping.time": beta,
        "ground.enabled": False, "ground.gravity": 0.0, "run.duration": 0.02,
        "run.output_interval": 0.004, "run.stop_when_steady": False})
    sd = scene_to_dict(scene, units=False)
    sd.update({"name": "creep", "stimulus": [{"kind": "light", "amplitude": amp,
                                              "elevation": math.pi / 2,
                                              "schedule": [[0.0, 0.0], [0.005, 1.0]]}]})
    res = simulate(scene_from_dict(sd), mesh=MeshResolution(16, 2, 12))
    kappa_star = section_factors(1.0)[1][0] * abs(amp) / 0.5e-3
    for t in (0.008, 0.012, 0.02):
        i = int(np.argmin(np.abs(res.t - t)))
        m = res.x.shape[1]
        rho = circle_radius(res.x[i, m // 4: m - m // 4][:, [0, 2]])  # middle half, x-z
        assert 1 / rho == pytest.approx(kappa_star * _kelvin_voigt_creep(res.t[i], beta, 0.005),
                                        rel=0.03)


@pytest.mark.parametrize("surface", [False, True])
def test_eigenstrain_coupling_matches_finite_differences(surface):
    """The Newton step's eigenstrain term (d f / d eps)(d eps / d u) du, a JAX
    forward-mode product, against central differences of the condensed internal
    force when only the eigenstrain follows u + h du (light from 60 deg, a
    rolled and bent state, so every part of the depth profile moves); with the depth
    through the reference disk and to the sections' current surface
    (fem3d.surface_depth), whose field a rigid shift of the rod leaves as it is."""
    from rodmodel import load_scene
    from rodmodel.scene import with_updates
    from fem3d.simulate import build_model

    scene = with_updates(load_scene("light-angle"), {"rod.length": "3 mm",
                                                     "fem3d.eigenstrain_tangent": True,
                                                     "fem3d.surface_depth": surface})
    model, _ = build_model(scene, MeshResolution(8, 1, 6))
    rng = np.random.default_rng(5)
    X = model.mesh.p.T
    c = np.array([0.0, 0.0, scene.rod.radius])
    a = 0.7  # turn the section about the rod axis, bend it a little
    Q = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Xr = (X - c) @ Q.T + c
    Xr[:, 2] += 20.0 * (X[:, 0] - X[:, 0].mean()) ** 2
    u = (Xr - X).ravel() + 1e-7 * rng.standard_normal(model.ndof)
    t = 1.0
    eps = model.eigenstrain_field(u, t)
    z = np.zeros((model.ne, 11, 3))
    modes = kn.zero_state(model.ne, model.ndof)
    for _ in range(30):  # converge the element modes at u
        _, _, modes, Ec = model.assemble(u, modes, eps, z, z, 0.0)
    du = 1e-6 * rng.standard_normal(model.ndof)
    h = 1e-3
    Rp = model.assemble(u, modes, model.eigenstrain_field(u + h * du, t), z, z, 0.0)[0]
    Rm = model.assemble(u, modes, model.eigenstrain_field(u - h * du, t), z, z, 0.0)[0]
    fd = (Rp - Rm) / (2 * h)
    jvp = model.eigenstrain_coupling(u, t, Ec, du)
    assert np.linalg.norm(fd) > 0
    assert np.linalg.norm(jvp - fd) < 1e-5 * np.linalg.norm(fd)
    shift = np.tile([2e-4, -1e-4, 3e-4], model.ndof // 3)
    assert np.allclose(model.eigenstrain_field(u + shift, t), eps, rtol=0, atol=1e-12)


def test_power_budget_closes_in_3d():
    """Light from 60 deg on a short rod lying on the ground, with Kelvin-Voigt
    damping, friction and contact: the change of kinetic + elastic +
    gravitational energy equals the time integral of the budget
    (DynamicModel.power_budget: drive - viscous + contact, computed from each
    state independently of the step's residual), with the trapezoidal rule
    (rho_inf = 1) so that the integrator adds no dissipation of its own."""
    from rodmodel import load_scene
    from rodmodel.scene import with_updates
    from fem3d.simulate import _control, build_model

    scene = with_updates(load_scene("light-angle"), {"rod.length": "3 mm"})
    model, st = build_model(scene, MeshResolution(8, 1, 6))
    ctrl = _control(scene, model, st)
    ctrl.dt_max = 2.5e-4
    integ = Integrator(model, ctrl, GeneralizedAlpha(1.0))
    s = model.initial_state(0.0)

    def energy(s):
        return (model.kinetic_energy(s.v) + model.elastic_energy(s.u, s.modes, s.eps)
                + model.potential_energy(s.u))

    t, E, P = [0.0], [energy(s)], [model.power_budget(s)]
    for k in range(1, 121):
        s = integ.advance(s, k * 2.5e-4)
        t.append(s.t)
        E.append(energy(s))
        P.append(model.power_budget(s))
    P = {k: np.array([p[k] for p in P]) for k in P[0]}
    net = P["stimulus"] - P["viscous"] + P["contact"] + P["push"]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (net[1:] + net[:-1]) * np.diff(t))])
    drive = np.trapezoid(P["stimulus"], t)
    assert drive > 0 and np.all(P["viscous"] >= 0)
    assert np.abs(P["contact"]).max() > 0.01 * np.abs(net).max()  # the ground takes part
    assert np.abs((np.array(E) - E[0]) - work).max() < 0.005 * drive  # measured 3e-4


@pytest.mark.parametrize("bbar", [False, True])
def test_section_moments_of_saint_venant_bending_and_its_rate(bbar):
    """DynamicModel.section_moments against a closed form: Saint-Venant's pure bending
    field (u_x = -k x z, u_y = nu k y z, u_z = k x^2 / 2 + nu k (z^2 - y^2) / 2, the
    exact linear-elastic solution, stress sigma_xx = -E k z alone) imposed on a short
    rod (nu = 0.45), with the same field at rate kdot as its velocity. Every station
    carries the couple -E I k about y (I of the O-grid's polygon) within 3% (the hexes'
    own bending error, +2.6% on this mesh); the uniaxial part beta E D_00 of the viscous
    stress is -beta E I kdot to 1e-4 (the fibre rates are the field's). With
    fem3d.viscous_bbar the viscous couple is beta kdot / k times the elastic one to 1e-6
    (B-bar viscous, F-bar elastic: beta is the element's retardation time too);
    pointwise it is within 10% (measured 1.093 against the elastic 1.026: the hex's
    parasitic volumetric rate meets lam = 9 mu)."""
    import dataclasses

    from fem3d.mesh import polygon_section
    from fem3d.simulate import build_model
    from rodmodel.scene import Scene, with_updates

    scene = with_updates(Scene(), {"rod.length": "4 mm", "rod.diameter": "1 mm",
                                   "rod.poisson_ratio": 0.45, "ground.enabled": False,
                                   "ground.gravity": 0.0, "damping.time": 0.05,
                                   "fem3d.viscous_bbar": bbar})
    scene = dataclasses.replace(scene, stimulus=())
    model, _ = build_model(scene, MeshResolution(16, 2, 8))
    R, E, nu, beta = scene.rod.radius, scene.rod.youngs_modulus, 0.45, 0.05
    X = model.mesh.p.T
    x, y, z = X[:, 0] - X[:, 0].mean(), X[:, 1] - X[:, 1].mean(), X[:, 2] - X[:, 2].mean()

    def bending(k):
        return np.stack([-k * x * z, nu * k * y * z,
                         0.5 * k * x**2 + 0.5 * nu * k * (z**2 - y**2)], axis=1).ravel()

    k, kdot = 1e-4 / R, 2e-3 / R
    m = model.section_moments(model.initial_state(0.0, bending(k), bending(kdot)))
    inertia = polygon_section(16)[1] * math.pi * R**4 / 4
    inner = (m["s"] > 0.2) & (m["s"] < 0.8)  # away from the free end faces
    elastic, viscous, uniaxial = (m[p][inner] for p in ("elastic", "viscous", "viscous_uniaxial"))
    assert np.allclose(elastic[:, 1], -E * inertia * k, rtol=3e-2, atol=0)
    assert np.allclose(uniaxial[:, 1], -beta * E * inertia * kdot, rtol=1e-4, atol=0)
    if bbar:
        assert np.allclose(viscous, beta * kdot / k * elastic, rtol=0,
                           atol=1e-6 * np.abs(viscous).max())
    else:
        assert np.allclose(viscous[:, 1], -beta * E * inertia * kdot, rtol=0.1, atol=0)
    for part in (elastic, viscous, uniaxial):
        assert np.abs(part[:, [0, 2]]).max() < 1e-3 * np.abs(part[:, 1]).max()
