"""The eigenstrain law and its cross-section reduction, against independent quadrature."""

import math

import numpy as np
import pytest

from rodmodel.scene import Scene, Source
from rodmodel.stimulus import (SourceArrays, disk_rule, eigenstretch, finite_section,
                               mask_fraction, point_eigenstrain, schedule_factor,
                               section_eigenstrain, section_factors, section_table,
                               source_arrays)


def polar_disk_moments(z, n=1200):
    """Independent midpoint quadrature in polar coordinates over the unit disk, source
    toward +y: depth along the in-plane ray is sqrt(1 - x^2) - y."""
    r = (np.arange(n) + 0.5) / n
    th = (np.arange(n) + 0.5) / n * 2 * np.pi
    R, T = np.meshgrid(r, th, indexing="ij")
    x, y = R * np.cos(T), R * np.sin(T)
    f = np.exp(-(np.sqrt(1 - x**2) - y) / z)
    dA = R / n * (2 * np.pi / n)
    return (f * dA).sum() / np.pi, (f * y * dA).sum() / (np.pi / 4)


@pytest.mark.parametrize("z", [0.05, 0.3, 1.0, 2.0, 10.0])
def test_section_factors_match_2d_quadrature(z):
    m, c = section_factors(z)
    m_ref, c_ref = polar_disk_moments(z)
    assert m[0] == pytest.approx(m_ref, rel=2e-4)
    assert c[0] == pytest.approx(c_ref, rel=2e-4)


def test_section_factor_limits():
    m, c = section_factors(np.array([1e-4, 1e4]))
    assert m[0] == pytest.approx(2e-4 / math.pi, rel=1e-3)  # thin skin: m ~ 2z/pi
    assert c[0] == pytest.approx(2e-4, rel=1e-3)  # c ~ 2z
    assert m[1] == pytest.approx(1.0, abs=1e-3) and abs(c[1]) < 1e-3  # uniform field


def test_table_interpolation_accuracy():
    tab = section_table(2.0)
    z = np.linspace(0.01, 1.99, 37)
    m, c = tab(z)
    m_ex, c_ex = section_factors(z)
    assert np.max(np.abs(m - m_ex)) < 1e-5 and np.max(np.abs(c - c_ex)) < 1e-5


