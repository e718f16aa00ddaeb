"""Run a scene with the rod model: `simulate(scene) -> RodResult`.

The run is integrated in chunks of a few output intervals (one compiled function for
all chunks): between chunks it reports progress, checks for blow-up (NaN/inf, a failed
step controller, runaway kinetic energy) and for a steady rolling velocity, and stops
early once that is reached. A failed run keeps every state recorded before the failure.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .scene import Scene

__all__ = ["RodResult", "simulate", "SimulationError"]


class SimulationError(RuntimeError):
    """A run that blew up or could not continue; `.result` holds the good part."""

    def __init__(self, message: str, result: "RodResult"):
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
    status: str = "completed"  # completed | steady | failed
    message: str = ""
    compile_time: float = 0.0
    run_time: float = 0.0
    steps: int = 0
    rejected_steps: int = 0
    measures: dict = field(default_factory=dict)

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
            **self.measures,
        }


def simulate(scene: Scene, progress: bool = False) -> RodResult:
    """Integrate `scene` with the rod model. Raises SimulationError on blow-up (with the
    trajectory up to the last good state attached)."""
    import jax
    import jax.numpy as jnp

    from . import rod
    from .integrate import describe_failure, make_chunk
    from .measures import rolling_measures, steady_change

    p = rod.make_params(scene)
    y = rod.initial_state(scene, p)
    T = float(p.t_scale)
    run = scene.run
    dt_out = run.output_interval
    chunk_time = max(dt_out, min(run.duration / 20, run.steady_window / 2))
    n_out = max(1, int(round(chunk_time / dt_out)))
    n_chunks = int(math.ceil(run.duration / (n_out * dt_out) - 1e-9))
    jump_ts = sorted({t / T for src in scene.stimulus for t, _ in src.schedule if t > 0}
                     | {t / T for pu in scene.push for t in (pu.start, pu.start + pu.duration)})
    m = scene.rod_model
    chunk = make_chunk(rod.vector_field, m.integrator, p.n + 1, p.width, m.rtol, m.atol,
                       len(jump_ts), n_out)
    jumps = jnp.asarray(jump_ts if jump_ts else [0.0])
    e_ref = _energy_scale(scene)

    scales = np.asarray(rod.to_si(jnp.ones((1, p.width)), p))
    node_mass, inertia = np.asarray(p.node_mass), np.asarray(p.body_inertia)
    ts, ys_all = [0.0], [np.asarray(y) * scales]
    status, message = "completed", ""
    steps = rejected = 0
    compile_time = 0.0
    t0_wall = time.perf_counter()
    bar = _progress(progress, run.duration)
    dt0 = 1e-3 * chunk_time / T
    for k in range(n_chunks):
        t0 = k * n_out * dt_out
        c0 = time.perf_counter()
        ys, ok, ns, nr = chunk(t0 / T, dt_out / T, y, dt0, p, jumps)
        ys = np.asarray(ys)
        if k == 0:
            compile_time = time.perf_counter() - c0  # includes the first chunk's run
        steps += int(ns)
        rejected += int(nr)
        ys = ys * scales  # to SI, on the host
        finite = np.all(np.isfinite(ys), axis=(1, 2))
        good = int(np.argmin(finite)) if not finite.all() else len(finite)
        ke = _kinetic(ys[:good], node_mass, inertia, p.n)
        runaway = np.nonzero(ke > 100.0 * e_ref)[0]
        if len(runaway):
            good = int(runaway[0])
        for i in range(good):
            ts.append(t0 + (i + 1) * dt_out)
            ys_all.append(ys[i])
        if good < len(ys) or not bool(ok):
            status = "failed"
            reason = ("the kinetic energy ran away (more than 100x the scene's energy scale)"
                      if len(runaway) else describe_failure(ok, bool(finite.all())))
            message = f"stopped at t = {ts[-1]:.4g} s: {reason}"
            break
        y = jnp.asarray(ys[-1] / scales)
        if bar:
            bar.update(min(run.duration, ts[-1]) - bar.n)
        if run.stop_when_steady:
            tt, cl = np.array(ts), np.array(ys_all)[:, :, :3]
            if steady_change(tt, cl, scene) < run.steady_tolerance:
                status, message = "steady", f"velocity steady at t = {ts[-1]:.4g} s"
                break
    if bar:
        bar.close()
    run_time = time.perf_counter() - t0_wall - compile_time
    Y = np.array(ys_all)
    t = np.array(ts)
    keep = t <= run.duration + 1e-9 * run.duration
    t, Y = t[keep], Y[keep]
    N = p.n
    res = RodResult(scene=scene, t=t, x=Y[:, :, 0:3], v=Y[:, :, 3:6], q=Y[:, :N, 6:10], omega=Y[:, :N, 10:13],
                    status=status, message=message, compile_time=compile_time,
                    run_time=run_time, steps=steps, rejected_steps=rejected)
    if len(t) >= 2:
        res.measures = rolling_measures(t, res.x, scene, spin=res.spin)
    if status == "failed":
        raise SimulationError(f"{scene.name}: {message}", res)
    return res


def _kinetic(ys, node_mass, inertia, n):
    """Kinetic energy (J) of SI states ys (k, N+1, W)."""
    v, w = ys[:, :, 3:6], ys[:, :n, 10:13]
    return 0.5 * (np.einsum("i,kij->k", node_mass, v**2) + np.einsum("j,kij->k", inertia, w**2))


def _energy_scale(scene: Scene) -> float:
    """Largest energy the scene can plausibly hold (J): weight over the length plus the
    bending energy of the strongest eigen-curvature; a kinetic energy 100x this is a
    blow-up, not physics."""
    r = scene.rod
    g_eff = max(scene.ground.gravity, 1.0)
    amp = max([abs(s.amplitude) for s in scene.stimulus], default=0.0)
    bend = r.youngs_modulus * r.second_moment * (amp / r.radius) ** 2 * r.length
    push = sum(0.5 * r.mass * float(np.dot(pu.delta_v, pu.delta_v)) for pu in scene.push)
    return r.mass * g_eff * r.length + bend + push


def _progress(enabled: bool, total: float):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="sim s", bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} "
                "sim s [{elapsed}<{remaining}]")


def replace_scene(result: RodResult, **kw) -> RodResult:
    return dataclasses.replace(result, **kw)
