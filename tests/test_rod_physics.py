"""Rod model physics against closed forms and conservation laws."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rodmodel import rod
from rodmodel import rotations as rot
from rodmodel.scene import (Damping, Ground, Rod, RodModelSettings, Run, Scene, Source,
                            builtin_scene, scene_from_dict, scene_to_dict, with_updates)
from rodmodel.simulation import budget_at, simulate
from rodmodel.stimulus import section_factors


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_free_rod_takes_the_cross_section_eigen_curvature():
    """No gravity, no ground, small amplitude: the rod relaxes (Kelvin–Voigt) to the
    uniform curvature c(d/R) |eps| / R of the disk integral, toward the light."""
    amp = -0.002
    scene = Scene(
        rod=Rod(density=1.1e3), damping=Damping(0.02), ground=Ground(enabled=False, gravity=0.0),
        stimulus=(Source(kind="light", amplitude=amp, elevation=0.0),),
        run=Run(duration=0.3, output_interval=0.05, stop_when_steady=False),
        rod_model=RodModelSettings(n_elements=16, rtol=1e-6, atol=1e-8))
    res = simulate(scene, budget=False)
    R = scene.rod.radius
    expected = section_factors(1.0)[1][0] * abs(amp) / R
    q = jnp.asarray(res.q[-1])
    kappa = np.asarray(rot.log(rot.multiply(rot.conjugate(q[:-1]), q[1:]))) / (scene.rod.length / 16)
    k_mag = np.linalg.norm(kappa, axis=1)
    assert np.mean(k_mag) == pytest.approx(expected, rel=0.01)
    assert np.std(k_mag) / np.mean(k_mag) < 0.01
    # concave toward the light (+y): the ends move to +y relative to the middle
    x = res.x[-1]
    assert x[[0, -1], 1].mean() > x[len(x) // 2, 1]


def _incline_scene(mu, incline_deg=10.0):
    return Scene(
        rod=Rod(length=20e-3, diameter=2e-3, youngs_modulus=1e9, density=1e3),
        damping=Damping(0.0),
        ground=Ground(incline=math.radians(incline_deg), friction=mu),
        run=Run(duration=0.12, output_interval=0.01, stop_when_steady=False),
        # rtol 1e-5: the undamped 1 GPa rod rings after the contact settles; at 1e-6 the
        # two incline tests took 92 s and 298 s, at 1e-5 12 s and 2 s (same bounds pass)
        rod_model=RodModelSettings(n_elements=8, rtol=1e-5, atol=1e-7, slip_speed=0.005))


def _downhill_acceleration(res, scene):
    a = scene.ground.incline
    uphill = np.array([0.0, math.cos(a), math.sin(a)])
    s = res.x.mean(axis=1) @ uphill
    sel = res.t >= 0.03  # after the contact has settled
    return -2.0 * np.polyfit(res.t[sel], s[sel], 2)[0]


def test_rolls_without_slip_down_an_incline():
    scene = _incline_scene(mu=0.5)  # mu >= tan(10 deg)/3 = 0.059
    res = simulate(scene, budget=False)
    a = _downhill_acceleration(res, scene)
    assert a == pytest.approx(2.0 / 3.0 * 9.81 * math.sin(scene.ground.incline), rel=0.02)
    # and it rolls: spin rate matches v / R at the end
    v = np.linalg.norm(np.diff(res.x.mean(axis=1)[-2:], axis=0)) / np.diff(res.t[-2:])[0]
    assert abs(res.spin[-1]) * scene.rod.radius == pytest.approx(v, rel=0.05)
    # over the summary's window too: R per radian of spin; the straight rod stands on its
    # whole length under its uniform weight, its feet L/4 from the middle, square to the
    # rolling direction
    m = res.measures
    assert m["rolling_per_turn"] == pytest.approx(scene.rod.radius, rel=0.02)
    assert m["feet_distance"] == pytest.approx(scene.rod.length / 4, rel=0.02)
    assert m["feet_turn"] < math.radians(0.5)
    assert m["feet_rolling_per_turn"] == pytest.approx(scene.rod.radius, rel=1e-4)


def test_slides_when_friction_is_far_too_small():
    scene = _incline_scene(mu=0.01)
    res = simulate(scene, budget=False)
    a = _downhill_acceleration(res, scene)
    al = scene.ground.incline
    assert a == pytest.approx(9.81 * (math.sin(al) - 0.01 * math.cos(al)), rel=0.02)


def test_a_blow_up_stops_the_run_and_keeps_the_good_part(monkeypatch):
    """A vector field that turns non-finite at 0.105 s (standing in for a numerical
    blow-up): the run stops there with a clear error instead of writing a result, the
    trajectory before it is kept and finite, and it stops within a few hundred steps
    (the smallest-step floor) instead of shrinking the step 100,000 times."""
    from rodmodel.simulation import SimulationError

    field = rod.vector_field

    def breaks(t_s, y_s, p):
        return jnp.where(t_s * p.t_scale > 0.105, jnp.nan, field(t_s, y_s, p))

    monkeypatch.setattr(rod, "vector_field", breaks)
    scene = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 4, "run.duration": "0.3 s", "run.stop_when_steady": False})
    with pytest.raises(SimulationError, match="stopped at t = 0.1") as info:
        simulate(scene)
    res = info.value.result
    assert res.status == "failed" and "NaN" in res.message
    assert 0.09 <= res.t[-1] <= 0.105
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.q))
    assert res.steps < 2000


def test_a_push_on_the_output_times_is_the_push_just_off_them():
    """A push that starts and ends on output times (0.17-0.18 s, 0.01 s outputs: the
    floating-point sums put such a jump an ulp from the output or the chunk start as
    the integrator computes them, which made steps of ~1e-16 and a NaN state until
    2026-12-14) runs as the same push 1e-7 s later does: the same path to 1e-3 of the
    distance rolled (measured 6e-5, the step sequences' own error at atol 1e-4; a push
    moved by one output, 0.01 s, would be 1.7e-2 off)."""
    from rodmodel.measures import mass_centre

    base = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 4, "run.duration": "0.2 s", "run.stop_when_steady": False})
    runs = []
    for start, dv in ((0.17, 5e-3), (0.17 + 1e-7, 5e-3), (0.17 + 1e-7, 0.0)):
        sd = scene_to_dict(base, units=False)
        sd["push"] = [{"start": start, "duration": 0.01, "delta_v": [0.0, dv, 0.0]}]
        runs.append(simulate(scene_from_dict(sd), budget=False))
    on, off, _ = runs
    assert on.status == off.status == "completed"
    cm_on, cm_off, cm_0 = (mass_centre(r.x) for r in runs)
    travel = np.abs(cm_off[-1, 1] - cm_off[0, 1])
    assert np.abs(cm_on - cm_off).max() < 1e-3 * travel
    # and the push is there: the pushed path leaves the unpushed one (a zero push, the
    # same compiled structure) by far more than the two pushed paths differ
    # (measured: 1.8e-5 m across against 1.9e-7)
    assert np.abs(cm_on - cm_0)[:, 1].max() > 10 * np.abs(cm_on - cm_off).max()


def test_frictionless_rod_keeps_its_mass_centre_while_it_bends():
    """No horizontal force on a frictionless flat ground: horizontal momentum stays zero,
    so the mass centre (what the summary's velocities measure) does not move while the
    light bends the rod (measured: 1.8e-16 m/s). With friction the same rod rolls at
    more than 1 mm/s mean over its first 0.2 s (the control this test ran until
    2026-12-13; not rerun here: a frictionless scene compiles without the friction
    terms, so it cost a second 20 s compile; rolling is test_catalogue's)."""
    slip = simulate(with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 8, "run.duration": "0.2 s", "run.stop_when_steady": False,
        "ground.friction": 0.0}), budget=False)
    assert np.max(np.abs(slip.x[-1] - slip.x[0])) > slip.scene.rod.radius  # it does bend
    assert slip.measures["mean_velocity"] < 1e-9  # m/s: 1e-6 of 1 mm/s


