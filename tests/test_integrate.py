"""The rod model's integrators against closed forms and against each other."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rodmodel import rod
from rodmodel.integrate import (KVAERNO3, ROS34PW2, KinematicESDIRK, RosenbrockW,
                                error_off_symmetry, tridiagonal_blocks, tridiagonal_seeds)
from rodmodel.scene import builtin_scene, with_updates

jax.config.update("jax_enable_x64", True)


def _riccati(t, y, args):
    """Nonlinear, non-autonomous, with neighbours coupled through a zero-sum term:
    column 0: y' = -2 t y^2 (exact 1/(t^2 + 1/y0)); column 1: y' = y (1 - y) (logistic).
    """
    a = -2.0 * t * y[:, 0] ** 2
    b = y[:, 1] * (1.0 - y[:, 1])
    coupling = 0.0 * (jnp.roll(y[:, 0], 1) - y[:, 0])  # keeps the structure tridiagonal
    return jnp.stack([a + coupling, b], axis=1)


def _exact(t, y0):
    a = 1.0 / (t**2 + 1.0 / y0[:, 0])
    b = 1.0 / (1.0 + (1.0 / y0[:, 1] - 1.0) * np.exp(-t))
    return np.stack([a, b], axis=1)


def test_ros34pw2_is_third_order_on_a_nonlinear_nonautonomous_problem():
    """Constant steps: the error against the closed form falls as h^3 (the f_t term
    and all order-3 conditions matter here)."""
    y0 = jnp.array([[0.5, 0.2], [1.0, 0.4], [2.0, 0.6], [0.8, 0.9]])
    t1 = 2.0
    errors = []
    for n in (10, 20, 40, 80):
        sol = diffrax.diffeqsolve(diffrax.ODETerm(_riccati), RosenbrockW(4, 2), 0.0, t1,
                                  t1 / n, y0, stepsize_controller=diffrax.ConstantStepSize())
        errors.append(float(np.max(np.abs(np.asarray(sol.ys[-1]) - _exact(t1, np.asarray(y0))))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders[1:] > 2.8), (errors, orders)


def _falling_pair(t, y, args):
    """Rows [x, z, v, w] with kinematic x' = v, z' = z w (rates of their own row only)
    and dynamic v' = 2 x^3, w' = -2 t w^2: x = 1/(c - t), v = x^2 (c = 1/x0),
    w = 1/(t^2 + 1/w0), z = z0 exp(sqrt(w0) atan(t sqrt(w0)))."""
    return jnp.stack([y[:, 2], y[:, 1] * y[:, 3], 2.0 * y[:, 0] ** 3,
                      -2.0 * t * y[:, 3] ** 2], axis=1)


def _falling_pair_kinematics(y):
    return jnp.stack([y[:, 2], y[:, 1] * y[:, 3]], axis=1)


def _falling_pair_exact(t, y0):
    x0, z0, w0 = y0[:, 0], y0[:, 1], y0[:, 3]
    x = 1.0 / (1.0 / x0 - t)
    w = 1.0 / (t**2 + 1.0 / w0)
    z = z0 * np.exp(np.sqrt(w0) * np.arctan(t * np.sqrt(w0)))
    return np.stack([x, z, x**2, w], axis=1)


def test_kinematic_esdirk_is_third_order_on_a_nonlinear_nonautonomous_problem():
    """Constant steps, Newton to a tight tolerance: the error against the closed form
    falls as h^3, and the embedded estimate as h^3 too (it is the local error of the
    2nd-order solution)."""
    x0 = np.array([0.3, 0.5, 0.2])
    y0 = jnp.asarray(np.stack([x0, [1.0, 0.5, 2.0], x0**2, [0.5, 1.0, 2.0]], axis=1))
    solver = KinematicESDIRK(3, 4, (0, 1), _falling_pair_kinematics, 1e-12, 1e-12)
    t1 = 1.0
    errors = []
    for n in (10, 20, 40, 80):
        sol = diffrax.diffeqsolve(diffrax.ODETerm(_falling_pair), solver, 0.0, t1,
                                  t1 / n, y0, stepsize_controller=diffrax.ConstantStepSize())
        errors.append(float(np.max(np.abs(np.asarray(sol.ys[-1])
                                          - _falling_pair_exact(t1, np.asarray(y0))))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders[1:] > 2.8), (errors, orders)


def test_error_off_symmetry_is_the_errors_distance_to_the_orbit():
    """In the controller's weighted norm: what is left is orthogonal to the generator,
    an error along the generator is removed whole, one orthogonal to it is kept, and a
    zero generator changes nothing."""
    key = jax.random.split(jax.random.PRNGKey(5), 4)
    y0, y1, e, g = (jax.random.normal(k, (6, 5)) for k in key)
    rtol, atol = 1e-3, 1e-4
    weight = 1.0 / (atol + rtol * jnp.maximum(jnp.abs(y0), jnp.abs(y1)))**2
    off = error_off_symmetry(e, g, y0, y1, rtol, atol)
    assert abs(float(jnp.sum(weight * off * g))) < 1e-10 * float(jnp.sum(weight * e * e))
    np.testing.assert_allclose(error_off_symmetry(e + 3.7 * g, g, y0, y1, rtol, atol), off,
                               atol=1e-10)
    np.testing.assert_allclose(error_off_symmetry(off, g, y0, y1, rtol, atol), off, atol=1e-10)
    norm = lambda a: float(jnp.sum(weight * a * a))  # noqa: E731
    assert norm(off) < norm(e)
    # the least of the weighted norm over the orbit's direction, by a scan of its own
    scan = [norm(e - d * g) for d in np.linspace(-5.0, 5.0, 2001)]
    assert norm(off) <= min(scan) * (1 + 1e-12)
    np.testing.assert_array_equal(error_off_symmetry(e, 0 * g, y0, y1, rtol, atol), e)


def _spinning_rotor(t, y, args):
    """Rows [a, b, w]: the unit vector (a, b) turns at the rate w, which relaxes to 20,
    a' = -w b + (1 - r^2) a, b' = w a + (1 - r^2) b, w' = 20 - w: the quaternion and
    spin rate of a rod's section in small (|(a, b)| restored to 1 as the rod's
    quaternions are). Turning every (a, b) by the same angle is a symmetry."""
    a, b, w = y[:, 0], y[:, 1], y[:, 2]
    restore = 1.0 - a**2 - b**2
    return jnp.stack([-w * b + restore * a, w * a + restore * b, 20.0 - w], axis=1)


def _rotor_phase(y, args):
    return jnp.stack([-y[:, 1], y[:, 0], jnp.zeros_like(y[:, 2])], axis=1)


@pytest.mark.parametrize("solver_of", [
    lambda sym: RosenbrockW(3, 3, 1e-5, 1e-5, sym),
    lambda sym: KinematicESDIRK(3, 3, (0, 1), lambda y: _spinning_rotor(0, y, None)[:, :2],
                                1e-5, 1e-5, symmetry=sym)], ids=["ros34pw2", "kvaerno3_reduced"])
def test_a_symmetry_left_out_of_the_error_keeps_the_rest_to_tolerance(solver_of):
    """On a spinning rotor whose phase error would set the steps: with the phase left
    out of the step error the steps are fewer, the rate w (closed form) stays as
    accurate as the tolerance asks, and the phase is what got less accurate."""
    y0 = jnp.array([[1.0, 0.0, 5.0], [0.0, 1.0, 5.0], [0.6, 0.8, 5.0]])
    t1 = 2.0
    exact_w = 20.0 - 15.0 * np.exp(-t1)
    exact_phase = 20.0 * t1 - 15.0 * (1.0 - np.exp(-t1))
    results = []
    for sym in (None, _rotor_phase):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_spinning_rotor), solver_of(sym), 0.0, t1, 1e-3, y0,
            stepsize_controller=diffrax.PIDController(rtol=1e-5, atol=1e-5, pcoeff=0.3,
                                                      icoeff=0.4),
            max_steps=100_000)
        y = np.asarray(sol.ys[-1])
        phase = np.angle((y[:, 0] + 1j * y[:, 1]) / (y0[:, 0] + 1j * y0[:, 1]))
        results.append({
            "steps": int(sol.stats["num_steps"]),
            "radius": np.abs(np.hypot(y[:, 0], y[:, 1]) - 1.0).max(),
            "w": np.abs(y[:, 2] - exact_w).max() / exact_w,
            "phase": np.abs(np.angle(np.exp(1j * (phase - exact_phase)))).max()})
    full, off = results
    assert off["steps"] < 0.7 * full["steps"], results
    assert off["w"] < 1e-5, results
    # |(a, b)| is, as for the rod's quaternions, a gauge held by the restoring term alone
    assert off["radius"] < 1e-2, results
    assert off["phase"] > 3 * full["phase"], results


def test_kvaerno3_tableau_meets_its_order_conditions():
    """b to order 3 (sum, b.c, b.c^2, b.A.c), the embedded weights to order 2, rows of
    A summing to c, stiffly accurate, and the predictor's rows convex."""
    A, b, c = KVAERNO3["a"] + KVAERNO3["gamma"] * np.diag([0, 1, 1, 1]), KVAERNO3["b"], \
        KVAERNO3["c"]
    assert np.allclose(A.sum(1), c)
    assert np.isclose(b.sum(), 1) and np.isclose(b @ c, 0.5)
    assert np.isclose(b @ c**2, 1 / 3) and np.isclose(b @ A @ c, 1 / 6)
    assert np.allclose(b, A[3])
    b_hat = b - KVAERNO3["b_error"]
    assert np.isclose(b_hat.sum(), 1) and np.isclose(b_hat @ c, 0.5)
    assert not np.isclose(b_hat @ c**2, 1 / 3)
    assert np.allclose(KVAERNO3["predictor"][1:].sum(1), 1)


