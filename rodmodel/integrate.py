"""Time integration of the rod: implicit diffrax solvers with a block-tridiagonal
linear algebra.

Why implicit: Kelvin–Voigt damping makes the rod's equations diffusive (axial
D = beta E / rho), and the stretch/shear and contact-penalty modes are far faster than
the rolling. An explicit step is limited to ~1e-8 s for the paper's rod (FINDINGS.md);
an L-stable implicit step is limited only by accuracy.

Why block tridiagonal: every state row (node i, element i) couples only to its
neighbours, so the Jacobian is block tridiagonal with (W x W) blocks: 3 W
Jacobian-vector products (block rows coloured mod 3) give all of it
(`tridiagonal_seeds`, `tridiagonal_blocks`), and block LU solves with it in O(N W^3)
(`block_lu`, `block_lu_solve`).

Default: `RosenbrockW` (ROS34PW2: Rosenbrock–W 3(2), L-stable, stiffly accurate, a
diffrax solver of our own: one Jacobian per step, no Newton iteration) with diffrax's
PI step-size controller. Kvaerno3 (ESDIRK 3(2), L-stable) with Newton iterations on
`BlockTridiagonal` (a lineax solver) is faster at the real density; Kvaerno5 and
implicit Euler are there to check the defaults against. Step control, dense output and
event handling stay diffrax's for all of them.

Our two solvers leave a symmetry's direction out of the step error when given one
(`error_off_symmetry`): for the rod, the spin phase (`rodmodel.rod.spin_generator`),
whose error no output depends on and which set the real-density steps in rolling.
"""

from __future__ import annotations

import functools
from typing import Any, ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx


def tridiagonal_seeds(n_blocks: int, width: int):
    """(3 W, n_blocks, width) tangents whose Jacobian products give every block of a
    block-tridiagonal Jacobian: block rows coloured mod 3, one seed per (colour,
    component)."""
    nb, b = n_blocks, width
    colour = jnp.arange(nb) % 3
    # seeds[c, k]: unit vector in component k of every block row of colour c
    seeds = (colour[None, None, :, None] == jnp.arange(3)[:, None, None, None]) & (
        jnp.arange(b)[None, :, None, None] == jnp.arange(b)[None, None, None, :])
    return seeds.astype(jnp.float64).reshape(3 * b, nb, b)


def tridiagonal_blocks(products, n_blocks: int, width: int):
    """The block diagonals D, L, U (each (n_blocks, width, width): d out_i / d in_i,
    in_{i-1}, in_{i+1}, zero beyond the ends) from the Jacobian's products with
    `tridiagonal_seeds`, products (3 W, n_blocks, width)."""
    nb, b = n_blocks, width
    rows = jnp.arange(nb)
    out = products.reshape(3, b, nb, b)  # [c, k, i, r]

    def block(i, j):  # d out_i / d in_j, shape (r, k)
        jj = jnp.clip(j, 0, nb - 1)
        return jnp.where((j >= 0) & (j < nb), out[jj % 3, :, i, :].T, 0.0)

    D = jax.vmap(lambda i: block(i, i))(rows)
    L = jax.vmap(lambda i: block(i, i - 1))(rows)
    U = jax.vmap(lambda i: block(i, i + 1))(rows)
    return D, L, U


def block_lu(D, L, U):
    """Block LU (Thomas) factors of the block-tridiagonal matrix (D, L, U), each
    (n_blocks, width, width). No pivoting across blocks (the Newton matrices here are
    dominated by their diagonal blocks); LU with pivoting inside."""

    def factor(prev_G, xs):
        Di, Li, Ui = xs
        inv = jnp.linalg.inv(Di - Li @ prev_G)
        return inv @ Ui, (inv, inv @ Ui)

    _, (inv, G) = jax.lax.scan(factor, jnp.zeros(D.shape[1:]), (D, L, U))
    return inv, G, L


def block_lu_solve(factors, rhs):
    """Solve with the factors of `block_lu`; rhs and result (n_blocks, width)."""
    inv, G, L = factors

    def forward(z_prev, xs):
        inv_i, L_i, b_i = xs
        z = inv_i @ (b_i - L_i @ z_prev)
        return z, z

    _, z = jax.lax.scan(forward, jnp.zeros(rhs.shape[1:]), (inv, L, rhs))

    def backward(x_next, xs):
        z_i, G_i = xs
        x = z_i - G_i @ x_next
        return x, x

    _, x = jax.lax.scan(backward, jnp.zeros(rhs.shape[1:]), (z, G), reverse=True)
    return x