def test_energy_is_conserved_without_damping_friction_or_stimulus():
    """A pulse of eigenstrain sets a free rod vibrating; once it is off, kinetic + elastic
    energy stays constant over many periods (the integrator's dissipation is small)."""
    scene = Scene(
        rod=Rod(density=1e6), damping=Damping(0.0), ground=Ground(enabled=False, gravity=0.0),
        stimulus=(Source(kind="light", amplitude=-0.01, elevation=0.0,
                         schedule=((0.0, 0.0), (0.02, 1.0), (0.04, 0.0))),),
        run=Run(duration=1.0, output_interval=0.01, stop_when_steady=False),
        # rtol 1e-5: the undamped axial vibration forces small steps (32k steps, 83 s;
        # 1e-6 took ~400 s); the energy still holds to 0.08%
        rod_model=RodModelSettings(n_elements=8, rtol=1e-5, atol=1e-7))
    res = simulate(scene)
    E = sum(res.energy().values())
    after = res.budget_t > 0.05
    period = 2 * math.pi / (22.37 / scene.rod.length**2 * math.sqrt(
        scene.rod.youngs_modulus * scene.rod.second_moment / (scene.rod.density * scene.rod.area)))
    assert (res.t[-1] - 0.05) / period > 8  # many oscillation periods
    assert E[after].max() > 0
    assert np.ptp(E[after]) / E[after].mean() < 0.02


