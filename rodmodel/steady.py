"""Steady rolling as a relative equilibrium of the rod model: `solve_steady(scene)`.

A rod rolling steadily through a fixed bent shape is, in the rod model, a relative
equilibrium. Every element spins about its own axis at one rate omega while the
centreline translates at one ground velocity V:

    x_i(t) = x_i + V t,   q_i(t) = q_i (x) exp(omega t e3 / 2),   v_i = V,   w_i = omega e3,

and the lagged eigenstrain (body components) turns with the material at -omega. This is
a symmetry of the model, not an approximation: the section is round, the eigenstrain law
reads only the source's direction in the section frame (which the spin turns the same
way), the ground is a plane under uniform gravity, and every load is the same on a
shifted, spun copy of the rod. So steady rolling solves the algebraic equations

    f(y) = xi_{V, omega}(y)      (f: rod.vector_field, xi: the group's generator)

for the shape y and (V, omega): node accelerations zero, element angular accelerations
zero, the lagged eigenstrain turning at -omega, unit quaternions, plus three gauge
conditions (the in-plane position of the mass centre and the spin phase are those of
the guess). Newton's method on this system costs milliseconds where integrating to
steady costs seconds: what makes thousand-point maps affordable.

A relative equilibrium need not be what a run reaches: near 90 deg the symmetric state
under light from above is one, and unstable (tests/test_catalogue). Each solution is
therefore checked by the eigenvalues of the co-moving linearisation
D(f - xi): `growth_rate` is the largest real part (1/s) over the modes that are not the
symmetries' own zero modes, and the state is "stable" where no mode grows e-fold within
the scene's run (growth_rate * run.duration < 1). A scene symmetric under the mirror
x -> -x (the rod reversed; e.g. whole-rod light from the side of the rod) keeps a run
from rest symmetric, so modes odd under the mirror grow from round-off only
(`odd_growth_rate`): the run reaches the state, and the state is "drifting" where such
a mode would still grow from machine epsilon to the run's steady tolerance within the
run (a real rod's imperfections would set it off sooner). Steady rolling at 60 deg has
such a mode, an axial drift of the whole rod at 0.11/s (confirmed by integrating a
perturbed state); climbing the 5 deg incline, 6.8/s: "drifting" over its 5 s run, and
the run from rest shows it (axial velocity 1e-12, 7e-7, 6e-4 m/s at 3, 5, 6 s, against
the climb's 1.26 mm/s).

Without a guess, the solve starts from the straight rod at rest under no stimulus on
level ground (an exact equilibrium) and follows the solution as the stimulus amplitude
is raised to the scene's and then gravity turned to the incline's (continuation with
adaptive steps); a scene with pushes starts from the end of a run of it instead, since
the push selects the branch. A guess — a neighbouring SteadyRolling (maps) or a
RodResult's last state — starts Newton there instead. The stimulus is evaluated where
the schedules end (their last values) and after every push. Where several stable states
exist, the one found is the one connected to the guess; in a mirror-symmetric scene
every Newton iterate is made symmetric, as a run of it stays. A scene that has not
settled by the end of its run (backward-rolling, still reversing at 8 s) is better
answered by `simulate`; `measures["settling_time"]` says how long settling takes.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .scene import Scene, SceneError, ground_frame

__all__ = ["SteadyRolling", "solve_steady", "steady_time"]

#: |eigenvalue| below which a mode is one of the symmetries' zero modes, in units of
#: 1/(the scene's reference time, rod.reference_time); they come out at ~2e-10, the
#: slowest physical modes of the catalogue at > 1e-4. (Under heat from below, turning
#: about the normal is a symmetry too, and its mode came out at up to 7e-7: counted as
#: a growth of 6e-5/s, which decides nothing over a run.)
ZERO_EIGENVALUE = 1e-9
#: Newton: iterate to this largest residual (accelerations in units of the reference
#: scale, ~ gravity; round-off leaves ~3e-12 on light-angle, ~5e-8 on the 130 mm nylon
#: fibre), until the largest step (radii, quaternion components) is below
#: STEP_TOLERANCE, or until fresh steps stop gaining; converged if the residual is below
#: RESIDUAL_TOLERANCE or the bound eps |J| |z| on its rounding error
RESIDUAL_TARGET = 1e-10
STEP_TOLERANCE = 1e-10
RESIDUAL_TOLERANCE = 1e-8
MAX_ITERATIONS = 40


@dataclass
class SteadyRolling:
    """A relative equilibrium of the rod model and its stability.

    state: (N+1, W) SI state at t = 0 of the steady motion (rod.X, V, Q, W, LAG layout);
    velocity: (3,) lab ground velocity V (m/s); spin_rate: omega (rad/s, about the
    element axes, sign as RodResult.spin); growth_rate: largest real part of the
    co-moving linearisation over the modes a run can excite (1/s; negative: -1/growth
    is the time a run takes to settle, measures["settling_time"]); odd_growth_rate:
    over the modes a mirror-symmetric scene keeps out (-inf where no mode grows or the
    scene is not symmetric); status: "stable" | "drifting" (reached, but a mode the mirror keeps
    out would grow to the run's steady tolerance within it) | "unstable" |
    "asymmetric" (the scene is mirror-symmetric and the state is not: a run cannot
    reach it) | "not converged"."""

    scene: Scene
    state: np.ndarray
    velocity: np.ndarray
    spin_rate: float
    residual: float
    iterations: int
    growth_rate: float
    status: str
    odd_growth_rate: float = math.nan
    run_time: float = 0.0
    z: np.ndarray | None = field(default=None, repr=False)  # scaled unknowns (a guess)
    factors: tuple | None = field(default=None, repr=False)  # Newton's last LU factors
    measures: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"model": "rodmodel", "method": "relative equilibrium",
                "scene": self.scene.name, "status": self.status,
                "residual": self.residual, "iterations": self.iterations,
                "growth_rate_per_s": self.growth_rate,
                "odd_growth_rate_per_s": self.odd_growth_rate, "run_time_s": self.run_time,
                "n_elements": self.scene.rod_model.n_elements, **self.measures}


def steady_time(scene: Scene) -> float:
    """Time (s) at which the steady state's loading is read: the end of the run or of
    the last schedule point or push, whichever is later (schedules hold their last
    value, pushes are over)."""
    from .measures import loading_events

    return max([scene.run.duration] + loading_events(scene))


def solve_steady(scene: Scene, guess=None, check_stability: bool = True,
                 split_modes: bool = True) -> SteadyRolling:
    """Steady rolling of `scene` (see the module docstring).

    guess: None (continuation from the straight rod at rest, unstimulated and level;
    for a scene with pushes, the end of a run of it), a SteadyRolling of a scene with
    the same element count and lag (maps), or a RodResult (its last recorded state).
    split_modes=False (maps): where no mode grows e-fold within the run, report the
    largest growth over all modes as growth_rate and nan as odd_growth_rate instead of
    separating the mirror-odd modes (which then decides nothing, at twice the cost).
    Returns a SteadyRolling whatever the outcome; check `.status`."""
    import jax.numpy as jnp

    from . import rod

    _check_scene(scene)
    wall = time.perf_counter()
    p = rod.make_params(scene)
    prob = _Problem(p.n, p.width, p.has_lag)
    frame = jnp.asarray(np.array(ground_frame(scene.ground))[:2])
    t_s = jnp.asarray(steady_time(scene) / float(p.t_scale))
    newton = _newton(prob)
    mirror = _mirror_symmetric(p, frame)

    n_z = sum(prob.sizes) + 3
    # Newton's LU factors and round-off floor, carried from solve to solve (a
    # neighbouring map point's, if given)
    given = getattr(guess, "factors", None)
    have = [given is not None and given[0].shape == (n_z, n_z)]
    factors = [given if have[0] else (np.zeros((n_z, n_z)), np.zeros(n_z, np.int32), 0.0)]

    def solve(z0, pp):
        z, k, res, factors[0] = newton(jnp.asarray(z0), pp, frame, t_s, *factors[0],
                                       jnp.asarray(have[0]), jnp.asarray(mirror))
        have[0] = True
        k, res = int(k), float(res)
        ok = res < max(RESIDUAL_TOLERANCE, float(factors[0][2])) and k < MAX_ITERATIONS
        return np.asarray(z), k, res, ok

    if guess is None and scene.push:
        # the push selects the branch (heat-push: the arch stands still until pushed):
        # start from where a run of the scene ends
        from .simulation import simulate

        guess = simulate(scene, budget=False)
    lag = scene.rod_model.elastic_lag
    if guess is None and lag > 0:
        # the elastic lag by continuation from the rolling without it (in two halves):
        # from rest with the lag Newton can land on a faster rolling the other way
        # (0.58 mm light-angle, tau_e = 10.6 ms: 14 mm/s at spin +48 rad/s, where the
        # continuation gives 1.67 mm/s toward the light)
        from .scene import with_updates

        guess = solve_steady(with_updates(scene, {"rod_model.elastic_lag": 0.0}),
                             check_stability=False)
        if guess.status != "not converged":
            guess = solve_steady(with_updates(scene, {"rod_model.elastic_lag": 0.5 * lag}),
                                 guess=guess, check_stability=False)
    if guess is None:
        z, k, res, ok = _continue_from_rest(solve, prob.pack(rod.initial_state(scene, p)), p)
    else:
        z, k, res, ok = solve(_guess_vector(guess, prob, p, scene), p)
    # a mode that grows by less than e-fold over the scene's run cannot take a run of it
    # away from the state; one that only round-off seeds (machine epsilon) stays below
    # the run's steady tolerance while it grows by less than tolerance / epsilon
    T, Tr = scene.run.duration, float(p.t_scale)
    odd_limit = math.log(scene.run.steady_tolerance / np.finfo(float).eps)
    growth = odd_growth = math.nan
    y = np.asarray(rod.to_si(prob.state(jnp.asarray(z), frame), p))
    # a run of a mirror-symmetric scene stays symmetric: it cannot reach a skewed state
    # (unprojected Newton did: light-angle at 70 deg, D = 0.66 mm, rolls 5% faster
    # skewed by 11 deg, and is stable, besides the symmetric 4.386 mm/s a run reaches)
    skewed = ok and mirror and _mirror_defect(y[:, :3], frame) > 1e-6 * scene.rod.radius
    if ok and check_stability and not skewed:
        growth, odd_growth = (g / Tr for g in _stability(
            prob, z, p, frame, t_s, mirror, moot=-math.inf if split_modes else Tr / T))
    status = ("not converged" if not ok else "asymmetric" if skewed else
              "stable" if not check_stability else
              "unstable" if growth * T >= 1.0 else
              "drifting" if odd_growth * T >= odd_limit else "stable")
    V = np.asarray(prob.velocity(jnp.asarray(z), frame)) * float(p.x_scale / p.t_scale)
    out = SteadyRolling(scene=scene, state=y, velocity=V, spin_rate=float(z[-1] / p.t_scale),
                        residual=res, iterations=k, growth_rate=growth,
                        odd_growth_rate=odd_growth, status=status, z=z,
                        factors=factors[0] if have[0] else None)
    out.measures = _measures(out, p) if ok else {}
    out.run_time = time.perf_counter() - wall
    return out


# --------------------------------------------------------------------------- the problem
def _check_scene(scene: Scene) -> None:
    if not scene.ground.enabled:
        raise SceneError(f"{scene.name}: steady rolling needs a ground (ground.enabled = "
                         "true); without one, run the scene with `simulate`")


@dataclass(frozen=True)
class _Problem:
    """The unknowns z = [x (N+1,3), q (N,4), lag (N,3) if any, V in the ground frame
    (2), omega], all in the rod model's scaled units, and how they make a state."""

    n: int
    width: int
    has_lag: bool

    @property
    def sizes(self):
        return 3 * (self.n + 1), 4 * self.n, 3 * self.n if self.has_lag else 0

    def unpack(self, z):
        nx, nq, nl = self.sizes
        x = z[:nx].reshape(self.n + 1, 3)
        q = z[nx:nx + nq].reshape(self.n, 4)
        lag = z[nx + nq:nx + nq + nl].reshape(self.n, 3) if self.has_lag else None
        return x, q, lag, z[-3:-1], z[-1]

    def pack(self, y, ground_velocity=None, spin=0.0):
        """Scaled state (N+1, W) (+ V in ground coordinates, omega) -> z."""
        import jax.numpy as jnp

        from .rod import LAG, Q, X

        parts = [y[:, X].ravel(), y[:self.n, Q].ravel()]
        if self.has_lag:
            parts.append(y[:self.n, LAG].ravel())
        vw = jnp.zeros(2) if ground_velocity is None else jnp.asarray(ground_velocity)
        return jnp.concatenate(parts + [vw, jnp.atleast_1d(jnp.asarray(spin, float))])

    def mirror(self, z, frame):
        """The mirror image of z (x -> -x along the ground's e_x through the mass centre,
        the rod reversed): nodes i <-> N-i reflected; frames j <-> N-1-j as
        R' = M R diag(1, 1, -1) (a section's material points map to their mirror images,
        the axis reversed with the rod), i.e. q' = (0, e_x) (x) q (x) (0, 0, 0, 1); the
        lagged eigen-curvature and spin unchanged, V reflected."""
        import jax.numpy as jnp

        from . import rotations as rot

        x, q, lag, vg, om = self.unpack(z)
        ex = frame[0]
        xm = mirror_nodes(x, ex, centre=jnp.mean(x @ ex))
        q_ex = jnp.concatenate([jnp.zeros(1), ex])
        qm = rot.multiply(rot.multiply(jnp.broadcast_to(q_ex, q.shape), q[::-1]),
                          jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0]), q.shape))
        qm = qm * jnp.sign(jnp.sum(qm * q, axis=-1, keepdims=True) + 1e-300)  # q ~ -q
        parts = [xm.ravel(), qm.ravel()]
        if self.has_lag:
            parts.append(lag[::-1].ravel())
        vx = vg[0]  # the ground frame's first axis is e_x: V's e_x part flips
        return jnp.concatenate(parts + [jnp.stack([-vx, vg[1]]), om[None]])

    def velocity(self, z, frame):
        """(3,) lab ground velocity of z; frame (2, 3): the ground's e_x, e_y."""
        return z[-3:-1] @ frame

    def state(self, z, frame):
        """The scaled (N+1, W) state of the relative equilibrium z at t = 0."""
        import jax.numpy as jnp

        from .rod import LAG, Q, V, W, X

        x, q, lag, _, om = self.unpack(z)
        y = jnp.zeros((self.n + 1, self.width))
        y = y.at[:, X].set(x).at[:, V].set(jnp.broadcast_to(self.velocity(z, frame), x.shape))
        y = y.at[:self.n, Q].set(q).at[:self.n, W].set(jnp.zeros((self.n, 3)).at[:, 2].set(om))
        if self.has_lag:
            y = y.at[:self.n, LAG].set(lag)
        return y

    def comoving_field(self, y, z_motion, frame, t_s, p):
        """f(y) - xi(y): the rod's vector field seen from the frame that translates at V
        and spins every section at omega (both read from z_motion); zero at a relative
        equilibrium, and its Jacobian there is the co-moving linearisation."""
        import jax.numpy as jnp

        from . import rotations as rot
        from .rod import LAG, Q, W, X, vector_field

        N, om = self.n, z_motion[-1]
        f = vector_field(t_s, y, p)
        spin = jnp.array([0.0, 0.0, 1.0])
        xi = jnp.zeros_like(y).at[:, X].set(self.velocity(z_motion, frame))
        xi = xi.at[:N, Q].set(0.5 * om * rot.multiply(
            y[:N, Q], jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0]), (N, 4))))
        # body vectors (angular velocity, lagged eigen-curvature) turn at -omega
        xi = xi.at[:N, W].set(-om * jnp.cross(spin, y[:N, W]))
        if self.has_lag:
            k = y[:N, LAG]
            xi = xi.at[:N, LAG].set(jnp.stack([om * k[:, 1], -om * k[:, 0],
                                               jnp.zeros(N)], axis=-1))
        return f - xi

    def residual(self, z, z_ref, frame, t_s, p):
        """The relative-equilibrium equations (see the module docstring)."""
        import jax.numpy as jnp

        from . import rotations as rot
        from .rod import LAG, V, W

        N = self.n
        x, q, _, _, _ = self.unpack(z)
        x_ref, q_ref, _, _, _ = self.unpack(z_ref)
        g = self.comoving_field(self.state(z, frame), z, frame, t_s, p)
        # x and q rows of g vanish by construction (v = V, w = omega e3, |q| = 1)
        parts = [g[:, V].ravel(), g[:N, W].ravel()]
        if self.has_lag:
            parts.append(g[:N, LAG].ravel())
        parts.append(jnp.sum(q**2, axis=-1) - 1.0)
        # gauges: mass centre in the ground plane, spin phase (the step along the spin
        # orbit through the reference)
        shift = jnp.mean(x - x_ref, axis=0)
        orbit = rot.multiply(q_ref, jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 0.5]), (N, 4)))
        parts.append(jnp.concatenate([frame @ shift, jnp.sum((q - q_ref) * orbit)[None]]))
        return jnp.concatenate(parts)


