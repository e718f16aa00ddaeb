"""The rod model's ground contact against closed forms: the penalty pressure of a
bent rod resting on the plane, wherever its lowest point falls between the nodes."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rodmodel import rod
from rodmodel.contact import ground_contact, penetration_moments
from rodmodel.scene import builtin_scene, with_updates

jax.config.update("jax_enable_x64", True)


def _random_quadratics(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(3, n)) * np.array([1.0, 3.0, 10.0])[:, None]
    q[2] *= rng.random(n) > 0.2  # some linear ones
    lo = np.where(rng.random(n) < 0.3, 0.0, -0.5)
    return q, lo, np.full(n, 0.5)


def _fine_moments(q, lo, hi):
    """The three moments by a trapezoid rule on 20,001 points (numpy)."""
    s = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, 20_001)[None, :]
    P = np.maximum(0.0, q[0][:, None] + q[1][:, None] * s + q[2][:, None] * s**2)
    return np.array([np.trapezoid(P**1.5, s, axis=1), np.trapezoid(s * P**1.5, s, axis=1),
                     np.trapezoid(np.sqrt(P), s, axis=1)])


def test_penetration_moments_match_quadrature():
    """int P+^(3/2) ds, int s P+^(3/2) ds and int P+^(1/2) ds of random quadratics (no
    roots, one, two, linear, flat; vertices inside and outside) against a fine
    trapezoid rule."""
    q, lo, hi = _random_quadratics(300)
    got = np.array(penetration_moments(*(jnp.asarray(a) for a in (*q, lo, hi))))
    # 20,001 points: 2e-7 of the largest value from 200,001 (its root ends converge as
    # h^1.5), far inside the tolerance below
    want = _fine_moments(q, lo, hi)
    scale = np.abs(want).max(axis=1, keepdims=True)
    np.testing.assert_array_less(np.abs(got - want) / scale, 5e-4)


def _exact_moments(q, lo, hi):
    """The three moments of one quadratic by adaptive quadrature (scipy), split at the
    real roots: accurate to ~1e-12, where the trapezoid rule's root ends are not."""
    from scipy.integrate import quad

    roots = [r.real for r in np.roots(q[::-1]) if abs(r.imag) < 1e-14 and lo < r.real < hi] \
        if np.any(q[1:]) else []
    P = lambda s: max(0.0, q[0] + q[1] * s + q[2] * s * s)  # noqa: E731
    kw = dict(points=roots or None, epsabs=1e-14, epsrel=1e-12, limit=200)
    return np.array([quad(lambda s: P(s)**1.5, lo, hi, **kw)[0],
                     quad(lambda s: s * P(s)**1.5, lo, hi, **kw)[0],
                     quad(lambda s: np.sqrt(P(s)), lo, hi, **kw)[0]])


def test_penetration_moments_derivatives_are_the_integrals_own():
    """The moments' JVP (Leibniz, `penetration_moments`' custom rule) along each of
    q0, q1, q2, lo, hi against central differences of the integrals by adaptive
    quadrature: within 1% of the largest value of each (the error is the 6-point
    quadrature's of the derivative integrals, the P+^(-1/2) one the hardest: 9.4e-4 at
    most on these 60 quadratics, 7.1e-3 over 1,000, measured 2026-12-24; the ends'
    terms are exact); a wrong rule (the 3/2 missing) is off by a third."""
    q, lo, hi = _random_quadratics(60, seed=1)
    args = [jnp.asarray(a) for a in (*q, lo, hi)]
    h = 1e-6
    for k in range(5):
        t = [jnp.zeros_like(a) for a in args]
        t[k] = jnp.ones_like(args[k])
        _, got = jax.jvp(lambda *a: jnp.stack(penetration_moments(*a)), args, t)
        want = []
        for i in range(q.shape[1]):
            a = np.array([q[0, i], q[1, i], q[2, i], lo[i], hi[i]])
            up, down = a.copy(), a.copy()
            up[k] += h
            down[k] -= h
            want.append((_exact_moments(up[:3], *up[3:]) - _exact_moments(down[:3], *down[3:]))
                        / (2 * h))
        want = np.array(want).T
        scale = np.abs(want).max(axis=1, keepdims=True)
        np.testing.assert_array_less(np.abs(np.asarray(got) - want) / scale, 1e-2)
        if k == 0:  # d/dq0 int P+^(3/2) = 3/2 int P+^(1/2): without the 3/2 it fails
            assert np.max(np.abs(np.asarray(got[0]) / 1.5 - want[0]) / scale[0]) > 0.3