# the finite section law's case is `slow` (~45 s, nearly all of it compiling a third
# structure; the default suite is held under 15 minutes): `pytest -m slow` runs it
@pytest.mark.parametrize("response_time, law, bending_viscosity, bending_elasticity, lag", [
    (0.0, "linear", 1.0, 1.0, 0.0), (0.0, "linear", 1.3, 1.15, 0.0),
    (0.0, "linear", 1.0, 1.0, 0.02), (0.05, "linear", 1.0, 1.0, 0.0),
    pytest.param(0.0, "finite", 1.0, 1.0, 0.0, marks=pytest.mark.slow)])
def test_power_budget_closes(response_time, law, bending_viscosity, bending_elasticity, lag):
    """Rolling under light with damping, friction and (optionally) a response lag: the
    change of kinetic + elastic + gravitational energy equals the time integral of the
    stimulus power minus viscous dissipation plus the ground's power (rod.budget,
    computed independently of the integrator at the end of each step). With the finite
    section law the stiffness moves with the field, and the stimulus power includes
    the elastic energy that change puts in. With bending viscosity and elasticity
    factors the dynamics, the dissipation and the elastic energy carry them (the same
    structure as factor 1: no compile of its own); with an elastic lag the turned
    couple's power is drive beside the field's."""
    scene = Scene(
        rod=Rod(density=1.1e6, response_time=response_time), damping=Damping(0.08),
        stimulus=(Source(kind="light", elevation=math.radians(60)),),
        run=Run(duration=0.3, output_interval=0.002, stop_when_steady=False),
        rod_model=RodModelSettings(n_elements=8, rtol=1e-5, atol=1e-7, section_law=law,
                                   bending_viscosity=bending_viscosity,
                                   bending_elasticity=bending_elasticity,
                                   elastic_lag=lag))
    res = simulate(scene)
    P = res.power()
    E = sum(res.energy().values())
    # at the end of every step (RodResult.budget_t), from the light switching on: the
    # trapezoidal rule over the steps follows its fast viscous transient too (over the
    # 2 ms records it missed 4% of the drive there: 1e-4 from 0.05 s on)
    t = res.budget_t
    net = P["stimulus"] - P["viscous"] + P["contact"] + P["push"]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (net[1:] + net[:-1]) * np.diff(t))])
    drive = np.trapezoid(P["stimulus"], t)
    assert drive > 0 and np.all(P["viscous"] >= 0)
    assert np.abs(P["contact"]).max() > 0  # friction and contact take part
    assert np.abs((E - E[0]) - work).max() < 1e-3 * drive
    # the budget's samples are the start and the accepted steps' ends (the run's last
    # chunk may step past its duration); where a step ends on a record (each chunk's
    # end) the budget is the record's own
    assert 2 * len(res.t) < len(t) <= res.steps - res.rejected_steps + 1
    assert t[0] == res.t[0] and np.all(np.diff(t) > 0)
    i, j = np.nonzero(np.abs(res.t[:, None] - t[None, :]) < 1e-12)
    assert len(i) >= 10
    own = budget_at(scene, res.t[i], res.states()[i])
    scale = {**dict.fromkeys(rod.POWER_KEYS, np.abs(P["stimulus"]).max()),
             **dict.fromkeys(rod.ENERGY_KEYS, np.abs(E).max())}
    for k, size in scale.items():
        np.testing.assert_allclose(res.budget[k][j], own[k], rtol=1e-9, atol=1e-9 * size)


