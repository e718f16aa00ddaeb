"""The 3D model's cross-section alone (fem3d.section): a rolling slice against Saint-
Venant bending and its rate, and, lit at small amplitude, against the continuum
section of linear theory (validation.section), an independent closed form."""
import math

import numpy as np
import pytest

from fem3d import kernels as kn
from fem3d.mesh import polygon_section
from fem3d.section import SectionLoad, Slice
from rodmodel.stimulus import section_factors
from validation.section import couple_of_moment, viscous_split_couple

R, E, NU, BETA = 0.29e-3, 1e7, 0.45, 0.0786
# a rolling section's kinematics (the rod model put into the middle of the medium
# light-angle state at 5.72 s, reference-disk depth): curvature, spin, light in the
# body frame
KAPPA = np.array([-201.59, 309.50])
OMEGA = -9.2064
LIGHT = (-0.11260, 0.99364)


def _steady(slice_, load, steps=48):
    res = slice_.roll(load, steps_per_turn=steps, turns=1.25)
    k = steps // 4  # the last quarter turn: the O-grid's fourfold ripple averages out
    return {key: res[key][-k:].mean(axis=0) for key in ("elastic", "viscous", "viscous_uniaxial")}


def _uniaxial_rate_couple(kappa, omega, inertia):
    """beta E I dkappa/dt of the steadily turning curvature, as a couple (m_1, m_2)."""
    mk = inertia * np.array([-kappa[1], kappa[0]])  # moment vector of the fibre strain
    return BETA * E * couple_of_moment(omega * np.array([mk[1], -mk[0]]))


def test_an_unlit_rolling_slice_is_saint_venant_bending_and_its_rate():
    """No light, a tenth of the rolling curvature (surface strain 1%): the slice's
    elastic couple is E I kappa and its viscous couple beta E I dkappa/dt (the material
    turning through a steady curvature), I the 24-gon's (fem3d.mesh.polygon_section);
    within 1.5% (measured: 0.4% and 0.8%, the 24x3 hexes' own error; at the full
    curvature, 10% strain, the viscous couple is 3% above the small-strain form)."""
    kappa = 0.1 * KAPPA
    s = Slice(R, 0.224e-3, 24, 3, kn.material(E, NU, 0.5, BETA))
    m = _steady(s, SectionLoad(tuple(kappa), OMEGA, LIGHT, 1.0, 0.0, R))
    I = math.pi * R**4 / 4 * polygon_section(24)[1]
    elastic = E * I * kappa
    assert np.linalg.norm(m["elastic"] - elastic) < 0.015 * np.linalg.norm(elastic)
    rate = _uniaxial_rate_couple(kappa, OMEGA, I)
    for key in ("viscous", "viscous_uniaxial"):
        assert np.linalg.norm(m[key] - rate) < 0.015 * np.linalg.norm(rate)


@pytest.mark.parametrize("nu_s", [0.5, 0.45])
def test_a_slice_lit_at_small_amplitude_splits_its_couples_as_linear_theory_says(nu_s):
    """alpha_t0 = -0.001 (the middle state's kinematics scaled with the amplitude): the
    3D kernels' section carries the elastic and viscous couples of the continuum
    section of linear theory (the uniaxial law's, less and plus
    validation.section.viscous_split_couple), not the uniaxial law's: at nu_s = 0.5
    the viscous couple is ~17% below beta E I dkappa/dt and the elastic one ~13% below
    E I (kappa - kappa*); at nu_s = nu both are the law's.  Within 2% of the couple
    (24x3 section, its 24-gon's I; measured at nu_s = 0.5: 1.0% viscous, 0.2% elastic.
    The 3D law's departure from linear theory is of first order in the amplitude:
    2-4% at -0.01, and at -0.19 the viscous couple is 1.25x its uniaxial part, where
    linear theory says 0.83, README)."""
    amp = -0.001
    kappa = KAPPA * amp / -0.19
    s = Slice(R, 0.224e-3, 24, 3, kn.material(E, NU, nu_s, BETA))
    m = _steady(s, SectionLoad(tuple(kappa), OMEGA, LIGHT, 1.0, amp, R))
    I = math.pi * R**4 / 4 * polygon_section(24)[1]
    centre = -(amp * section_factors(1.0)[1][0] / R) * np.array(LIGHT)
    kstar = np.array([-centre[1], centre[0]])
    extra = viscous_split_couple(kstar[None], np.array([OMEGA]), BETA, E, NU, nu_s, I)[0]
    viscous = _uniaxial_rate_couple(kappa, OMEGA, I) + extra
    elastic = E * I * (kappa - kstar) - extra
    assert np.linalg.norm(m["viscous"] - viscous) < 0.02 * np.linalg.norm(viscous)
    assert np.linalg.norm(m["elastic"] - elastic) < 0.02 * np.linalg.norm(elastic)
    if nu_s == 0.5:  # the split is there, and larger than the tolerance
        assert np.linalg.norm(extra) > 0.12 * np.linalg.norm(viscous)