@functools.lru_cache(maxsize=16)
def _newton(prob: _Problem):
    """Jitted damped Newton with Jacobian reuse: the LU factors of the last Jacobian
    (from the previous iteration, or the neighbouring map point) are kept while a step
    cuts the residual by 4 or more, and refreshed otherwise; a step with reused factors
    that does not cut the residual at all is not taken. A singular Jacobian (a symmetry
    the gauges leave, e.g. turning the rod under light from above) gets the
    minimum-norm least-squares step. Returns (z, iterations, largest residual, (LU
    factors, the residual's rounding-error bound eps |J| |z|))."""
    import jax
    import jax.numpy as jnp
    from jax.scipy.linalg import lu_factor, lu_solve

    def run(z0, p, frame, t_s, lu0, piv0, floor0, have_factors, symmetric):
        fun = lambda z: prob.residual(z, z0, frame, t_s, p)  # noqa: E731
        jac = jax.jacfwd(fun)
        # a mirror-symmetric scene: every iterate is made symmetric (the mean of it and
        # its mirror image), or round-off grows along a near-critical odd mode and Newton
        # slides onto a skewed branch that a run of the scene never reaches
        sym = lambda z: jnp.where(symmetric, 0.5 * (z + prob.mirror(z, frame)), z)  # noqa: E731
        z0 = sym(z0)

        def refresh(z):
            J = jac(z)
            # the residual's own rounding error, eps |J| |z|: nothing converges below it
            floor = jnp.finfo(z.dtype).eps * jnp.max(jnp.sum(jnp.abs(J), axis=1)) \
                * jnp.max(jnp.abs(z))
            return (*lu_factor(J), floor)

        def step(carry):
            z, k, r, _, lu, piv, floor, stale, stall = carry
            lu, piv, floor = jax.lax.cond(stale, lambda: refresh(z), lambda: (lu, piv, floor))
            dz = -lu_solve((lu, piv), r)
            dz = jax.lax.cond(jnp.all(jnp.isfinite(dz)), lambda: dz,
                              lambda: jnp.linalg.lstsq(jac(z), -r)[0])
            big = jnp.max(jnp.abs(dz))
            # at most half a radius (or quaternion component) per step
            z_new = sym(z + jnp.minimum(1.0, 0.5 / big) * dz)
            r_new = fun(z_new)
            res, res_new = jnp.max(jnp.abs(r)), jnp.max(jnp.abs(r_new))
            take = stale | (res_new < res)
            # a fresh Newton step that gains less than 10% below the rounding-error bound:
            # at the round-off floor
            stall = jnp.where(stale & (res_new > 0.9 * res) & (res < floor), stall + 1, stall)
            return (jnp.where(take, z_new, z), k + 1, jnp.where(take, r_new, r),
                    jnp.where(take, big, 1e30), lu, piv, floor, ~(res_new < 0.25 * res),
                    stall)

        def more(carry):
            _, k, r, big, _, _, _, _, stall = carry
            res = jnp.max(jnp.abs(r))
            # stop on a small residual (no Jacobian spent to confirm it), or at the
            # round-off floor: a small step, or fresh steps that no longer gain
            return ((k < MAX_ITERATIONS) & jnp.isfinite(res) & (res > RESIDUAL_TARGET)
                    & (big > STEP_TOLERANCE) & (stall < 2))

        carry = (z0, 0, fun(z0), jnp.asarray(1e30), lu0, piv0, floor0, ~have_factors, 0)
        z, k, r, _, lu, piv, floor, _, _ = jax.lax.while_loop(more, step, carry)
        return z, k, jnp.max(jnp.abs(r)), (lu, piv, floor)

    return jax.jit(run)