def _resultants_at(**factors):
    """The section resultants, viscous power and l0 dkappa (N-1, 3) at one moving state
    of an 8-element lit rod with rod_model factors ``factors``."""
    scene = Scene(rod=Rod(density=1e6), stimulus=(Source(elevation=1.0),),
                  rod_model=RodModelSettings(n_elements=8, **factors))
    p = rod.make_params(scene)
    y = rod.to_si(rod.initial_state(scene, p), p)
    key = jax.random.PRNGKey(1)
    y = y.at[:, 0:6].add(1e-5 * jax.random.normal(key, (9, 6)))
    y = y.at[:8, 10:13].add(jax.random.normal(key, (8, 3)))
    res = rod.section_resultants(0.1, rod.to_scaled(y, p), p)
    _, _, (dsig, dkap) = rod.strain_rates(y, p)
    return res, rod.viscous_power(dsig, dkap, None, p), np.asarray(dkap) * float(p.l0)


def test_bending_viscosity_scales_the_viscous_bending_couple_only():
    """rod_model.bending_viscosity f: at one moving state the viscous bending couple and
    its dissipation are f times factor 1's; the twist part, the viscous forces and the
    elastic resultants are unchanged."""
    (r1, (ps1, pb1), dk), (r2, (ps2, pb2), _) = (_resultants_at(bending_viscosity=1.0),
                                                 _resultants_at(bending_viscosity=1.3))
    np.testing.assert_allclose(r2["m_viscous"][:, :2], 1.3 * r1["m_viscous"][:, :2], rtol=1e-12)
    assert np.abs(r1["m_viscous"][:, :2]).max() > 0
    for k in ("n_viscous", "n_elastic", "m_elastic"):
        np.testing.assert_allclose(r2[k], r1[k], rtol=1e-12)
    np.testing.assert_allclose(r2["m_viscous"][:, 2], r1["m_viscous"][:, 2], rtol=1e-12)
    np.testing.assert_allclose(ps2, ps1, rtol=1e-12)
    # the dissipation: the bending part of each node's grows by 0.3x, its twist part not
    bend = np.sum(np.asarray(r1["m_viscous"])[:, :2] * dk[:, :2], axis=-1)
    np.testing.assert_allclose(pb2 - pb1, 0.3 * bend, rtol=1e-9, atol=1e-12 * np.abs(pb1).max())
    assert bend.sum() > 0


def test_bending_elasticity_scales_the_elastic_bending_couple_only():
    """rod_model.bending_elasticity g: at one moving state the elastic bending couple is
    g times factor 1's; its twist part, the elastic forces, every viscous resultant and
    the dissipation are unchanged (the dynamics and the energy carry g too:
    test_power_budget_closes)."""
    (r1, p1, _), (r2, p2, _) = (_resultants_at(bending_elasticity=1.0),
                                _resultants_at(bending_elasticity=1.2))
    np.testing.assert_allclose(r2["m_elastic"][:, :2], 1.2 * r1["m_elastic"][:, :2], rtol=1e-12)
    assert np.abs(r1["m_elastic"][:, :2]).max() > 0
    np.testing.assert_allclose(r2["m_elastic"][:, 2], r1["m_elastic"][:, 2], rtol=1e-12)
    for k in ("n_viscous", "n_elastic", "m_viscous"):
        np.testing.assert_allclose(r2[k], r1[k], rtol=1e-12)
    for a, b in zip(p1, p2):
        np.testing.assert_allclose(b, a, rtol=1e-12)