def test_the_stored_rolling_states_sections_are_the_law_s_section():
    """The stored medium state (pointwise law): its middle section, solved alone on the
    medium mesh's 24x3 section at the kinematics the rod model is put into there,
    carries the couples the whole 3D rod's stresses carry (measured on the 6.72 s
    state, surface depth: elastic 0.4%, viscous 2.2%, uniaxial 0.3%, their sum 1.1%; on
    the 5.72 s state, reference-disk depth: 0.3%, 2.1%, 0.5%, 0.8%); within 4%.  The
    B-bar run's sections do not (18-51% off away from the middle, README), which is
    why B-bar is not the default."""
    from rodmodel.scene import load_scene
    from validation.compare import section_alone

    d = section_alone(load_scene("light-angle"), "validation/states/light-angle-medium.npz",
                      ("24x3",))
    a, b = d["3D"], d["slices"]["24x3"]
    for key in ("elastic", "viscous", "viscous_uniaxial"):
        assert np.linalg.norm(np.subtract(a[key], b[key])) < 0.04 * np.linalg.norm(a[key]), key


def test_a_section_mesh_that_cannot_work_is_refused_by_name():
    from validation.compare import parse_section_mesh

    assert parse_section_mesh("48x6") == (48, 6)
    with pytest.raises(ValueError, match="AROUNDxRINGS"):
        parse_section_mesh("48-6")
    with pytest.raises(ValueError, match="n_around"):
        parse_section_mesh("20x3")


def test_the_section_curls_as_the_finite_law_once_the_depth_is_to_its_surface():
    """The lit section's load-free curvature (alpha_t0 = -0.19, light across the axis):
    with the depth measured to the section's current, swollen surface
    (fem3d.surface_depth) the 3D law's section curls as the rod model's finite section
    law (rodmodel.stimulus.finite_section: measured +1.0% on 24x3, +0.75% on 48x6);
    through the reference-radius disk about the current centre (the default, the stored
    runs) the lit side's swollen material sits nearer the light than it is and the
    section curls 6.5% tighter (the 3D rod's 7-8% over the finite law, README)."""
    import jax.numpy as jnp

    from rodmodel import rod
    from rodmodel.scene import load_scene, with_updates
    from rodmodel.stimulus import source_arrays

    sc = with_updates(load_scene("light-angle"), {"rod_model.section_law": "finite"})
    p = rod.make_params(sc)
    # light along d2, across the axis d3: the frame whose d2 is the source direction
    u = np.asarray(source_arrays(sc).direction[0])
    d2 = u / np.linalg.norm(u)
    d3 = np.cross(d2, [0.0, 0.0, 1.0])
    d3 /= np.linalg.norm(d3)
    frame = jnp.asarray(np.broadcast_to(np.stack([np.cross(d2, d3), d2, d3], axis=1),
                                        (p.n, 3, 3)).copy())
    finite = np.linalg.norm(np.asarray(rod.section_law(1.0, frame, p)[1])[0])
    mat = kn.material(E, NU, 0.5, BETA)
    h = 3 * 2 * math.pi * R / 24
    surface, _ = Slice(R, h, 24, 3, mat, surface_depth=True).free_curvature(-0.19)
    disk, _ = Slice(R, h, 24, 3, mat, surface_depth=False).free_curvature(-0.19)
    assert abs(np.linalg.norm(surface) / finite - 1.0) < 0.015
    assert np.linalg.norm(disk) / finite - 1.0 > 0.05