@functools.lru_cache(maxsize=16)
def _comoving_jacobian(prob: _Problem):
    """Jitted dense Jacobian of the co-moving field in the state, (rows x W)^2 scaled:
    block tridiagonal like the integrator's (neighbouring rows couple only to
    neighbours), so 3 W forward products give it instead of (N+1) W."""
    import jax
    import jax.numpy as jnp

    from .integrate import tridiagonal_blocks, tridiagonal_seeds

    nb, w = prob.n + 1, prob.width

    def jac(z, p, frame, t_s):
        y = prob.state(z, frame)
        field = lambda yy: prob.comoving_field(yy, z, frame, t_s, p)  # noqa: E731
        products = jax.vmap(lambda s: jax.jvp(field, (y,), (s,))[1])(tridiagonal_seeds(nb, w))
        D, L, U = tridiagonal_blocks(products, nb, w)
        i = jnp.arange(nb)
        J = jnp.zeros((nb, w, nb, w)).at[i, :, i, :].set(D)
        J = J.at[i[1:], :, i[:-1], :].set(L[1:]).at[i[:-1], :, i[1:], :].set(U[:-1])
        return J.reshape(nb * w, nb * w)

    return jax.jit(jac)


def _stability(prob: _Problem, z, p, frame, t_s, mirror: bool, moot: float = math.inf):
    """Largest real parts (scaled units) of the co-moving linearisation's eigenvalues,
    over the modes whose eigenvalue is not zero (the symmetries: the in-plane shifts,
    the spin phase, and a turn about the normal where the loading allows it):
    (over the modes a run can excite, over the mirror-antisymmetric modes). With
    `mirror` (the scene is symmetric under x -> -x, see _mirror_symmetric) a run from
    rest stays symmetric, so a mode antisymmetric under the mirror (its node
    displacements odd, e.g. an axial drift of the whole rod) grows from round-off only;
    otherwise every mode counts as excitable (second value -inf). Where no mode grows
    faster than `moot` the split is not made (it decides nothing; the eigenvectors cost
    as much again): (largest over all modes, nan)."""
    import jax.numpy as jnp

    from .rod import LAG, Q, W, X

    N, Wd = prob.n, prob.width
    J = np.asarray(_comoving_jacobian(prob)(jnp.asarray(z), p, frame, t_s))
    # the last row's element columns are padding (no element N)
    keep = np.ones((N + 1, Wd), bool)
    for cols in (Q, W) + ((LAG,) if prob.has_lag else ()):
        keep[N, cols] = False
    idx = np.flatnonzero(keep.ravel())
    Jr = J[np.ix_(idx, idx)]
    lam = np.linalg.eigvals(Jr)
    zero = max(ZERO_EIGENVALUE, 1e-13 * float(np.max(np.abs(lam))))
    moving = np.abs(lam) > zero
    growth = float(lam.real[moving].max()) if moving.any() else 0.0
    if not mirror or growth <= 0:
        return growth, -math.inf
    if growth < moot:
        return growth, math.nan
    lam, vec = np.linalg.eig(Jr)
    moving = np.abs(lam) > zero
    full = np.zeros(((N + 1) * Wd, len(lam)), complex)
    full[idx] = vec
    dx = full.reshape(N + 1, Wd, -1)[:, X]  # (N+1, 3, modes) node displacements
    mirrored = mirror_nodes(dx, np.asarray(frame[0]))
    norm = np.sum(np.abs(dx)**2, axis=(0, 1))
    parity = np.real(np.sum(np.conj(dx) * mirrored, axis=(0, 1))) / np.maximum(norm, 1e-300)
    # odd: a clear antisymmetric node part (a mode without one counts as excitable)
    odd = (parity < -0.5) & (norm > 1e-12 * np.sum(np.abs(vec)**2, axis=0))
    excitable = moving & ~odd
    grow = lambda sel: float(lam.real[sel].max()) if sel.any() else -math.inf  # noqa: E731
    return grow(excitable), grow(moving & odd)


