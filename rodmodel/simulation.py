"""Run a scene with the rod model: `simulate(scene) -> RodResult`.

The run is integrated in chunks of a few output intervals (one compiled function for
all chunks): between chunks it reports progress, checks for blow-up (NaN/inf, a failed
step controller, runaway kinetic energy) and for a steady rolling velocity, and stops
early once that is reached. A failed run keeps every state recorded before the failure.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, fields

import numpy as np

from .scene import Scene, SceneError

__all__ = ["RodResult", "simulate", "SimulationError"]


class SimulationError(RuntimeError):
    """A run that blew up or could not continue; `.result` holds the good part
    (a RodResult, or a Fem3dResult for fem3d's subclass)."""

    def __init__(self, message: str, result):
        super().__init__(message)
        self.result = result


@dataclass
class RodResult:
    scene: Scene
    t: np.ndarray  # (n,) s
    x: np.ndarray  # (n, N+1, 3) node positions, m
    v: np.ndarray  # (n, N+1, 3) node velocities, m/s
    q: np.ndarray  # (n, N, 4) element quaternions
    omega: np.ndarray  # (n, N, 3) body angular velocities, rad/s
    lag: np.ndarray | None = None  # (n, N, 3) lagged eigenstrain [kappa*_1, kappa*_2
    #                                 (1/m, body), mean eps*] when the scene has tau_r
    status: str = "completed"  # completed | steady | failed
    message: str = ""
    compile_time: float = 0.0
    run_time: float = 0.0
    steps: int = 0
    rejected_steps: int = 0
    measures: dict = field(default_factory=dict)
    # the power budget and energies at the end of every accepted step of a single run
    # (rod.budget_record): "t" (m,) s and rod.POWER_KEYS (W), rod.ENERGY_KEYS (J);
    # None for a batch's members (maps) and runs with budget=False, whose budget is
    # taken at the records if asked for
    budget: dict | None = None

    def trajectory_arrays(self) -> dict:
        arrays = dict(t=self.t, x=self.x, v=self.v, q=self.q, omega=self.omega)
        if self.lag is not None:
            arrays["eigenstrain_lag"] = self.lag
        if self.budget is not None:
            arrays.update({f"budget_{k}": v for k, v in self.budget.items()})
        return arrays

    def states(self) -> np.ndarray:
        """(n, N+1, W) the recorded states in the rod model's SI layout (rod.X, V, ...)."""
        pad = lambda a: np.pad(a, ((0, 0), (0, 1), (0, 0)))  # noqa: E731
        cols = [self.x, self.v, pad(self.q), pad(self.omega)]
        if self.lag is not None:
            cols.append(pad(self.lag))
        return np.concatenate(cols, axis=2)

    @property
    def budget_t(self) -> np.ndarray:
        """(m,) s: the times of `power` and `energy`: the ends of the steps of a single
        run, the records of a batch's member."""
        return self.budget["t"] if self.budget is not None else self.t

    def power(self) -> dict:
        """The power budget (rod.budget) at `budget_t`, (m,) arrays, W: stimulus
        (the drive), viscous (>= 0, lost), contact (friction and impacts) and push;
        their sum (viscous counted negative) is d(energy)/dt. Exact for a single run,
        taken at the steps' own states; members of a batch (maps) take it at the
        records, the solver's interpolant, on which the viscous power reads high
        (light-angle: +12%)."""
        from . import rod

        return {k: v for k, v in self._budget().items() if k in rod.POWER_KEYS}

    def energy(self) -> dict:
        """Kinetic, elastic (w.r.t. the current eigenstrain) and gravitational energy at
        `budget_t`, (m,) arrays, J."""
        from . import rod

        return {k: v for k, v in self._budget().items() if k in rod.ENERGY_KEYS}

    def _budget(self) -> dict:
        if self.budget is not None:
            return self.budget
        if self.__dict__.get("_at_records") is None or len(self._at_records["t"]) != len(self.t):
            self._at_records = budget_at(self.scene, self.t, self.states())
        return self._at_records

    @property
    def spin(self) -> np.ndarray:
        """(n,) mean angular velocity about the rod axis, rad/s."""
        return self.omega[:, :, 2].mean(axis=1)

    def summary(self) -> dict:
        from . import __version__

        return {
            "model": "rodmodel",
            "version": __version__,
            "scene": self.scene.name,
            "status": self.status,
            "message": self.message,
            "simulated_time": float(self.t[-1] - self.t[0]) if len(self.t) else 0.0,
            "compile_time_s": self.compile_time,
            "run_time_s": self.run_time,
            "steps": self.steps,
            "rejected_steps": self.rejected_steps,
            "n_elements": self.scene.rod_model.n_elements,
            "integrator": self.scene.rod_model.integrator,
            "newton": self.scene.rod_model.newton,
            **self.measures,
            "power_W": self.mean_power(),
        }

    def mean_power(self) -> dict:
        """The power budget (W) averaged over the last steady window: what drives the
        rolling (stimulus) and where it goes (viscous, contact: friction and impacts)."""
        from .measures import window_mean

        if len(self.t) < 2:
            return {}
        return window_mean(self.budget_t, self.power(), self.scene.run.steady_window)


def budget_at(scene: Scene, t: np.ndarray, states: np.ndarray) -> dict:
    """rod.budget_record of SI states (n, N+1, W) at times t (n,) s: a dict of (n,)
    arrays, "t" and rod.POWER_KEYS + rod.ENERGY_KEYS."""
    import jax.numpy as jnp

    from . import rod

    p = rod.make_params(scene)
    out = np.asarray(_over_records(_si_budget_record)(jnp.asarray(t), jnp.asarray(states), p))
    return rod.budget_of_records(np.asarray(t), out)


def ground_load_at(scene: Scene, t: np.ndarray, states: np.ndarray,
                   params=None) -> np.ndarray:
    """rod.ground_load of SI states (n, N+1, W) at times t (n,) s: (n, N+1) N.
    ``params``: the scene's rod.RodParams where the caller has them (default: made).
    They go in one per record, as a batch's members' do in `simulate_batch`, so that a
    steady solve and a single run of one structure share one compile."""
    import jax
    import jax.numpy as jnp

    from . import rod

    p = rod.make_params(scene) if params is None else params
    n = len(t)
    P = jax.tree.map(lambda a: jnp.stack([a] * n), p)
    return np.asarray(_ground_loads()(jnp.asarray(t), jnp.asarray(states), P))


def _ground_loads():
    """rod.ground_load over records, one parameter set per record (stacked)."""
    from . import rod

    return _over_records(rod.ground_load, 0)


def _si_budget_record(t, y, p):
    from . import rod

    return rod.budget_record(t / p.t_scale, rod.to_scaled(y, p), p)


@functools.cache
def _over_records(fn, params_axis=None):
    """fn(t, y, p) of one SI record, over records (t (n,), states (n, N+1, W)), jitted
    once per fn: the parameters are an argument (params_axis None: one scene's; 0: a
    batch's stacked, one per record), so scenes of one structure share the compile."""
    import jax

    return jax.jit(jax.vmap(fn, in_axes=(0, 0, params_axis)))


def simulate(scene: Scene, progress: bool = False, initial=None,
             budget: bool = True) -> RodResult:
    """Integrate `scene` with the rod model. Raises SimulationError on blow-up (with the
    trajectory up to the last good state attached). ``initial``: the state at t = 0,
    (N+1, W) SI in the rod model's layout (RodResult.states()[k], SteadyRolling.state);
    default: the straight rod at rest on the ground. ``budget``: take the power budget
    and the energies at the end of every step (RodResult.budget); False leaves them out
    of the integration, for runs that need only the motion: it saves ~7 s of the first
    compile of each scene structure (the budget inside the solver's loop; 20 elements),
    and `power()` is then taken at the records, where the viscous power reads high."""
    res = simulate_batch([scene], progress=progress,
                         initial=None if initial is None else [initial],
                         budget_at_steps=budget)[0]
    if res.status == "failed":
        raise SimulationError(f"{scene.name}: {res.message}", res)
    return res


def simulate_batch(scenes: list[Scene], progress: bool = False,
                   land_on_outputs: bool = False, initial=None,
                   budget_at_steps: bool | None = None) -> list[RodResult]:
    """Integrate several scenes of the same structure at once (jax.vmap over the
    parameters): same element count, same kinds and numbers of sources and pushes, same
    run settings; the values (sizes, moduli, angles, amplitudes, times...) may differ.
    Failed members are returned with status "failed" and their good part, not raised.
    ``land_on_outputs``: the steps end on the output times, so that the records are the
    steps' own states (default: the steps are free of them, and the records are the
    solver's cubic interpolant, to the step tolerance).
    ``initial``: one SI start state (N+1, W) per scene (see `simulate`).
    ``budget_at_steps``: take the power budget and the energies at the end of every
    step (RodResult.budget); default: for a single scene. Maps leave it out (their
    members' budgets, if asked for, are taken at the records).
    """
    import jax
    import jax.numpy as jnp

    from . import rod
    from .integrate import describe_failure, make_chunk
    from .measures import (energy_scale, loading_events, progress_note, rolling_measures,
                           steady_change)

    params = [rod.make_params(s) for s in scenes]
    _check_same_structure(scenes, params)
    p0, s0 = params[0], scenes[0]
    B = len(scenes)
    P = jax.tree.map(lambda *a: jnp.stack(a), *params)
    if initial is None:
        Y = jnp.stack([rod.initial_state(s, p) for s, p in zip(scenes, params)])
    elif len(initial) != B:
        raise SceneError(f"simulate_batch: {len(initial)} initial states for {B} scenes")
    else:
        Y = jnp.stack([rod.to_scaled(jnp.asarray(_start_state(y, s, p)), p)
                       for y, s, p in zip(initial, scenes, params)])
    T = np.array([float(p.t_scale) for p in params])
    run = s0.run
    dt_out = run.output_interval
    chunk_time = max(dt_out, min(run.duration / 20, run.steady_window / 2))
    n_out = max(1, int(round(chunk_time / dt_out)))
    n_chunks = int(math.ceil(run.duration / (n_out * dt_out) - 1e-9))
    # the step control stops where a schedule or push changes slope
    jump_ts = [loading_events(s) for s in scenes]
    n_jumps = len(jump_ts[0])
    jumps = jnp.asarray([[t / Tb for t in j] or [0.0] for j, Tb in zip(jump_ts, T)])
    m = s0.rod_model
    at_steps = B == 1 if budget_at_steps is None else budget_at_steps
    chunk = _batched_chunk(make_chunk(rod.vector_field, m.integrator, p0.n + 1, p0.width,
                                      m.rtol, m.atol, n_jumps, n_out, newton=m.newton,
                                      land_on_outputs=land_on_outputs,
                                      kinematics=(rod.KINEMATIC_COLUMNS, rod.kinematic_rates),
                                      symmetry=rod.spin_generator,
                                      step_record=rod.budget_record if at_steps else None))
    scales = np.stack([np.asarray(rod.to_si(jnp.ones((1, p.width)), p))[0] for p in params])
    e_ref = np.array([energy_scale(s) for s in scenes])

    ts = [0.0]
    traj = [np.asarray(Y) * scales[:, None, :]]  # each (B, N+1, W), SI
    budget = [[] if at_steps else None for _ in scenes]  # per member: dicts of (k,) arrays
    budget_end = np.full(B, -np.inf)  # the time of each member's last step record
    status = ["completed"] * B
    message = [""] * B
    stop = np.full(B, -1)  # index of the last good record of members that stopped
    steps = np.zeros(B, int)
    rejected = np.zeros(B, int)
    compile_time = 0.0
    t0_wall = time.perf_counter()
    bar = _progress(progress, run.duration)
    dt0 = jnp.asarray(1e-3 * chunk_time / T)
    for k in range(n_chunks):
        t0 = k * n_out * dt_out
        c0 = time.perf_counter()
        ys, ok, ns, nr, records = chunk(jnp.asarray(t0 / T), jnp.asarray(dt_out / T), Y, dt0,
                                        P, jumps)
        ys, ok = np.asarray(ys), np.asarray(ok)
        if k == 0:
            compile_time = time.perf_counter() - c0  # includes the first chunk's run
        active = stop < 0
        steps += np.where(active, np.asarray(ns), 0)
        rejected += np.where(active, np.asarray(nr), 0)
        ys = ys * scales[:, None, None, :]  # (B, n_out, N+1, W) in SI, on the host
        for i in range(n_out):
            ts.append(t0 + (i + 1) * dt_out)
            traj.append(ys[:, i])
        n_rec = len(ts)
        for b in np.nonzero(active)[0]:
            finite = np.all(np.isfinite(ys[b]), axis=(1, 2))
            good = int(np.argmin(finite)) if not finite.all() else n_out
            ke = _kinetic(ys[b, :good], np.asarray(params[b].node_mass),
                          np.asarray(params[b].body_inertia), p0.n)
            runaway = np.nonzero(ke > 100.0 * e_ref[b])[0]
            if len(runaway):
                good = int(runaway[0])
            if good < n_out or not ok[b]:
                stop[b] = n_rec - 1 - (n_out - good)
                reason = ("the kinetic energy ran away (more than 100x the scene's energy "
                          "scale)" if len(runaway) else describe_failure(ok[b], finite.all()))
                status[b] = "failed"
                message[b] = f"stopped at t = {ts[stop[b]]:.4g} s: {reason}"
            elif run.stop_when_steady:
                cl = np.array([r[b, :, :3] for r in traj])
                if steady_change(np.array(ts), cl, scenes[b]) < run.steady_tolerance:
                    stop[b] = n_rec - 1
                    status[b], message[b] = "steady", f"velocity steady at t = {ts[-1]:.4g} s"
            if at_steps:  # the finite steps up to the last good record
                t_steps, vals = np.asarray(records[0][b]) * T[b], np.asarray(records[1][b])
                # a chunk's start (its first record) is the previous chunk's last step
                done = (np.isfinite(t_steps) & np.all(np.isfinite(vals), axis=1)
                        & (t_steps > budget_end[b] + 1e-9 * dt_out))
                if stop[b] >= 0:
                    done &= t_steps <= ts[stop[b]] * (1 + 1e-12)
                budget[b].append(rod.budget_of_records(t_steps[done], vals[done]))
                budget_end[b] = t_steps[done][-1] if done.any() else budget_end[b]
        if bar:
            if B == 1:  # a batch's members roll at their own speeds
                bar.set_postfix_str(progress_note(ts, [r[0, :, :3] for r in traj], scenes[0]),
                                    refresh=False)
            bar.update(min(run.duration, ts[-1]) - bar.n)
        if np.all(stop >= 0):
            break
        # a failed member restarts each chunk from its last good state (its results are
        # already cut there); finite input keeps the batch's solver healthy
        Y = jnp.asarray(np.where(np.isfinite(ys[:, -1]), ys[:, -1], traj[0])
                        / scales[:, None, :])
        # the next chunk starts at this chunk's mean accepted step, not from a tiny
        # step that the controller would have to grow again (half the steps of a
        # steadily rolling run went into that ramp)
        accepted = np.maximum(np.asarray(ns) - np.asarray(nr), 1)
        dt0 = jnp.asarray(np.where(ok, n_out * dt_out / T / accepted, 1e-3 * chunk_time / T))
    if bar:
        bar.close()
    run_time = time.perf_counter() - t0_wall - compile_time
    t_all = np.array(ts)
    Y_all = np.stack(traj, axis=1)  # (B, n, N+1, W)
    N = p0.n
    in_run = [(np.arange(len(t_all)) <= (stop[b] if stop[b] >= 0 else len(t_all) - 1))
              & (t_all <= run.duration * (1 + 1e-9)) for b in range(B)]
    last = [int(np.nonzero(k)[0][-1]) for k in in_run]
    # where each member stands at its last record (measures.feet), one call for the batch
    loads = np.asarray(_ground_loads()(jnp.asarray(t_all[last]),
                                       jnp.asarray(Y_all[np.arange(B), last]), P))
    results = []
    for b, scene in enumerate(scenes):
        t, Yb = t_all[in_run[b]], Y_all[b, in_run[b]]
        res = RodResult(scene=scene, t=t, x=Yb[:, :, 0:3], v=Yb[:, :, 3:6],
                        q=Yb[:, :N, 6:10], omega=Yb[:, :N, 10:13],
                        lag=Yb[:, :N, 13:16] if p0.has_lag else None, status=status[b],
                        message=message[b], compile_time=compile_time, run_time=run_time,
                        steps=int(steps[b]), rejected_steps=int(rejected[b]))
        if budget[b] is not None:
            joined = {k: np.concatenate([part[k] for part in budget[b]]) for k in budget[b][0]}
            kept = joined["t"] <= t[-1] * (1 + 1e-12)
            res.budget = {k: v[kept] for k, v in joined.items()}
        if len(t) >= 2:
            res.measures = rolling_measures(t, res.x, scene, spin=res.spin,
                                            ground_load=loads[b])
        results.append(res)
    return results


@functools.lru_cache(maxsize=32)
def _batched_chunk(chunk):
    import jax

    return jax.jit(jax.vmap(chunk, in_axes=(0, 0, 0, 0, 0, 0)))


def _check_same_structure(scenes, params) -> None:
    from .measures import loading_events

    ref_scene, ref = scenes[0], params[0]
    static = [f.name for f in fields(ref) if f.metadata.get("static")]
    for s, p in zip(scenes[1:], params[1:]):
        for name in static:
            if getattr(p, name) != getattr(ref, name):
                raise SceneError(f"scenes {ref_scene.name!r} and {s.name!r} differ in "
                                 f"structure ({name}); a batch needs the same structure")
        if s.run != ref_scene.run or s.rod_model.integrator != ref_scene.rod_model.integrator \
                or s.rod_model.newton != ref_scene.rod_model.newton \
                or (s.rod_model.rtol, s.rod_model.atol) != (ref_scene.rod_model.rtol,
                                                            ref_scene.rod_model.atol):
            raise SceneError(f"scenes {ref_scene.name!r} and {s.name!r} differ in run or "
                             "integrator settings; a batch needs the same")
        if len(loading_events(s)) != len(loading_events(ref_scene)):
            raise SceneError(f"scenes {ref_scene.name!r} and {s.name!r} have different "
                             "numbers of schedule points; a batch needs the same")


def _start_state(y, scene: Scene, p) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if y.shape != (p.n + 1, p.width):
        raise SceneError(f"{scene.name}: initial state of shape {y.shape}; this scene needs "
                         f"{(p.n + 1, p.width)} (rod_model.n_elements + 1 rows, "
                         f"{p.width} columns: x, v, q, omega{', lag' if p.has_lag else ''})")
    if not np.all(np.isfinite(y)):
        raise SceneError(f"{scene.name}: the initial state is not finite")
    return y


def _kinetic(ys, node_mass, inertia, n):
    """Kinetic energy (J) of SI states ys (k, N+1, W)."""
    v, w = ys[:, :, 3:6], ys[:, :n, 10:13]
    return 0.5 * (np.einsum("i,kij->k", node_mass, v**2) + np.einsum("j,kij->k", inertia, w**2))


def _progress(enabled: bool, total: float):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="sim s", bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} "
                "sim s [{elapsed}<{remaining}{postfix}]")