class BlockTridiagonal(lx.AbstractLinearSolver):
    """lineax solver for operators acting on (n_blocks, width) arrays whose block row i
    depends only on block rows i-1, i, i+1: `tridiagonal_blocks` + `block_lu`."""

    n_blocks: int = eqx.field(static=True)
    width: int = eqx.field(static=True)

    def init(self, operator, options):
        nb, w = self.n_blocks, self.width
        products = jax.vmap(operator.mv)(tridiagonal_seeds(nb, w))
        return block_lu(*tridiagonal_blocks(products, nb, w))

    def compute(self, state, vector, options):
        return block_lu_solve(state, vector), lx.RESULTS.successful, {}

    def transpose(self, state, options):
        raise NotImplementedError("BlockTridiagonal does not support transposed solves")

    def conj(self, state, options):
        return state, options

    def assume_full_rank(self):
        return True


def _transformed_tableau(alpha, gamma, b, b_hat):
    """Rosenbrock tableau (alpha, Gamma lower triangular with constant diagonal, b,
    b_hat) in the variables u_i = sum_j Gamma_ij k_j (Hairer & Wanner IV.7), which need
    no Jacobian products: returns A = alpha Gamma^-1, C = -(Gamma^-1 strictly lower),
    m = b Gamma^-1, m_hat, the stage times alpha_i = sum_j alpha_ij and the f_t weights
    gamma_i = sum_j Gamma_ij."""
    alpha, gamma = np.asarray(alpha), np.asarray(gamma)
    gi = np.linalg.inv(gamma)
    A, C, m = alpha @ gi, -np.tril(gi, -1), np.asarray(b) @ gi
    c, g = alpha.sum(1), gamma.sum(1)
    # the stage loop's tables: rows 1..3 are stages, row 4 evaluates f at the step's end
    # (weights m, time t1, no C or f_t terms)
    return dict(A=A, C=C, m=m, m_hat=np.asarray(b_hat) @ gi, c=c, g=g,
                gamma=float(gamma[0, 0]), A_ext=np.vstack([A, m]),
                C_ext=np.vstack([C, np.zeros(len(m))]), c_ext=np.append(c, 1.0),
                g_ext=np.append(g, 0.0))


# ROS34PW2 (Rang & Angermann, BIT 45, 2005): 4 stages, order 3 with an embedded order 2,
# L-stable and stiffly accurate, and a W-method: its order holds for any approximation
# of the Jacobian (reusing one across steps was tried and doubled the rejected steps, so
# every step builds its own).
_G = 0.435866521508459
ROS34PW2 = _transformed_tableau(
    alpha=[[0, 0, 0, 0],
           [0.87173304301691801, 0, 0, 0],
           [0.84457060015369423, -0.11299064236484185, 0, 0],
           [0, 0, 1, 0]],
    gamma=[[_G, 0, 0, 0],
           [-0.87173304301691801, _G, 0, 0],
           [-0.90338057013044082, 0.054180672388095326, _G, 0],
           [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, _G]],
    b=[0.24212380706095346, -1.2232505839045147, 1.5452602553351020, _G],
    b_hat=[0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])


def error_off_symmetry(y_error, generator, y0, y1, rtol: float, atol: float):
    """The step error y_error (n_blocks, width) less its component along ``generator``
    (a tangent of a continuous symmetry of the equations at y1), in the step-size
    controller's own weighted norm (diffrax's: rms of e / (atol + rtol max(|y0|, |y1|))):
    the error's distance to the symmetry's orbit, min over delta of |e - delta g|.

    Why: an error along a symmetry moves the state along the orbit alone, which no
    output depends on. The rod's spin phase is one (`rodmodel.rod.spin_generator`):
    rolling at 5.8 mm/s (20 rad/s) its quaternions' phase error was all but the whole
    error estimate (0.42 of the tolerance in a 10 ms step, 9e-5 without it; every other
    column below 0.005) and so set the steps."""
    weight = 1.0 / (atol + rtol * jnp.maximum(jnp.abs(y0), jnp.abs(y1)))**2
    gg = jnp.sum(weight * generator**2)
    delta = jnp.where(gg > 0, jnp.sum(weight * y_error * generator) / jnp.where(gg > 0, gg, 1.0),
                      0.0)
    return y_error - delta * generator


