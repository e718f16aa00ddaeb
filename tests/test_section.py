"""The continuum cross-section of linear theory (validation.section): the plane-strain
solve against the thick-cylinder closed form, the volumetric moment identity against
that solve, the eigen-moment against rodmodel.stimulus's disk integral, and the
steady-rolling lag against a time integration along the turning material."""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from rodmodel.stimulus import section_factors
from validation import section


def test_plane_strain_disk_under_a_radial_load_is_the_closed_form():
    """Axisymmetric load f(r) on the traction-free disk: (r u)' / r = f / (lam + 2 mu) + C,
    C = 2 mu F(1) / ((lam + 2 mu)(lam + mu)), F(r) = int_0^r f rho d rho (equilibrium
    (lam + 2 mu) ((r u)'/r)' = f', sigma_rr(1) = 0)."""
    nu, d = 0.45, 0.3
    lam, mu = section.lame(1.0, nu)
    f = lambda r: np.exp(-(1.0 - r) / d)  # noqa: E731
    F1 = quad(lambda r: f(r) * r, 0.0, 1.0)[0]
    C = 2.0 * mu * F1 / ((lam + 2.0 * mu) * (lam + mu))
    x, dx = section.disk_points(nu, 5)
    r = np.hypot(x[0], x[1])
    tr = section.plane_strain_trace(f(r), nu, 5)
    exact = f(r) / (lam + 2.0 * mu) + C
    err = np.sqrt(np.sum((tr - exact) ** 2 * dx) / np.sum(exact**2 * dx))
    assert err < 2e-3


@pytest.mark.parametrize("nu, nu_s", [(0.45, 0.5), (0.3, 0.5), (0.45, -1.0), (0.0, 0.5)])
def test_volumetric_moment_of_the_in_plane_strain_is_twice_the_poisson_mismatch(nu, nu_s):
    """The plane-strain solve of the lit pattern's in-plane load gives
    m[tr P] = 2 (nu - nu_s) m[eps*] (the identity the split uses, derived with a
    compatible test field); and the eigen-moment is (pi/4) c(z) R^3 of the disk
    integral rodmodel.stimulus tabulates (to the polygon's area, refine 5)."""
    z = np.array([0.3, 0.87, 2.0])
    eigen, trace = section.moment_factors(z, nu, nu_s, 5)
    assert np.allclose(trace, 2.0 * (nu - nu_s) * eigen, rtol=1e-8, atol=1e-12)
    assert np.allclose(eigen, 0.25 * math.pi * section_factors(z)[1], rtol=2e-3)
    assert np.all(np.abs(eigen) > 0.1)


def test_the_split_vanishes_without_poisson_mismatch():
    k = np.array([[1.0, 2.0], [-3.0, 0.5]])
    w = np.array([-9.0, 4.0])
    for nu, nu_s in ((0.45, 0.45), (0.0, 0.5)):
        assert np.allclose(section.viscous_split_couple(k, w, 0.08, 1e7, nu, nu_s, 1e-13), 0.0)


def test_the_steady_lag_is_the_material_history():
    """The section's in-plane strain p follows p + beta dp/dt = P along the material,
    which turns at omega through the pattern steady in the lab: integrated in the body
    frame (m[P] turning at -omega there) to its periodic state, beta lam dm[p]/dt's
    couple is what viscous_split_couple gives algebraically."""
    E, nu, nu_s, beta, I = 1e7, 0.45, 0.5, 0.0786, 5e-15
    lam, _ = section.lame(E, nu)
    kstar_lab = np.array([120.0, -310.0])  # 1/m, the pattern's eigen-curvature in the lab
    for omega in (-9.2, 4.0):
        def rot(t):  # lab -> body components after the body turned by omega t
            c, s = math.cos(omega * t), math.sin(omega * t)
            return np.array([[c, s], [-s, c]])

        def mP(t):  # m[P] in the body frame: 2 (nu - nu_s) m[eps*], m[eps*] = I (-k2, k1)
            kb = rot(t) @ kstar_lab
            return section.in_plane_trace_factor(nu, nu_s) * I * np.array([-kb[1], kb[0]])

        T = 12 * beta + 2 * math.pi / abs(omega)
        sol = solve_ivp(lambda t, m: (mP(t) - m) / beta, (0.0, T), np.zeros(2),
                        rtol=1e-11, atol=1e-30, dense_output=True)
        m_rate = (mP(T) - sol.y[:, -1]) / beta
        direct = section.couple_of_moment(beta * lam * m_rate)
        algebraic = section.viscous_split_couple((rot(T) @ kstar_lab)[None, :],
                                                 np.array([omega]), beta, E, nu, nu_s, I)[0]
        assert np.allclose(direct, algebraic, rtol=1e-6, atol=0.0)
        assert np.linalg.norm(direct) > 0.0