def mirror_nodes(x, ex, centre=0.0):
    """Node vectors x (N+1, 3, ...) reflected in the plane normal to ex through
    `centre` (along ex), the rod reversed: node i takes node N-i's mirror image. Works
    on numpy and JAX arrays (positions, or perturbations with trailing mode axes)."""
    xr = x[::-1]
    along = (ex[None, :, None] * xr.reshape(xr.shape[0], 3, -1)).sum(axis=1)  # (N+1, m)
    shift = (2.0 * (along - centre))[:, None, :] * ex[None, :, None]
    return (xr.reshape(xr.shape[0], 3, -1) - shift).reshape(xr.shape)


def _mirror_defect(x, frame) -> float:
    """Largest distance (m) between the nodes x (N+1, 3) and their mirror image (x -> -x
    along the ground's e_x, the rod reversed), up to a shift along e_x."""
    d = mirror_nodes(x, np.asarray(frame[0])) - x
    return float(np.max(np.linalg.norm(d - d.mean(axis=0), axis=1)))


def _mirror_symmetric(p, frame) -> bool:
    """Whether the loading is symmetric under the mirror x -> -x (ground e_x, the rod's
    initial axis) with the rod reversed: every source direction, gravity and push
    normal to e_x, every mask the same read from either end. The straight rod at rest
    is symmetric, so a run of such a scene stays symmetric (to round-off)."""
    ex = np.asarray(frame[0])
    tol = 1e-12
    return bool(np.all(np.abs(np.asarray(p.src_direction) @ ex) < tol)
                and abs(float(np.asarray(p.gravity) @ ex)) < tol * 10.0
                and np.all(np.abs(np.asarray(p.push_accel) @ ex) < tol)
                and np.allclose(np.asarray(p.src_lit), np.asarray(p.src_lit)[:, ::-1],
                                atol=1e-12))