def test_slice_viscosity_refuses_what_the_slice_cannot_take_before_compute():
    from rodmodel.scene import Scene, Source, builtin_scene, with_updates
    from validation.section import slice_viscosity

    scene = builtin_scene("light-angle")
    with pytest.raises(ValueError, match="rod.response_time"):
        slice_viscosity(with_updates(scene, {"rod.response_time": "0.5 s"}))
    with pytest.raises(ValueError, match="exactly one stimulus source"):
        slice_viscosity(Scene(stimulus=(Source(elevation=1.0), Source(elevation=0.5))))
    with pytest.raises(ValueError, match="AROUNDxRINGS"):
        slice_viscosity(scene, mesh="24")
    with pytest.raises(ValueError, match="lag=True needs elastic=True"):
        slice_viscosity(scene, lag=True)
    with pytest.raises(ValueError, match="strictly between 0 and 1"):
        slice_viscosity(scene, elastic=True, stations=(0.5, 1.0))


@pytest.mark.slow
def test_the_slices_viscosity_is_the_3d_rolling_states():
    """validation.section.slice_viscosity on light-angle (slice 24x3; ~3 min): the
    factor it settles on at the rod model's own rolling is the whole 3D rod's viscous
    over uniaxial-viscous moment in its stored rolling state (validation.compare.
    same_state, rms over the rod), within 2% (measured 1.216 against 1.206). The
    elastic couples, which f does not change, stand in the same ratio in the slice as
    in the 3D state, within 3%. The rod model with f alone rolls at 1.958 mm/s: +5.6%
    from the three-level 3D mesh limit (1.855, validation/reference_3d.toml; +4.5%
    from the two-level 1.874 before the fine level), outside the report's 5%, so this
    test no longer holds it to that; the full section fit does (the six-station test
    below)."""
    from pathlib import Path

    from rodmodel.scene import builtin_scene, with_updates
    from validation.compare import same_state
    from validation.section import slice_viscosity

    scene = builtin_scene("light-angle")
    sv = slice_viscosity(scene, "24x3")
    state = Path(__file__).parents[1] / "validation" / "states" / "light-angle-medium.npz"
    d = same_state(with_updates(scene, {"rod_model.section_law": "finite"}), state)
    ratio_3d = d["rms"]["3D viscous"] / d["rms"]["3D viscous uniaxial"]
    assert sv["factor"] == pytest.approx(ratio_3d, rel=2e-2)
    # what f leaves alone, reported beside it: the slice's elastic couple over the rod
    # law's, as the 3D state's over the finite law's in it (rms; measured 1.019 against
    # 1.031)
    elastic_3d = d["rms"]["3D elastic"] / d["rms"]["rod elastic"]
    assert sv["iterations"][-1]["elastic_ratio"] == pytest.approx(elastic_3d, rel=3e-2)