class _BlockSolver(diffrax.AbstractAdaptiveSolver):
    """What the rod's two solvers of our own share: third order, states (n_blocks,
    width) with a block-tridiagonal Jacobian, no state between steps, cubic Hermite
    dense output from f at both ends of a step."""

    n_blocks: int = eqx.field(static=True)
    width: int = eqx.field(static=True)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation

    def order(self, terms):
        return 3

    def init(self, terms, t0, t1, y0, args):
        return None

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def _error_off_symmetry(self, y_error, y0, y1, args):
        """The step error without its part along the subclass's ``symmetry`` (a
        function (y, args) -> the symmetry's tangent at y; None: the error as it is),
        weighted by its ``rtol``, ``atol`` (`error_off_symmetry`)."""
        if self.symmetry is None:
            return y_error
        return error_off_symmetry(y_error, self.symmetry(y1, args), y0, y1, self.rtol,
                                  self.atol)


class RosenbrockW(_BlockSolver):
    """Linearly implicit Rosenbrock–W method ROS34PW2 for states (n_blocks, width) with
    a block-tridiagonal Jacobian.

    Why: an ESDIRK step (Kvaerno3) solves 3 nonlinear stages by Newton, each iteration
    with a fresh Jacobian (3 W JVPs, ~95% of the cost); a Rosenbrock step builds one
    Jacobian and one factorisation and does 4 linear solves. It has no Newton iteration
    to absorb nonlinearity, though: on the real-density rod (stiffness ratio ~1e7 per
    step) its steps shrink ~10x (measurements in `make_solver`)."""

    rtol: float = eqx.field(static=True, default=1e-4)
    atol: float = eqx.field(static=True, default=1e-4)
    symmetry: Any = eqx.field(static=True, default=None)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tab = ROS34PW2
        h = t1 - t0
        nb, w = self.n_blocks, self.width
        f = lambda t, y: terms.vf(t, y, args)  # noqa: E731

        # f, its Jacobian blocks and f_t at (t0, y0) from one batch of forward products
        # (the last tangent is along t)
        seeds_y = jnp.concatenate([tridiagonal_seeds(nb, w), jnp.zeros((1, nb, w))])
        seeds_t = jnp.zeros(len(seeds_y)).at[-1].set(1.0)
        f0, products = jax.vmap(lambda sy, st: jax.jvp(f, (t0, y0), (st, sy)),
                                out_axes=(None, 0))(seeds_y, seeds_t)
        D, L, U = tridiagonal_blocks(products[:-1], nb, w)
        f_t = products[-1]
        lu = block_lu(jnp.eye(w) / (h * tab["gamma"]) - D, -L, -U)

        # stages 2..4, then f at the step's end
        A, C, c, g = (jnp.asarray(tab[k]) for k in ("A_ext", "C_ext", "c_ext", "g_ext"))
        u0 = block_lu_solve(lu, f0 + tab["g"][0] * h * f_t)
        u = jnp.zeros((5, nb, w)).at[0].set(u0)

        def stage(i, carry):
            u, _ = carry
            Fi = f(t0 + c[i] * h, y0 + jnp.tensordot(A[i], u[:4], 1))
            rhs = Fi + jnp.tensordot(C[i], u[:4], 1) / h + g[i] * h * f_t
            return u.at[i].set(block_lu_solve(lu, rhs)), Fi

        u, f1 = jax.lax.fori_loop(1, 5, stage, (u, f0))
        u = u[:4]
        y1 = y0 + jnp.tensordot(jnp.asarray(tab["m"]), u, 1)
        y_error = jnp.tensordot(jnp.asarray(tab["m"] - tab["m_hat"]), u, 1)
        # filter the estimate through (I - h gamma J)^-1 (as RADAU5 does, Hairer & Wanner
        # IV.8): the embedded difference overstates the error of the stiff, strongly
        # damped components (stretch, shear, contact) that the step itself damps
        y_error = block_lu_solve(lu, y_error) / (h * tab["gamma"])
        y_error = self._error_off_symmetry(y_error, y0, y1, args)
        ok = jnp.all(jnp.isfinite(y1)) & jnp.all(jnp.isfinite(f1))
        # a non-finite stage rejects the step (the controller then shrinks it)
        y_error = jnp.where(ok, y_error, jnp.inf)
        dense_info = dict(y0=y0, y1=y1, k0=h * f0, k1=h * f1)
        return y1, y_error, dense_info, None, diffrax.RESULTS.successful


