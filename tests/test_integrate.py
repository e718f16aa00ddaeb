"""The rod model's integrators against closed forms and against each other."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rodmodel import rod
from rodmodel.integrate import (ROS34PW2, RosenbrockW, tridiagonal_blocks,
                                tridiagonal_seeds)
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
    density, light on, contact and friction active)."""
    from rodmodel.simulation import simulate

    base = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 8, "rod.density": density, "run.duration": "0.4 s",
        "run.stop_when_steady": False})
    res = {i: simulate(with_updates(base, {"rod_model.integrator": i}), progress=False)
           for i in ("ros34pw2", "kvaerno3")}
    a, b = res["ros34pw2"], res["kvaerno3"]
    assert a.status == b.status == "completed"
    scale = np.max(np.abs(b.x[-1] - b.x[0]))
    assert scale > 0
    np.testing.assert_allclose(a.x[-1], b.x[-1], atol=2e-3 * scale + 1e-3 * base.rod.radius)