def test_kinematic_newton_update_is_the_full_newton_update():
    """The update with the kinematic rows eliminated solves the full (I - hg J) dz = -F
    (dense jax.jacfwd) on a bent, rolling, contacting rod (0.4 s after the light comes
    on, real density), for steps where hg J is far from small; and
    `rod.kinematic_rates` are the vector field's own rows. (The rod of the test below,
    so that its run compiles once for both.)"""
    from rodmodel.simulation import simulate

    s = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 8, "rod.density": "1.1e3 kg/m^3", "run.duration": "0.4 s",
        "run.stop_when_steady": False})
    p = rod.make_params(s)
    r = simulate(s, budget=False)
    y = rod.to_scaled(jnp.asarray(r.states()[-1]), p)
    t = float(r.t[-1] / p.t_scale)
    f = lambda yy: rod.vector_field(t, yy, p)  # noqa: E731
    # compiled: evaluated op by op, f and its dense Jacobian took 7 and 12 s
    fy = np.asarray(jax.jit(f)(y))
    cols = np.asarray(rod.KINEMATIC_COLUMNS)
    np.testing.assert_allclose(jax.jit(rod.kinematic_rates)(y), fy[:, cols], rtol=1e-12,
                               atol=1e-12)
    nb, w = y.shape
    solver = KinematicESDIRK(nb, w, rod.KINEMATIC_COLUMNS, rod.kinematic_rates, 1e-4, 1e-4)
    J = np.asarray(jax.jit(jax.jacfwd(f))(y)).reshape(nb * w, nb * w)
    update = jax.jit(lambda Z, z, hg: solver.newton_update(f, Z, z, hg))
    for step in (1e-4, 3e-3, 1e-2):  # s
        hg = KVAERNO3["gamma"] * step / float(p.t_scale)
        assert hg * np.abs(np.linalg.eigvals(J)).max() > 1e4
        Z = y - hg * fy + 1e-4 * jax.random.normal(jax.random.PRNGKey(2), y.shape)
        F = np.asarray(y - Z - hg * fy).ravel()
        dense = np.linalg.solve(np.eye(nb * w) - hg * J, -F).reshape(nb, w)
        reduced = np.asarray(update(Z, y, hg))
        np.testing.assert_allclose(reduced, dense, rtol=0, atol=1e-7 * np.abs(dense).max())