def test_point_field_integrates_to_the_section_reduction():
    """The 3D model's pointwise field, integrated over a tilted section, gives the rod
    model's reduced mean eigenstrain and eigen-curvature (one law, both models)."""
    scene = Scene(stimulus=(Source(kind="light", amplitude=-0.1, elevation=math.radians(50),
                                   azimuth=math.radians(20)),))
    src = source_arrays(scene)
    R = scene.rod.radius
    # a section frame tilted about z and then y (columns d1, d2, d3)
    a, b = 0.4, -0.3
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    frame = Ry @ Rz @ np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    d1, d2, d3 = frame[:, 0], frame[:, 1], frame[:, 2]
    n = 600
    r = (np.arange(n) + 0.5) / n * R
    th = (np.arange(n) + 0.5) / n * 2 * np.pi
    rr, tt = np.meshgrid(r, th, indexing="ij")
    q1, q2 = (rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel()
    pts = q1[:, None] * d1 + q2[:, None] * d2
    dA = (rr * (R / n) * (2 * np.pi / n)).ravel()
    eps = point_eigenstrain(pts, np.zeros_like(pts), np.tile(d3, (len(pts), 1)),
                            np.full(len(pts), 0.5), 1.0, src, R)
    A, I = math.pi * R**2, math.pi * R**4 / 4
    mean_q = (eps * dA).sum() / A
    kap_q = -np.array([(eps * q1 * dA).sum(), (eps * q2 * dA).sum()]) / I
    mean_s, kap_s = section_eigenstrain(frame[None], 1.0, src, np.ones((1, 1)),
                                        section_table(1.0), R)
    assert mean_s[0] == pytest.approx(mean_q, rel=2e-3)
    assert kap_s[0] == pytest.approx(kap_q, rel=2e-3)


def test_schedule_and_mask():
    scene = Scene(stimulus=(Source(schedule=((0.0, 0.0), (1.0, 1.0), (2.0, 0.5))),))
    src = source_arrays(scene)
    assert schedule_factor(src, 0.5)[0] == pytest.approx(0.5)
    assert schedule_factor(src, 1.5)[0] == pytest.approx(0.75)
    assert schedule_factor(src, 9.0)[0] == pytest.approx(0.5)
    lit = mask_fraction(np.array([0.0, 0.5, 0.6]), np.array([0.5, 0.6, 1.0]),
                        np.array([[0.0, 2 / 3]]))
    assert lit[0] == pytest.approx([1.0, 1.0, (2 / 3 - 0.6) / 0.4])


def test_point_field_derivative_is_finite_on_and_off_the_disk():
    """fem3d's Newton step differentiates the pointwise field (forward mode): at
    points on the lit rim, beside the disk (where the ray misses it) and inside,
    the derivative must be finite, and inside it must match central differences."""
    import jax

    jax.config.update("jax_enable_x64", True)  # as both models run
    import jax.numpy as jnp

    scene = Scene(stimulus=(Source(kind="light", amplitude=-0.1, elevation=math.radians(60)),))
    src = source_arrays(scene)
    R = scene.rod.radius
    axis = np.array([1.0, 0.0, 0.0])
    # inside, beside the disk seen from the source (|q x g| > R), and on its silhouette
    g = src.direction[0] - (src.direction[0] @ axis) * axis
    side = np.cross(axis, g / np.linalg.norm(g))
    pts = np.array([[0.0, 0.3 * R, -0.2 * R], 1.05 * R * side, R * side])

    def field(p):
        return point_eigenstrain(p, jnp.zeros_like(p), jnp.tile(axis, (3, 1)),
                                 jnp.full(3, 0.5), 1.0, src, R, jnp)

    d = np.array([[0.0, 1.0, 0.5]] * 3) * 1e-3 * R
    tangent = np.asarray(jax.jvp(field, (jnp.asarray(pts),), (jnp.asarray(d),))[1])
    assert np.all(np.isfinite(tangent))
    fd = (np.asarray(field(jnp.asarray(pts + 1e-3 * d))) -
          np.asarray(field(jnp.asarray(pts - 1e-3 * d)))) / 2e-3
    assert tangent[0] == pytest.approx(fd[0], rel=1e-6)


# ----------------------------------------------------------------- finite section law
def _sources(amplitude, depth, directions):
    K = len(directions)
    return SourceArrays(np.array(directions, float), np.full(K, amplitude), np.full(K, depth),
                        np.zeros((K, 2)), np.zeros((K, 1)), np.ones((K, 1)))


@pytest.mark.parametrize("z", [0.3, 1.0, 3.0])
def test_finite_section_at_small_eigenstrain_is_the_linear_reduction(z):
    """As eps* -> 0 the finite law's load-free strains are the disk integrals of the
    linear law (an independent 1D chord quadrature, finely tabulated) and its
    stiffnesses those of the unstimulated disk, for an oblique ray."""
    R = 0.29e-3
    src = _sources(-1e-7, z * R / 0.6, [[0.0, 0.6, 0.8]])  # |u_perp| = 0.6: z = d 0.6 / R
    frame = np.eye(3)[None]
    mean, kstar, axial, bending = finite_section(frame, 0.0, src, np.ones((1, 1)), R, 0.5,
                                                 disk_rule())
    m, c = section_eigenstrain(frame, 0.0, src, np.ones((1, 1)),
                               section_table(4.0, 40001), R)
    assert mean[0] == pytest.approx(m[0], rel=1e-5)
    np.testing.assert_allclose(kstar[0], [-c[0, 1], c[0, 0], 0.0], rtol=1e-5,
                               atol=1e-5 * np.abs(c).max())
    assert axial[0] == pytest.approx(math.pi * R**2, rel=1e-5)
    np.testing.assert_allclose(bending[0], math.pi * R**4 / 4 * np.eye(2), rtol=1e-5,
                               atol=1e-12 * R**4)


@pytest.mark.parametrize("nu_s", [0.5, 0.0, -1.0])
def test_finite_section_of_a_uniform_eigenstrain_is_the_stretched_disk(nu_s):
    """A uniform field (depth >> R) is stress-free at sigma_3 = eps*, kappa = 0, and the
    disk it makes (axis lambda_a = 1 + eps*, radius lambda_t R) has, per reference strain,
    stretch stiffness E A J_s / lambda_a^2 and bending stiffness E I lambda_t^4 / lambda_a
    (closed form: the natural-configuration beam E (lambda_t^4 I) bent per
    reference length)."""
    R, eps = 0.29e-3, -0.19
    src = _sources(eps, 1e6 * R, [[0.0, 1.0, 0.0]])
    mean, kstar, axial, bending = finite_section(np.eye(3)[None], 0.0, src, np.ones((1, 1)),
                                                 R, nu_s, disk_rule())
    lam_a, lam_t, J_s = eigenstretch(eps, nu_s)
    assert mean[0] == pytest.approx(eps, rel=1e-5)
    assert np.abs(kstar[0]).max() < 1e-5 / R  # the field still varies by ~1e-6 across
    assert axial[0] == pytest.approx(math.pi * R**2 * J_s / lam_a**2, rel=1e-5)
    np.testing.assert_allclose(bending[0], math.pi * R**4 / 4 * lam_t**4 / lam_a * np.eye(2),
                               rtol=1e-5, atol=1e-10 * R**4)


def test_finite_section_with_the_ray_along_the_axis_is_the_unlit_disk():
    """A ray along the rod's axis (|u_perp| = 0) reaches no depth of the section: the
    unstimulated disk, finite (the rule falls back to the d1, d2 axes)."""
    R = 0.29e-3
    mean, kstar, axial, bending = finite_section(
        np.eye(3)[None], 0.0, _sources(-0.19, R, [[0.0, 0.0, 1.0]]), np.ones((1, 1)), R, 0.5,
        disk_rule())
    assert mean[0] == 0.0 and np.all(kstar == 0.0)
    assert axial[0] == pytest.approx(math.pi * R**2, rel=1e-12)
    np.testing.assert_allclose(bending[0], math.pi * R**4 / 4 * np.eye(2), rtol=1e-12,
                               atol=1e-12 * R**4)


def test_polygon_depth_of_a_fine_regular_polygon_is_the_disk_depth():
    """The depth to a polygonal section surface (the 3D model's, fem3d.surface_depth)
    on a 2048-gon inscribed in the disk: the disk's chord depth to within the polygon's
    sagitta over the obliquity, for random points, rays and obliquities; and a
    translated polygon and point give the same depth."""
    from rodmodel.stimulus import disk_depth, polygon_depth

    R, m = 0.3e-3, 2048
    th = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
    V = np.stack([R * np.cos(th), R * np.sin(th), 0.0 * th], axis=-1)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.7, 0.7, (300, 3)) * R
    q[:, 2] = 0.0
    a = rng.uniform(0.0, 2.0 * np.pi, 300)
    g = np.stack([np.cos(a), np.sin(a), 0.0 * a], axis=-1)
    ob = rng.uniform(0.3, 1.0, 300)
    d_poly = polygon_depth(q, g, ob, np.broadcast_to(V, (300, m, 3)))
    sagitta = R * (1.0 - math.cos(math.pi / m))
    assert np.all(np.abs(d_poly - disk_depth(q, g, ob, R)) <= 2.0 * sagitta / ob)
    assert np.all(d_poly > 0.0)
    shift = np.array([1e-3, -2e-3, 0.0])
    assert np.allclose(polygon_depth(q + shift, g, ob, np.broadcast_to(V + shift, (300, m, 3))),
                       d_poly, rtol=1e-9, atol=1e-15)