def test_elastic_lag_turns_the_elastic_bending_couple_by_atan_omega_tau():
    """rod_model.elastic_lag tau_e: at one moving state each node's elastic bending
    couple is factor 0's turned about the axis by atan(omega tau_e), omega the mean of
    its elements' spins (a rotation: the magnitude kept); the twist part and every
    viscous resultant unchanged."""
    (r0, _, _), (r1, _, _) = _resultants_at(), _resultants_at(elastic_lag=0.03)
    w = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (8, 3)))  # _resultants_at's spins
    phi = np.arctan(0.5 * (w[:-1, 2] + w[1:, 2]) * 0.03)
    assert np.abs(phi).max() > 0.01
    a, b = np.asarray(r0["m_elastic"]), np.asarray(r1["m_elastic"])
    np.testing.assert_allclose(b[:, 0], np.cos(phi) * a[:, 0] - np.sin(phi) * a[:, 1],
                               rtol=1e-10, atol=1e-14 * np.abs(a).max())
    np.testing.assert_allclose(b[:, 1], np.sin(phi) * a[:, 0] + np.cos(phi) * a[:, 1],
                               rtol=1e-10, atol=1e-14 * np.abs(a).max())
    np.testing.assert_allclose(b[:, 2], a[:, 2], rtol=1e-12)
    for k in ("n_viscous", "n_elastic", "m_viscous"):
        np.testing.assert_allclose(r1[k], r0[k], rtol=1e-12)


def test_vector_field_is_objective():
    """Rotating the whole scene (state, gravity, ground normal, light) rotates the rates."""
    scene = Scene(rod=Rod(density=1e6), stimulus=(Source(elevation=1.0),),
                  rod_model=RodModelSettings(n_elements=8))
    p = rod.make_params(scene)
    y = rod.to_si(rod.initial_state(scene, p), p)
    key = jax.random.PRNGKey(0)
    y = y.at[:, 0:6].add(1e-5 * jax.random.normal(key, (9, 6)))
    y = y.at[:8, 10:13].add(jax.random.normal(key, (8, 3)))
    Rm = _rotation([0.3, -0.5, 0.8], 2.1)
    qR = jnp.asarray(rot.from_matrix(Rm))
    yr = y.at[:, 0:3].set(y[:, 0:3] @ Rm.T).at[:, 3:6].set(y[:, 3:6] @ Rm.T)
    yr = yr.at[:8, 6:10].set(rot.multiply(jnp.broadcast_to(qR, (8, 4)), y[:8, 6:10]))
    # and a translation within the (rotated) ground plane, which passes through the origin
    shift = np.cross(Rm @ np.asarray(p.normal), [1.0, 2.0, 3.0]) * 1e-3
    yr = yr.at[:, 0:3].add(shift)
    pr = type(p)(**{**{k: getattr(p, k) for k in p.__dataclass_fields__},
                    "gravity": p.gravity @ Rm.T, "normal": p.normal @ Rm.T,
                    "src_direction": p.src_direction @ Rm.T})
    vf = jax.jit(rod.vector_field)  # compiled once for both (op by op it took seconds)
    f = rod.to_si(vf(0.3, rod.to_scaled(y, p), p), p)
    fr = rod.to_si(vf(0.3, rod.to_scaled(yr, pr), pr), pr)
    np.testing.assert_allclose(fr[:, 0:3], f[:, 0:3] @ Rm.T, atol=1e-9)
    np.testing.assert_allclose(fr[:, 3:6], f[:, 3:6] @ Rm.T, rtol=1e-7, atol=1e-9 * np.abs(f[:, 3:6]).max())
    np.testing.assert_allclose(fr[:8, 10:13], f[:8, 10:13], rtol=1e-7, atol=1e-9 * np.abs(f[:8, 10:13]).max())