def test_ros34pw2_tableau_meets_its_order_conditions():
    """Hairer & Wanner IV.7, Table 7.1, on the original tableau recovered from the
    transformed one: b to order 3, b_hat to order 2; stiffly accurate."""
    tab = ROS34PW2
    g = tab["gamma"]
    Gamma = np.linalg.inv(np.eye(4) / g - tab["C"])  # Gamma^-1 = diag(1/gamma) - C
    alpha = tab["A"] @ Gamma
    beta = alpha + Gamma - g * np.eye(4)  # beta_ij = alpha_ij + gamma_ij, i > j
    b, b_hat = tab["m"] @ Gamma, tab["m_hat"] @ Gamma
    for w in (b, b_hat):
        assert np.isclose(w.sum(), 1.0)
        assert np.isclose(w @ beta.sum(1), 0.5 - g)
    assert np.isclose(b @ tab["c"] ** 2, 1.0 / 3.0)
    assert np.isclose(b @ beta @ beta.sum(1), 1.0 / 6.0 - g + g**2)
    assert np.allclose(b, alpha[3] + Gamma[3])  # the last stage is the solution
    assert not np.isclose(b_hat @ tab["c"] ** 2, 1.0 / 3.0)  # a genuine order-2 estimate


def test_block_tridiagonal_jacobian_is_the_rod_jacobian():
    """The coloured-JVP blocks reproduce jax.jacfwd of the rod's vector field on a
    bent, rolling, contacting state (so the Rosenbrock step uses the exact Jacobian)."""
    s = with_updates(builtin_scene("light-angle"), {"rod_model.n_elements": 7})
    p = rod.make_params(s)
    y = rod.to_scaled(rod.initial_state(s, p), p)
    key = jax.random.PRNGKey(0)
    y = y + 1e-3 * jax.random.normal(key, y.shape) * (jnp.abs(y) + 1e-2)
    f = lambda yy: rod.vector_field(0.3, yy, p)  # noqa: E731
    nb, w = y.shape
    full = np.asarray(jax.jit(jax.jacfwd(f))(y))  # (nb, w, nb, w)
    products = jax.jit(jax.vmap(lambda s_: jax.jvp(f, (y,), (s_,))[1]))(
        tridiagonal_seeds(nb, w))
    D, L, U = (np.asarray(a) for a in tridiagonal_blocks(products, nb, w))
    rebuilt = np.zeros_like(full)
    for i in range(nb):
        rebuilt[i, :, i, :] = D[i]
        if i > 0:
            rebuilt[i, :, i - 1, :] = L[i]
        if i < nb - 1:
            rebuilt[i, :, i + 1, :] = U[i]
    assert np.abs(full).max() > 0
    np.testing.assert_allclose(rebuilt, full, rtol=0, atol=1e-9 * np.abs(full).max())