def _resting_arc(n_elements: int, bottom_in_element: float, rc: float, depth: float):
    """Nodes and frames of a rod bent to a circular arc of radius rc (vertical plane
    x-z) that sinks `depth` into the ground at its lowest point, which falls at the
    fraction `bottom_in_element` of an element near the rod's middle."""
    scene = with_updates(builtin_scene("light-angle"), {"rod_model.n_elements": n_elements})
    p = rod.make_params(scene)
    R, l0 = scene.rod.radius, scene.rod.length / n_elements
    s0 = -(n_elements // 2 + bottom_in_element) * l0  # arc length of node 0 from the bottom
    theta = (s0 + l0 * np.arange(n_elements + 1)) / rc
    zc = rc + R - depth
    x = np.stack([rc * np.sin(theta), 0 * theta, zc - rc * np.cos(theta)], axis=1)
    d3 = np.diff(x, axis=0)
    d3 /= np.linalg.norm(d3, axis=1, keepdims=True)
    d1 = np.broadcast_to([0.0, 1.0, 0.0], d3.shape)
    frames = np.stack([d1, np.cross(d3, d1), d3], axis=2)
    return p, jnp.asarray(x), jnp.asarray(frames), R


# force tolerance: the patch parabola (tangents interpolated between the elements)
# sits rc dtheta^4 / 55 above the circle at an element's middle (dtheta = l0 / rc): 0.13
# um of the 1 um depth at 8 elements (the force goes as depth^2: up to -25% there, the
# resultant's place is still right), 8 nm at 16
@pytest.mark.parametrize("n_elements, force_tol", [(8, 0.3), (16, 0.02), (64, 0.02),
                                                   (160, 0.02)])
def test_bent_rod_contact_force_acts_at_its_lowest_point(n_elements, force_tol):
    """A rod bent to a 10 mm circle, sunk 1 um: the resultant of the contact forces
    and couples is the integral of the line load k (-gap)^(3/2) over the contact,
    k d^(3/2) a 3 pi / 8 with the half-width a = sqrt(2 d rc^2 / (rc + R)), acting at
    the arc's lowest point (x = 0), wherever that falls between the nodes: a contact
    narrower than an element (8-16 elements), or spread over several (64, 160). A force
    pinned to fixed points per element would sit up to half an element (0.8 mm at 8,
    6 a) away. Force errors measured: 8 elements up to -24%, 16 -1.5%, 64 -0.01%."""
    rc, depth = 10e-3, 1e-6
    for frac in (0.0, 0.2, 0.5, 0.75):
        p, x, R_, radius = _resting_arc(n_elements, frac, rc, depth)
        f, couple = ground_contact(x, 0 * x, R_, jnp.zeros((n_elements, 3)), p)
        f, couple = np.asarray(f), np.asarray(couple)
        lab_couple = np.einsum("nij,nj->ni", np.asarray(R_), couple)
        F = f.sum(axis=0)
        M = np.cross(np.asarray(x), f).sum(axis=0) + lab_couple.sum(axis=0)
        a = math.sqrt(2 * depth * rc**2 / (rc + radius))
        expected = float(p.k_contact) * depth**1.5 * a * 3.0 * math.pi / 8.0
        assert F[2] == pytest.approx(expected, rel=force_tol)
        assert abs(F[0]) < 1e-9 * F[2] and abs(F[1]) < 1e-9 * F[2]  # no friction at rest
        x_resultant = -M[1] / F[2]
        assert abs(x_resultant) < 0.02 * a, (frac, x_resultant, a)


def test_a_swollen_section_lifts_the_rod_by_its_mean_transverse_eigenstretch():
    """rod_model.section_swelling: a straight rod lit equally from both sides (no
    curvature, a uniform mean eigenstrain <eps*> = 2 eps m(1)) lies with its centre
    R (1 - nu_s <eps*>) above the ground, less the static penetration under its weight
    (contact_penetration R, x (1/lambda)^(2/3) for the weight per contracted length):
    the eigenstrain law's disk mean m(z) (stimulus.section_factors), not the contact
    code, gives the expected height."""
    from rodmodel.scene import scene_from_dict, scene_to_dict
    from rodmodel.simulation import simulate
    from rodmodel.stimulus import section_factors

    base = with_updates(builtin_scene("light-angle"), {
        "rod_model.section_swelling": True, "run.duration": "0.4 s",
        "run.stop_when_steady": False, "rod_model.n_elements": 12})
    d = scene_to_dict(base, units=False)
    amp = -0.05
    d["stimulus"] = [dict(d["stimulus"][0], amplitude=amp, elevation=0.0, azimuth=az)
                     for az in (0.0, math.pi)]
    scene = scene_from_dict(d)
    r = simulate(scene, budget=False)
    R, nu_s = scene.rod.radius, scene.rod.stimulus_poisson_ratio
    mean = 2 * amp * float(section_factors(1.0)[0][0])
    sink = scene.rod_model.contact_penetration * R * (1 + mean) ** (-2 / 3)
    height = r.x[-1][2:-2, 2]  # the end patches carry half an element: 6e-4 R lower
    assert np.ptp(height) < 1e-4 * R  # straight
    assert height.mean() == pytest.approx(R * (1 - nu_s * mean) - sink, abs=1e-4 * R)
    assert R * (1 - nu_s * mean) - R > 0.02 * R  # the swelling is what is measured