def _esdirk_tables(tableau) -> dict:
    """A diffrax ESDIRK ButcherTableau as square arrays for `KinematicESDIRK`: a (the
    strictly lower part), c, predictor (each stage rate's first guess, a convex
    combination of the earlier ones'), b, b_error and the diagonal gamma."""
    s = len(tableau.b_sol)
    a, pred = np.zeros((s, s)), np.zeros((s, s))
    for i, (row, guess) in enumerate(zip(tableau.a_lower, tableau.a_predictor), start=1):
        a[i, :i], pred[i, :i] = row, guess
    return dict(gamma=float(tableau.a_diagonal[1]), a=a, predictor=pred,
                c=np.concatenate([[0.0], tableau.c]), b=np.asarray(tableau.b_sol),
                b_error=np.asarray(tableau.b_error))


# Kvaerno3 (Kvaerno, BIT 44, 2004), diffrax's tableau: ESDIRK 3(2), 4 stages, the first
# explicit, L-stable and stiffly accurate (y1 is the last stage)
KVAERNO3 = _esdirk_tables(diffrax.Kvaerno3.tableau)


class KinematicESDIRK(_BlockSolver):
    """Kvaerno3 whose Newton iterations eliminate the kinematic rows, for states
    (n_blocks, width) with a block-tridiagonal Jacobian.

    The rows of ``kinematic_columns`` (positions and quaternions, P) have rates
    ``kinematic_rates(y)`` (n_blocks, |P|) that depend only on their own block row
    (dx/dt = v, dq/dt = q (x) omega / 2): their Jacobian J_P is block diagonal and
    cheap. A stage z = Z + h gamma f(z) is solved by Newton on
    (I - h gamma J) dz = -F with dz_P eliminated,

        dz_P = A^-1 (-F_P + h gamma J_PD dz_D),     A = I - h gamma J_PP (per row),
        [I - h gamma (J_DD + h gamma J_DP A^-1 J_PD)] dz_D = -F_D - h gamma J_DP A^-1 F_P,

    exactly the iterates of full Newton. Why: the Schur complement on the dynamic
    columns D (velocities, angular velocities) is block tridiagonal of width |D|, so its
    blocks take 3 |D| Jacobian products of f (each along a tangent whose P part follows
    from its D part) instead of 3 W, and its block LU works on |D| x |D| blocks: for the
    rod 18 + 1 products instead of 39 and 6 x 6 blocks instead of 13 x 13, the cost of
    an iteration (diffrax's Kvaerno3 rebuilds the full Jacobian at every iteration).

    A stage converges when its update is below ``kappa`` of the step tolerances (rms,
    scaled by atol + rtol |z|). Newton starts from the tableau's extrapolation of the
    stage rates; a stage that diverges from it or takes more than ``max_iterations`` is
    solved again from the last stage's solution (y0 for the first stage), and only if
    that fails too is the step rejected (its error is inf, so the controller cuts it
    to a fifth). Why: the explicit extrapolation is good through the fall and impacts
    of the start, but over the 30-50 ms steps of rolling at the real density its
    stiff components are off by 1e7 tolerances and Newton diverges, where from the
    last stage's solution (720 tolerances off) it converges in 6 iterations; such
    failures, then five short steps to grow back, took a quarter of the steps. Both
    measured 2026-12-24 on light-angle, 50 elements, real density, 5 s from rest:
    426 steps (57 rejected) with the extrapolation alone, 304 (30) with the second
    guess, 307 (30) starting from whichever of the two has the smaller residual;
    mass-scaled, 178 (11) in all three.

    Tried and not kept (light-angle, 50 elements, real density, 1 s from rest: 311
    steps, 190 of them in the first 0.1 s while the light comes on; 2-core machine):
    - a Jacobian kept from step to step (simplified Newton, rebuilt when an iteration
      contracts slowly): the Jacobian of a step's start, used at the first stage's
      predicted state, makes the updates grow 10-50x per iteration even in a 1 ms
      step, where the Jacobian of the predicted state itself contracts them 30x; so
      it is rebuilt in nearly every stage;
    - stopping on Newton's own error estimate (K |dz|^2, K measured from the last two
      updates) instead of the last update: 505-808 steps instead of 311, since the
      embedded error estimate takes in the stage errors, which it must not;
    - filtering the error estimate through (I - h gamma J)^-1 (as `RosenbrockW` does):
      304 steps, each one Newton solve dearer. The short steps of the start are the
      rod's own dynamics (lift-off and touch-down at real density), not an error
      estimate that overstates the stiff components;
    - the second iteration of each stage on the first one's Newton matrix (a chord
      step: a residual, one product and a block solve), 2026-12-24: 623 steps (104
      rejected) instead of 311 (32), the stages failing to converge: the matrix of the
      stage's first iterate is already too far off at its second;
    - Newton damped by backtracking on the stage residual (Armijo), 2026-12-24: 290
      steps against 302 over 1 s, 1.4-1.8x slower; through the fall the stages do not
      cycle, they converge slowly from a far extrapolation (see the second guess);
    - the previous step's last stage rate in the predictor instead of f(y0) (4.54
      against 4.73 s): within the benchmark's spread. (The contact's penetration
      moments differentiated as integrals, tried then beside a 3D run and read as
      4.80 against 4.73 s, are kept since 2026-12-24: measured alone and pinned to one
      core, 2.80 -> 2.46 s for this run, `rodmodel.contact.penetration_moments`.)"""

    kinematic_columns: tuple = eqx.field(static=True)
    kinematic_rates: Any = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    kappa: float = eqx.field(static=True, default=0.1)
    max_iterations: int = eqx.field(static=True, default=10)
    symmetry: Any = eqx.field(static=True, default=None)

    def _kinematic_jacobian(self, z):
        """J_P per block row, (n_blocks, |P|, width): the kinematic rates are row-local,
        so one product per column (every row seeded at once) gives all of it."""
        w = self.width
        seeds = jnp.broadcast_to(jnp.eye(w)[:, None, :], (w, self.n_blocks, w))
        cols = jax.vmap(lambda s: jax.jvp(self.kinematic_rates, (z,), (s,))[1])(seeds)
        return jnp.moveaxis(cols, 0, -1)

    def newton_update(self, f, Z, z, hg):
        """The Newton update dz, (n_blocks, width), of the stage residual F = z - Z -
        hg f(z) at z: the solution of (I - hg J(z)) dz = -F, by the elimination of the
        class doc."""
        nb, w = self.n_blocks, self.width
        P = np.asarray(self.kinematic_columns)
        D = np.setdiff1d(np.arange(w), P)
        seeds_D = tridiagonal_seeds(nb, len(D))  # (3 |D|, nb, |D|)

        def tangent(t_D, t_P):
            return jnp.zeros(t_D.shape[:-1] + (w,)).at[..., D].set(t_D).at[..., P].set(t_P)

        fz, jvp = jax.linearize(f, z)
        F = z - Z - hg * fz
        JP = self._kinematic_jacobian(z)
        A_inv = jnp.linalg.inv(jnp.eye(len(P)) - hg * JP[:, :, P])
        A_inv_JPD = jnp.einsum("nij,njk->nik", A_inv, JP[:, :, D])
        rhs_P = jnp.einsum("nij,nj->ni", A_inv, -F[:, P])
        # the Schur complement's columns: tangents whose P part follows from their D part
        t_P = hg * jnp.einsum("nij,snj->sni", A_inv_JPD, seeds_D)
        tangents = jnp.concatenate([tangent(seeds_D, t_P),
                                    tangent(jnp.zeros((1, nb, len(D))), rhs_P[None])])
        products = jax.vmap(jvp)(tangents)[:, :, D]
        lu = block_lu(*tridiagonal_blocks(seeds_D - hg * products[:-1], nb, len(D)))
        dz_D = block_lu_solve(lu, -F[:, D] + hg * products[-1])
        return tangent(dz_D, rhs_P + hg * jnp.einsum("nij,nj->ni", A_inv_JPD, dz_D))

    def _newton(self, f, Z, guesses, hg):
        """Solve z = Z + hg f(z) from the first of two guesses (2, n_blocks, width), and
        from the second if Newton does not converge from the first; returns (z,
        converged)."""
        first, second = guesses

        def iteration(carry):
            z, _, prev, it, diverged, attempt = carry
            # the first attempt failed: start again from the second guess
            restart = (attempt == 0) & ((it >= self.max_iterations) | diverged)
            z = jnp.where(restart, second, z)
            prev = jnp.where(restart, jnp.inf, prev)
            it = jnp.where(restart, 0, it)
            attempt = jnp.where(restart, 1, attempt)
            dz = self.newton_update(f, Z, z, hg)
            z = z + dz
            size = jnp.sqrt(jnp.mean((dz / (self.atol + self.rtol * jnp.abs(z)))**2))
            size = jnp.where(jnp.isfinite(size), size, jnp.inf)
            # Newton contracts; an update that grows will not converge
            diverged = (it > 0) & (size > 2.0 * prev)
            return z, size, size, it + 1, diverged, attempt

        def unfinished(carry):
            _, size, _, it, diverged, attempt = carry
            failed = (attempt == 1) & ((it >= self.max_iterations) | diverged)
            return (size > self.kappa) & ~failed

        z, size, *_ = jax.lax.while_loop(
            unfinished, iteration, (first, jnp.inf, jnp.inf, 0, False, 0))
        return z, size <= self.kappa

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tab = KVAERNO3
        h = t1 - t0
        hg = h * tab["gamma"]
        f = lambda t, y: terms.vf(t, y, args)  # noqa: E731
        a, c, pred = (jnp.asarray(tab[k]) for k in ("a", "c", "predictor"))
        stages = len(tab["b"])
        k = jnp.zeros((stages,) + y0.shape).at[0].set(f(t0, y0))

        def stage(i, carry):
            k, ok, z_prev = carry
            Z = y0 + h * jnp.tensordot(a[i], k, 1)
            ti = t0 + c[i] * h
            fi = lambda y: f(ti, y)  # noqa: E731
            # the tableau's extrapolation of the stage rates, else the last stage's
            # solution (y0 for the first): see the class doc
            guesses = jnp.stack([Z + hg * jnp.tensordot(pred[i], k, 1), z_prev])
            z, converged = self._newton(fi, Z, guesses, hg)
            # the stage's rate from the implicit relation itself (not f(z) again): the
            # stiff components' rates then are consistent with the solved states
            return k.at[i].set((z - Z) / hg), ok & converged, z

        k, ok, _ = jax.lax.fori_loop(1, stages, stage, (k, True, y0))
        y1 = y0 + h * jnp.tensordot(jnp.asarray(tab["b"]), k, 1)
        y_error = h * jnp.tensordot(jnp.asarray(tab["b_error"]), k, 1)
        y_error = self._error_off_symmetry(y_error, y0, y1, args)
        ok = ok & jnp.all(jnp.isfinite(y1))
        y_error = jnp.where(ok, y_error, jnp.inf)
        # stiffly accurate: the last stage is y1, its rate f(y1)
        dense_info = dict(y0=y0, y1=y1, k0=h * k[0], k1=h * k[-1])
        return y1, y_error, dense_info, None, diffrax.RESULTS.successful