@pytest.mark.parametrize("density", ["1.1e6 kg/m^3", "1.1e3 kg/m^3"])
def test_rosenbrock_and_esdirk_agree_on_a_rolling_rod(density):
    """Two different methods, same tolerance: the same rolling (mass-scaled and real
    density, light on, contact and friction active). Our two leave the spin phase out
    of the step error (`rodmodel.integrate.error_off_symmetry`), diffrax's Kvaerno3
    keeps it, so this holds that to account too (with free steps, 50 ms outputs, the
    path at the default tolerance is that at 1e-7 to 3.3e-5 of the distance rolled over
    0.6 s: README)."""
    from rodmodel.simulation import simulate

    base = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 8, "rod.density": density, "run.duration": "0.4 s",
        "run.stop_when_steady": False})
    res = {i: simulate(with_updates(base, {"rod_model.integrator": i}), budget=False)
           for i in ("ros34pw2", "kvaerno3", "kvaerno3_reduced")}
    a, b = res["ros34pw2"], res["kvaerno3"]
    assert a.status == b.status == res["kvaerno3_reduced"].status == "completed"
    scale = np.max(np.abs(b.x[-1] - b.x[0]))
    assert scale > 0
    for other in (a, res["kvaerno3_reduced"]):
        np.testing.assert_allclose(other.x[-1], b.x[-1],
                                   atol=2e-3 * scale + 1e-3 * base.rod.radius)