def _turn_sections(y, delta, p):
    """The SI state y with every section turned by delta (scalar, or one angle per
    element) about its own axis: q -> q (x) (cos delta/2, 0, 0, sin delta/2), and the
    body-frame vectors (w, the lagged eigen-curvature) by Rz(-delta)."""
    N = p.n
    delta = jnp.broadcast_to(jnp.asarray(delta, dtype=float), (N,))
    r = jnp.stack([jnp.cos(delta / 2), 0 * delta, 0 * delta, jnp.sin(delta / 2)], -1)
    c, s = jnp.cos(delta), jnp.sin(delta)

    def body(a):  # Rz(-delta) a on the first two components
        return a.at[:, 0].set(c * a[:, 0] + s * a[:, 1]).at[:, 1].set(-s * a[:, 0] + c * a[:, 1])

    y = y.at[:N, rod.Q].set(rot.multiply(y[:N, rod.Q], r)).at[:N, rod.W].set(body(y[:N, rod.W]))
    if p.has_lag:
        y = y.at[:N, rod.LAG].set(body(y[:N, rod.LAG]))
    return y


@pytest.mark.parametrize("name, updates", [
    ("light-angle", {}),
    ("light-angle", {"rod_model.section_law": "finite", "rod_model.elastic_lag": "5 ms",
                     "rod_model.bending_viscosity": 1.2}),
    ("heat-push", {"rod.response_time": "0.02 s", "rod.density": "1.1e3 kg/m^3"}),
])
def test_spin_phase_is_a_symmetry_of_the_rod_equations(name, updates):
    """Every section turned by the same angle about its own axis (with its body-frame
    vectors) leaves every lab-frame rate unchanged and turns the body-frame ones with
    it: the symmetry whose error the integrators leave out of the step error
    (`rod.spin_generator`), on a bent, spinning, contacting, lit state. Turning the
    sections by different angles (a twist) does change the axial couples, so the check
    has teeth; and `rod.spin_generator` is the symmetry's own tangent, Df(y) g(y) = g(f(y))."""
    scene = with_updates(builtin_scene(name), {"rod_model.n_elements": 8, **updates})
    p = rod.make_params(scene)
    y0 = rod.to_si(rod.initial_state(scene, p), p)
    key1, key2 = jax.random.split(jax.random.PRNGKey(3))
    R = scene.rod.radius
    # bent out of line and into the ground by up to a few microns, spinning
    y = y0.at[:, 0:3].add(3e-6 * jax.random.normal(key1, (9, 3)))
    y = y.at[:, 2].add(-2e-3 * R * jnp.cos(jnp.linspace(0, 3, 9)))
    y = y.at[:8, rod.W].add(jax.random.normal(key2, (8, 3)) * jnp.array([2.0, 2.0, 20.0]))
    if p.has_lag:
        y = y.at[:8, rod.LAG].add(jnp.array([30.0, -50.0, -0.05]))
    t = 0.3 / float(p.t_scale)  # the light on
    vf = jax.jit(lambda yy: rod.to_si(rod.vector_field(t, rod.to_scaled(yy, p), p), p))
    f = vf(y)
    assert np.abs(np.asarray(f[:, rod.V])).max() > 0
    for delta in (0.7, -2.9):
        turned = vf(_turn_sections(y, delta, p))
        # the rates of the turned state are the turned rates (lab parts: unchanged)
        expect = _turn_sections(f, delta, p)
        for cols in (rod.X, rod.V, rod.Q, rod.W) + ((rod.LAG,) if p.has_lag else ()):
            scale = np.abs(np.asarray(f[:, cols])).max()
            np.testing.assert_allclose(turned[:, cols], expect[:, cols], rtol=0,
                                       atol=1e-9 * scale)
    # a twist: the axial couples (the third body component, which a turn about the
    # axis leaves alone) change
    twisted = vf(_turn_sections(y, jnp.array([0.0, 0.3, -0.2, 0.5, 0.1, -0.4, 0.2, 0.6]), p))
    spin_rate = lambda rates: np.asarray(rates[:8, rod.W][:, 2])  # noqa: E731
    assert np.abs(spin_rate(twisted) - spin_rate(f)).max() > 0.1 * np.abs(spin_rate(f)).max()
    # the generator is the tangent of the turn, and it commutes with the flow
    ys = rod.to_scaled(y, p)
    eps = 1e-6
    g_fd = rod.to_scaled(_turn_sections(y, eps, p) - _turn_sections(y, -eps, p), p) / (2 * eps)
    g = rod.spin_generator(ys, p)
    np.testing.assert_allclose(g, g_fd, rtol=0, atol=1e-8 * np.abs(np.asarray(g)).max())
    f_s = lambda yy: rod.vector_field(t, yy, p)  # noqa: E731
    lhs = jax.jit(lambda yy: jax.jvp(f_s, (yy,), (rod.spin_generator(yy, p),))[1])(ys)
    rhs = rod.spin_generator(jax.jit(f_s)(ys), p)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * np.abs(np.asarray(lhs)).max())