def _continue_from_rest(solve, z0, p):
    """Follow the equilibrium from the straight rod at rest, with no stimulus and the
    ground level (an exact equilibrium), to the scene: first the stimulus amplitude is
    raised to the scene's, then gravity is turned to the incline's (a straight rod on
    an incline has no steady state: it rolls down ever faster).
    Returns (z, total iterations, residual, converged)."""
    import equinox as eqx
    import jax.numpy as jnp

    amplitude, g = p.src_amplitude, p.gravity
    level = -jnp.linalg.norm(g) * p.normal

    def scene_at(f_amp, f_tilt):
        tilt = (1.0 - f_tilt) * level + f_tilt * g
        tilt = jnp.linalg.norm(g) * tilt / jnp.maximum(jnp.linalg.norm(tilt), 1e-300)
        return eqx.tree_at(lambda q: (q.src_amplitude, q.gravity), p,
                           (amplitude * f_amp, tilt))

    z, k, res, ok = solve(z0, scene_at(0.0, 0.0))
    z, k1, res, ok = _follow(solve, z, lambda f: scene_at(f, 0.0)) if ok else (z, 0, res, ok)
    k += k1
    if ok and float(jnp.linalg.norm(g - level)) > 0:
        z, k1, res, ok = _follow(solve, z, lambda f: scene_at(1.0, f))
        k += k1
    return z, k, res, ok


