"""Time integration of the rod: diffrax implicit Runge–Kutta with a block-tridiagonal
Newton solve.

Why implicit: Kelvin–Voigt damping makes the rod's equations diffusive (axial
D = beta E / rho), and the stretch/shear and contact-penalty modes are far faster than
the rolling. An explicit step is limited to ~1e-8 s for the paper's rod (FINDINGS.md);
an L-stable implicit step is limited only by accuracy.

Why block tridiagonal: every state row (node i, element i) couples only to its
neighbours, so the Newton matrix I - h gamma J is block tridiagonal with (W x W) blocks.
`BlockTridiagonal` builds it from 3 W Jacobian-vector products (colouring rows mod 3)
instead of a dense Jacobian, and solves it by block LU in O(N W^3). It plugs into
diffrax's implicit solvers (through optimistix's Newton) as a lineax solver, so step control, dense output and
event handling stay diffrax's.

Default: Kvaerno3 (ESDIRK 3(2), L-stable) with Newton iterations and a PI step-size
controller; Kvaerno5 and implicit Euler are there to check the default against.
"""

from __future__ import annotations

import functools
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx


class BlockTridiagonal(lx.AbstractLinearSolver):
    """Block LU (Thomas) for operators acting on (n_blocks, width) arrays whose block
    row i depends only on block rows i-1, i, i+1. No pivoting across blocks (the Newton
    matrices here are dominated by their diagonal blocks); LU with pivoting inside."""

    n_blocks: int = eqx.field(static=True)
    width: int = eqx.field(static=True)

    def init(self, operator, options):
        nb, b = self.n_blocks, self.width
        rows = jnp.arange(nb)
        colour = rows % 3
        # seeds[c, k]: unit vector in component k of every block row of colour c
        seeds = (colour[None, None, :, None] == jnp.arange(3)[:, None, None, None]) & (
            jnp.arange(b)[None, :, None, None] == jnp.arange(b)[None, None, None, :])
        seeds = seeds.astype(jnp.float64).reshape(3 * b, nb, b)
        out = jax.vmap(operator.mv)(seeds).reshape(3, b, nb, b)  # [c, k, i, r]

        def block(i, j):  # d out_i / d in_j, shape (r, k)
            jj = jnp.clip(j, 0, nb - 1)
            return jnp.where((j >= 0) & (j < nb), out[jj % 3, :, i, :].T, 0.0)

        D = jax.vmap(lambda i: block(i, i))(rows)
        L = jax.vmap(lambda i: block(i, i - 1))(rows)
        U = jax.vmap(lambda i: block(i, i + 1))(rows)

        def factor(prev_G, xs):
            Di, Li, Ui = xs
            Dp = Di - Li @ prev_G
            inv = jnp.linalg.inv(Dp)
            return inv @ Ui, (inv, inv @ Ui)

        _, (inv, G) = jax.lax.scan(factor, jnp.zeros((b, b)), (D, L, U))
        return inv, G, L

    def compute(self, state, vector, options):
        inv, G, L = state

        def forward(z_prev, xs):
            inv_i, L_i, b_i = xs
            z = inv_i @ (b_i - L_i @ z_prev)
            return z, z

        _, z = jax.lax.scan(forward, jnp.zeros(self.width), (inv, L, vector))

        def backward(x_next, xs):
            z_i, G_i = xs
            x = z_i - G_i @ x_next
            return x, x

        _, x = jax.lax.scan(backward, jnp.zeros(self.width), (z, G), reverse=True)
        return x, lx.RESULTS.successful, {}

    def transpose(self, state, options):
        raise NotImplementedError("BlockTridiagonal does not support transposed solves")

    def conj(self, state, options):
        return state, options

    def assume_full_rank(self):
        return True


def make_solver(name: str, n_blocks: int, width: int, newton: str = "newton"):
    """The diffrax solver for `name`, its stages solved by `newton` ('chord', 'newton',
    'verychord') with the block-tridiagonal linear solve."""
    linsolve = BlockTridiagonal(n_blocks, width)
    # Full Newton (a fresh Jacobian per iteration) is the default: robust everywhere.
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


@functools.lru_cache(maxsize=32)
def make_chunk(vector_field, integrator: str, n_blocks: int, width: int, rtol: float,
               atol: float, n_jumps: int, n_out: int, max_steps: int = 100_000,
               newton: str = "newton"):
    """A jitted function integrating from t0 over n_out output intervals of length dt_out
    (all scaled time). Returns (ys (n_out, ...), ok flag, steps, rejected steps).
    Cached on the structure, so runs of scenes with the same structure compile once;
    the times of stimulus/push discontinuities (n_jumps of them) are an argument."""
    solver = make_solver(integrator, n_blocks, width, newton)
    term = diffrax.ODETerm(vector_field)

    @jax.jit
    def chunk(t0, dt_out, y0, dt0, params, jump_ts):
        # a PI controller with moderate growth: the pure I controller's aggressive
        # growth rejected about half of the steps here
        controller = diffrax.PIDController(
            rtol=rtol, atol=atol, pcoeff=0.3, icoeff=0.4, factormax=3.0,
            jump_ts=jump_ts if n_jumps else None)
        ts = t0 + dt_out * jnp.arange(1, n_out + 1)
        sol = diffrax.diffeqsolve(
            term, solver, t0, ts[-1], dt0, y0, args=params,
            saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller,
            max_steps=max_steps, throw=False)
        ok = sol.result == diffrax.RESULTS.successful
        return sol.ys, ok, sol.stats["num_steps"], sol.stats["num_rejected_steps"]

    return chunk


def describe_failure(ok: Any, finite: bool) -> str:
    if not finite:
        return "the state became NaN/inf (numerical blow-up)"
    return "the step-size controller failed (too many steps or a step too small)"