def test_written_out_strain_derivative_is_the_strain_maps_own():
    """`strain_tangent` and `strain_cotangent` (the internal loads' derivative of the
    strains, written out) against JAX's JVP and VJP of `strains`, the strains as a
    function of the frames' body rotations (their variational form), on a rod bent and twisted far from straight (relative rotations up to
    2.9 rad, one exactly zero and one of 1e-5 rad, where the inverse right Jacobian
    takes its series); and their own derivatives, which the implicit integrators'
    Jacobians are made of."""
    scene = Scene(rod=Rod(density=1e6), rod_model=RodModelSettings(n_elements=7))
    p = rod.make_params(scene)
    key = jax.random.split(jax.random.PRNGKey(3), 6)
    x = jax.random.normal(key[0], (8, 3)) * float(p.l0)
    axes = jax.random.normal(key[1], (7, 3))
    angles = jnp.array([1.2, 0.0, 2.9, 1e-5, -0.7, 2.0])  # turn of q_j+1 from q_j
    q = [jnp.array([1.0, 0.0, 0.0, 0.0])]
    for j in range(6):
        a = axes[j] / jnp.linalg.norm(axes[j])
        q.append(rot.multiply(q[-1], jnp.concatenate(
            [jnp.cos(angles[j] / 2)[None], jnp.sin(angles[j] / 2) * a])))
    q = jnp.stack(q)
    dx = jax.random.normal(key[2], x.shape)
    dphi = jax.random.normal(key[3], (7, 3))
    n = jax.random.normal(key[4], (7, 3))
    m = jax.random.normal(key[5], (6, 3))

    by_ad = lambda xx, ph: rod.strains(xx, q, ph, p)  # noqa: E731
    g = rod.strain_map(x, q, p)
    _, tangent = jax.jvp(by_ad, (x, jnp.zeros((7, 3))), (dx, dphi))
    for got, want in zip(rod.strain_tangent(g, dx, dphi, p), tangent):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * float(jnp.abs(want).max()))
    _, vjp = jax.vjp(by_ad, x, jnp.zeros((7, 3)))
    for got, want in zip(rod.strain_cotangent(g, n, m, p), vjp((n, m))):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * float(jnp.abs(want).max()))

    # second derivatives: the cotangent's JVP along the configuration, both ways
    def written(xx, qq):
        return rod.strain_cotangent(rod.strain_map(xx, qq, p), n, m, p)

    def derived(xx, qq):
        return jax.vjp(lambda a, b: rod.strains(a, qq, b, p), xx, jnp.zeros((7, 3)))[1]((n, m))

    dq = 0.5 * rot.multiply(q, jnp.concatenate([jnp.zeros((7, 1)), dphi], axis=-1))
    _, d_written = jax.jvp(written, (x, q), (dx, dq))
    _, d_derived = jax.jvp(derived, (x, q), (dx, dq))
    for got, want in zip(d_written, d_derived):
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10 * float(jnp.abs(want).max()))