def make_solver(name: str, n_blocks: int, width: int, newton: str = "newton",
                kinematics=None, rtol: float = 1e-4, atol: float = 1e-4, symmetry=None):
    """The diffrax solver for `name`: 'ros34pw2' (linearly implicit), 'kvaerno3_reduced'
    (`KinematicESDIRK`; ``kinematics`` = (kinematic columns, their row-local rates),
    Newton to rtol, atol), or an ESDIRK of diffrax ('kvaerno3', 'kvaerno5',
    'implicit_euler') whose stages are solved by `newton` ('chord', 'newton',
    'verychord') with the block-tridiagonal linear solve."""
    if name == "ros34pw2":  # no root finder
        return RosenbrockW(n_blocks, width, rtol, atol, symmetry)
    if name == "kvaerno3_reduced":
        if kinematics is None:
            raise ValueError("kvaerno3_reduced needs the state's kinematic columns")
        columns, rates = kinematics
        return KinematicESDIRK(n_blocks, width, tuple(columns), rates, rtol, atol,
                               symmetry=symmetry)
    linsolve = BlockTridiagonal(n_blocks, width)
    # ROS34PW2 is the default. Measured (light-angle, 1 s from rest, median of 3, idle
    # 2-core machine, `python -m validation.bench_rod`): mass-scaled density 1.1e6, 30
    # elements 1.88 s against Kvaerno3's 8.59 s, 50 elements 2.97 s against 13.51 s, the
    # same velocity to 4 digits; at the real density 1.1e3 (stiffness ~1000x higher) its
    # steps shrink ~9x (no Newton iteration absorbs the nonlinearity: a single 3 ms step
    # from a rolling state is off by 5e7 tolerances, Kvaerno3's by 3e-4) and it is ~1.3x
    # slower than Kvaerno3 (12.9 s against 9.7 s, 30 elements).
    # For the ESDIRK solvers, full Newton (a fresh Jacobian per iteration) is the default
    # root finder: robust everywhere.
    # Building the Jacobian (3W JVPs) is ~95% of an iteration, so reusing it pays where
    # Newton converges in few iterations anyway. Measured on the light-angle scene, 50
    # elements, 2 cores (same steps, velocity identical): 0.5 s at rho = 1.1e6: Newton
    # 8.98 s, Chord (one Jacobian per stage) 6.90 s; 1 s at rho = 1.1e3: 20.6 s against
    # 16.1 s. But Chord converges only linearly: on an undamped vibrating rod at rtol
    # 1e-6 (test_energy_is_conserved...) it took 388 s where Newton takes seconds, and
    # 163 s on a sliding rod. One Jacobian per step (diffrax's VeryChord, with kappa =
    # 0.3 instead of 0.01) is faster still on smooth runs (4.4 s) but diverges in stiff
    # transients, where the stretch/shear directions rotate with the rod within a step
    # (17,141 steps instead of 1,095 at rho = 1.1e3).
    if newton == "chord":
        root = diffrax.with_stepsize_controller_tols(optx.Chord)(linear_solver=linsolve)
    elif newton == "newton":
        root = diffrax.with_stepsize_controller_tols(optx.Newton)(linear_solver=linsolve)
    elif newton == "verychord":
        root = diffrax.with_stepsize_controller_tols(diffrax.VeryChord)(
            linear_solver=linsolve, kappa=0.3)
    else:
        raise ValueError(f"rod_model.newton: unknown root finder {newton!r}")
    if name == "kvaerno3":
        return diffrax.Kvaerno3(root_finder=root)
    if name == "kvaerno5":
        return diffrax.Kvaerno5(root_finder=root)
    if name == "implicit_euler":
        return diffrax.ImplicitEuler(root_finder=root)
    raise ValueError(f"rod_model.integrator: unknown integrator {name!r}")