def _follow(solve, z, params_at):
    """Continuation in f from 0 (z solves params_at(0)) to 1, doubling the step after a
    success and halving it after a failure. Returns (z, iterations, residual, converged)."""
    f, step, k_total, res = 0.0, 0.25, 0, 0.0
    while f < 1.0:
        f_try = min(1.0, f + step)
        z_try, k, res_try, ok = solve(z, params_at(f_try))
        k_total += k
        if ok:
            z, f, res = z_try, f_try, res_try
            step = min(2 * step, 0.5)
        else:
            step /= 2
            if step < 1.0 / 256:
                return z_try, k_total, res_try, False
    return z, k_total, res, True


def _guess_vector(guess, prob: _Problem, p, scene: Scene):
    import jax.numpy as jnp

    from . import rod
    from .rod import V, W

    if isinstance(guess, SteadyRolling):
        g = guess.scene.rod_model.n_elements, guess.scene.rod.response_time > 0
        if g != (prob.n, prob.has_lag) or guess.z is None:
            raise SceneError(f"solve_steady: the guess has {g[0]} elements"
                             f"{' and a response time' if g[1] else ''}; {scene.name!r} "
                             f"needs {prob.n}{' and a response time' if prob.has_lag else ''}")
        return jnp.asarray(guess.z)
    from .simulation import RodResult

    if isinstance(guess, RodResult):
        y = jnp.asarray(guess.states()[-1])
        if y.shape != (prob.n + 1, prob.width):
            raise SceneError(f"solve_steady: the guess's states are {y.shape}, "
                             f"{scene.name!r} needs {(prob.n + 1, prob.width)}")
        ys = rod.to_scaled(y, p)
        ex, ey, _ = (np.array(v) for v in ground_frame(scene.ground))
        v = np.asarray(ys[:, V]).mean(axis=0)
        return prob.pack(ys, [v @ ex, v @ ey], float(np.asarray(ys[:prob.n, W])[:, 2].mean()))
    raise SceneError(f"solve_steady: guess must be a SteadyRolling or a RodResult, "
                     f"not {type(guess).__name__}")