@pytest.mark.slow
def test_the_thick_rod_with_the_3d_sections_couples_rolls_as_the_3d_rod():
    """validation.section.slice_viscosity with ``elastic`` on the 1.32 mm light-angle rod
    (slice 24x3; ~2 min): the rod model with both of the 3D section's bending factors
    (f = 1.239 viscous, g = 1.101 elastic, measured) rolls within the report's 5% of the
    whole 3D rod's mesh limit stored in validation/reference_3d.toml (measured 11.30
    against 11.29 mm/s; with f alone 10.03, -11.1%; the default rod model 11.84,
    +4.9%). On the 0.58 mm rod the same pair is +8.2% (README, Known discrepancies)."""
    from rodmodel.scene import builtin_scene, with_updates
    from validation.reference import load_points, reference_for
    from validation.section import slice_viscosity

    scene = with_updates(builtin_scene("light-angle"), {"rod.diameter": "1.32 mm"})
    sv = slice_viscosity(scene, "24x3", elastic=True)
    assert sv["elastic_factor"] > 1.05  # the thick lit section is stiffer than the law
    ref = reference_for(scene, load_points())
    assert ref is not None and ref.velocity == pytest.approx(11.29e-3, rel=1e-3)
    assert sv["iterations"][-1]["velocity"] == pytest.approx(ref.velocity, rel=5e-2)


@pytest.mark.slow
def test_the_rod_with_the_3d_states_own_section_law_rolls_as_the_3d_rod():
    """The section law the stored 3D rolling state implies (validation.compare.
    section_law_fit: its viscous over uniaxial couple f, and its elastic couple as the
    finite law's scaled by g and turned by a lag, least squares over the rod; measured
    f = 1.206, g = 1.031, turned -2.7 deg, tau_e = 4.9 ms; ~2 min): the rod model with
    it rolls within the report's 5% of the 3D mesh limit (measured 1.914 against
    1.855 mm/s, +3.2%): given the 3D sections' couples, the rest of the rod model
    (contact, friction, inertia, its kinematics) rolls as the 3D rod. The turn is a lag
    (the 3D couple trails the law's as the material spins) and varies along the rod
    (-5.3 deg in the middle, -0.2 deg at s = 0.8), which is why one middle slice does
    not give it (README, Known discrepancies)."""
    from pathlib import Path

    from rodmodel.scene import builtin_scene, with_updates
    from rodmodel.steady import solve_steady
    from validation.compare import same_state
    from validation.reference import load_points, reference_for

    scene = with_updates(builtin_scene("light-angle"), {"rod_model.section_law": "finite"})
    state = Path(__file__).parents[1] / "validation" / "states" / "light-angle-medium.npz"
    fit = same_state(scene, state)["section_law_fit"]
    assert fit["elastic_lag"] > 0  # a lag, not a lead
    st = solve_steady(with_updates(scene, {
        "rod_model.bending_viscosity": fit["bending_viscosity"],
        "rod_model.bending_elasticity": fit["bending_elasticity"],
        "rod_model.elastic_lag": fit["elastic_lag"]}), check_stability=False)
    assert st.status != "not converged"
    ref = reference_for(builtin_scene("light-angle"), load_points())
    assert float(np.linalg.norm(st.velocity)) == pytest.approx(ref.velocity, rel=5e-2)


@pytest.mark.slow
def test_the_thin_rod_with_the_3d_sections_couples_along_half_the_rod_rolls_as_the_3d_rod():
    """validation.section.slice_viscosity with ``elastic``, ``lag`` and six stations
    along half of the mirror-symmetric 0.58 mm light-angle rod (slice 24x3; ~7 min):
    the rod model with the three factors fitted over them (measured f = 1.225, g =
    1.030, tau_e = 6.4 ms) rolls within the report's 5% of the stored 3D mesh limit
    (measured 1.835 against 1.855 mm/s, -1.1%; the middle station alone gives 1.550,
    -16%, and without the lag 2.027, +9.3%)."""
    from rodmodel.scene import builtin_scene
    from validation.reference import load_points, reference_for
    from validation.section import HALF_ROD_STATIONS, slice_viscosity

    scene = builtin_scene("light-angle")
    sv = slice_viscosity(scene, "24x3", elastic=True, lag=True, stations=HALF_ROD_STATIONS)
    assert sv["elastic_lag"] > 0
    ref = reference_for(scene, load_points())
    assert sv["iterations"][-1]["velocity"] == pytest.approx(ref.velocity, rel=5e-2)