DT_MIN = 1e-9  # smallest step, in units of the scene's reference time


class SnapToOutputs(diffrax.AbstractAdaptiveStepSizeController):
    """Wraps a step-size controller so that landing on the output times does not shrink
    the steps: a proposed step that would end short of the next output by less than
    ``STRETCH`` of its length is stretched to end on it, and after an accepted step that
    was cut short (to land on an output) the next proposal is at least the one that the
    cut step came from.

    Why: ClipStepSizeController(step_ts=...) alone cuts the step that crosses an output,
    and the PID proposes the next one from the cut step's small error, growing it only
    by its factor; in steady rolling every output interval then took two steps
    (Kvaerno3 at the real density: 10 steps per 0.05 s where stepping freely takes ~12
    ms steps). And a step that ended a few ulps short of an output was followed by a
    sliver whose proposal fell below dtmin, which failed the solve (diffrax 0.7.2: a
    steady state restarted with `simulate(scene, initial=...)` stopped with a false
    blow-up)."""

    inner: diffrax.AbstractAdaptiveStepSizeController
    ts: Any  # (n,) increasing output times

    # a step stretched by 10% has ~1.1^3 = 1.33x the error the controller aimed at
    # (its safety factor, 0.9, and the PI's memory aim well below the tolerance)
    STRETCH: ClassVar[float] = 0.1

    @property
    def rtol(self):
        return self.inner.rtol

    @property
    def atol(self):
        return self.inner.atol

    @property
    def norm(self):
        return self.inner.norm

    def wrap(self, direction):
        return SnapToOutputs(self.inner.wrap(direction), self.ts)

    def _snap(self, t0, t1):
        i = jnp.clip(jnp.searchsorted(self.ts, t0, side="right"), 0, len(self.ts) - 1)
        left, step = self.ts[i] - t0, t1 - t0
        stretch = (left > step) & (left <= (1.0 + self.STRETCH) * step)
        return jnp.where(stretch, self.ts[i], t1)

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t1, state = self.inner.init(terms, t0, t1, y0, dt0, args, func, error_order)
        return self._snap(t0, t1), (state, t1 - t0)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order,
                        controller_state):
        inner_state, proposed = controller_state
        keep, next_t0, next_t1, jump, inner_state, result = self.inner.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, inner_state)
        # an accepted step shorter than its proposal was cut to land on an output (or a
        # jump): its small error says nothing against the proposal
        cut = keep & (t1 - t0 < (1.0 - 1e-9) * proposed)
        next_t1 = jnp.where(cut, next_t0 + jnp.maximum(next_t1 - next_t0, proposed), next_t1)
        state = (inner_state, next_t1 - next_t0)
        return keep, next_t0, self._snap(next_t0, next_t1), jump, state, result