def _measures(s: SteadyRolling, p) -> dict:
    """The steady figures, named as in measures.rolling_measures (p: the scene's
    rod.RodParams)."""
    from .measures import (circle_radius, curvature_radius_3d, feet, ground_coordinates,
                           lift, rolling_per_turn)
    from .simulation import ground_load_at

    scene = s.scene
    g = ground_coordinates(s.velocity, scene)
    speed = float(np.linalg.norm(g))
    x = s.state[:, :3]
    load = ground_load_at(scene, np.array([steady_time(scene)]), s.state[None], p)[0]
    return {
        "steady_velocity": speed,
        "steady_velocity_vector": g.tolist(),
        "rolling_direction_angle": math.atan2(g[1], g[0]),
        "spin_rate": s.spin_rate,
        "radius_of_curvature": curvature_radius_3d(x),
        "ground_radius_of_curvature": circle_radius(ground_coordinates(x, scene)),
        "lift": lift(x, scene),
        "rolling_per_turn": rolling_per_turn(speed, s.spin_rate),
        **feet(x, load, g, scene),
        "growth_rate": s.growth_rate,
        # the slowest excitable mode's decay time: nylon's 6 s is longer than its 3 s
        # run, whose 'steady' 1.393 mm/s is then 4% above the settled 1.338
        "settling_time": -1.0 / s.growth_rate if s.growth_rate < 0 else math.inf,
    }