@functools.lru_cache(maxsize=32)
def make_chunk(vector_field, integrator: str, n_blocks: int, width: int, rtol: float,
               atol: float, n_jumps: int, n_out: int, max_steps: int = 100_000,
               newton: str = "newton", land_on_outputs: bool = False, kinematics=None,
               symmetry=None, step_record=None):
    """A jitted function integrating from t0 over n_out output intervals of length dt_out
    (all scaled time). Returns (ys (n_out, ...), ok flag, steps, rejected steps, step
    records). Cached on the structure, so runs of scenes with the same structure
    compile once; the times of stimulus/push discontinuities (n_jumps of them) are an
    argument.

    The records ys are the solver's cubic Hermite interpolant at the output times; the
    steps are free of them. ``step_record``: a function (t, y, args) -> (k,) evaluated
    at t0 and at the end of every accepted step, returned as (t (max_steps + 1,),
    values (max_steps + 1, k)), padded with inf; None: no step records. Why: a
    quantity that needs the steps' own states is taken there, not on the interpolant.
    The power budget is one (the interpolant's velocities are not consistent with its
    positions to the accuracy that the stretch and shear rates need: beta S dsigma^2
    of the interpolation noise inflated the viscous power by 12% on light-angle, 393
    against 350 uW). Before 2026-12-24 the steps landed on the output times for it
    instead, which capped them at the output interval: rolling at the real density (50
    elements, 10 ms outputs, 0.1 s chunks), 228 steps per 2 s against 94-115 stepping
    freely. (Evaluated inside the solver's loop, the budget adds ~7 s to the compile.)
    ``land_on_outputs``: the steps end on the output times, so that the records are
    the steps' own states (kept as an option)."""
    solver = make_solver(integrator, n_blocks, width, newton, kinematics, rtol, atol,
                         symmetry)
    term = diffrax.ODETerm(vector_field)

    @jax.jit
    def chunk(t0, dt_out, y0, dt0, params, jump_ts):
        # a PI controller with moderate growth: the pure I controller's aggressive
        # growth rejected about half of the steps here
        # dtmin (scaled time, i.e. 1e-9 t_ref; real steps are > 1e-4 t_ref): a vector
        # field that turned non-finite makes every step fail, and the controller would
        # otherwise shrink the step ~100,000 times before giving up
        ts = t0 + dt_out * jnp.arange(1, n_out + 1)
        if n_jumps:
            # a push or schedule point on an output time or on the chunk's start (0.15 s
            # with 0.01 s outputs) lands an ulp or two away from that time as computed
            # here; the controller then clips to both and takes a step of ~1e-16, which
            # turned the state into NaN. Such a jump is that time itself.
            grid = jnp.concatenate([jnp.reshape(t0, (1,)), ts])
            near = jnp.abs(jump_ts[:, None] - grid[None, :]) <= 1e-9 * dt_out
            jump_ts = jnp.where(near.any(axis=1), grid[jnp.argmax(near, axis=1)], jump_ts)
        pid = diffrax.PIDController(rtol=rtol, atol=atol, pcoeff=0.3, icoeff=0.4,
                                    factormax=3.0, dtmin=DT_MIN, force_dtmin=False)
        controller = diffrax.ClipStepSizeController(
            SnapToOutputs(pid, ts) if land_on_outputs else pid,
            step_ts=ts if land_on_outputs else None, jump_ts=jump_ts if n_jumps else None)
        saveat = diffrax.SaveAt(ts=ts)
        if step_record is not None:
            saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(
                t0=True, steps=True, fn=step_record)])
        sol = diffrax.diffeqsolve(
            term, solver, t0, ts[-1], dt0, y0, args=params, saveat=saveat,
            stepsize_controller=controller, max_steps=max_steps, throw=False)
        ok = sol.result == diffrax.RESULTS.successful
        ys, records = sol.ys, None
        if step_record is not None:
            ys, records = sol.ys[0], (sol.ts[1], sol.ys[1])
        return ys, ok, sol.stats["num_steps"], sol.stats["num_rejected_steps"], records

    return chunk


def describe_failure(ok: Any, finite: bool) -> str:
    if not finite:
        return "the state became NaN/inf (numerical blow-up)"
    return ("the step-size controller failed: too many steps, or a step below "
            f"{DT_MIN:g} of the reference time (a vector field that is not finite there)")
