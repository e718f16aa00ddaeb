"""Reproduce the numbers quoted for fem3d: ``python -m fem3d.benchmarks [WHAT]``.

* ``locking``: tip deflection of the clamped 13 mm x 0.29 mm rod under
  gravity over beam theory (Euler-Bernoulli + Timoshenko shear, with the
  discrete polygonal section's A and I), for the element variants and mesh
  aspect ratios;
* ``timing``: residual + tangent assembly and linear solve on a 4,968-hex mesh;
* ``one-turn [--mesh PRESET] [--scene NAME]``: the light-angle scene (60 deg)
  from rest until the rod has turned once about its axis (the integrated spin
  reaches 2 pi): wall time, steps, Newton iterations, time per iteration and
  per step, where the time goes, peak memory.
"""
from __future__ import annotations

import math
import time

import numpy as np

from . import kernels as kn
from .mesh import MeshResolution, cylinder_mesh
from .static import ElasticModel, clamped_dofs, linear_solve

L, R, E, RHO, G = 13e-3, 0.29e-3, 10e6, 1100.0, 9.81


def cantilever_ratio(resolution, nu: float, fbar: bool = True) -> float:
    """FE tip deflection / beam theory for the clamped rod under gravity."""
    mesh = cylinder_mesh(L, R, resolution)
    model = ElasticModel(mesh, kn.material(E, nu), fbar=fbar)
    sol = model.solve(clamped_dofs(mesh, "left"), kn.gravity_load(mesh, RHO, [0, 0, -G]))
    tip = np.unique(mesh.facets[:, mesh.boundaries["right"]])
    w = -sol.u[3 * tip + 2].mean()
    g = model.geometry_np
    A = g.wdet.sum() / L
    I = (g.wdet * g.xq[..., 2] ** 2).sum() / L
    q = RHO * G * A
    kappa = 6 * (1 + nu) / (7 + 6 * nu)
    return w / (q * L**4 / (8 * E * I) + q * L**2 / (2 * kappa * E / (2 * (1 + nu)) * A))


def locking_table(aspects=(8, 4, 2), n_arounds=(16, 24)):
    rows = []
    for fbar in (True, False):
        for nu in (0.3, 0.49):
            for na in n_arounds:
                h = 2 * math.pi * R / na
                ratios = [cantilever_ratio(MeshResolution(na, na // 8, int(round(L / (a * h)))),
                                           nu, fbar) for a in aspects]
                rows.append((fbar, nu, na, ratios))
                print(f"fbar={fbar!s:5} nu={nu:4} n_around={na:3} "
                      + " ".join(f"aspect {a}: {r:.4f}" for a, r in zip(aspects, ratios)),
                      flush=True)
    return rows


def timing(resolution=MeshResolution(24, 3, 46)):
    mesh = cylinder_mesh(L, R, resolution)
    model = ElasticModel(mesh, kn.material(E, 0.3))
    u, st = model.zero_state()
    f = kn.gravity_load(mesh, RHO, [0, 0, -G])
    fixed = clamped_dofs(mesh)
    free = np.setdiff1d(np.arange(model.ndof), fixed)
    times = []
    for i in range(4):
        t0 = time.perf_counter()
        Rv, K, st = model.assemble(u, st)
        times.append(time.perf_counter() - t0)
        if i == 0:
            u = u.copy()
            u[free] -= linear_solve(K[free][:, free], (Rv - f)[free])
    Kff = K[free][:, free]
    t0 = time.perf_counter()
    linear_solve(Kff, np.ones(free.size))
    t_solve = time.perf_counter() - t0
    print(f"{mesh.nelements} hex, {model.ndof} dofs, nnz {model.pattern.nnz}: assembly "
          f"first (compile) {times[0]:.2f} s, then {', '.join(f'{t:.2f}' for t in times[1:])} s;"
          f" linear solve {t_solve:.2f} s")
    return times, t_solve


def one_turn(scene_name: str = "light-angle", mesh: str = "medium", max_time: float = 2.0,
             record_every: float = 2e-3) -> dict:
    """Run ``scene_name`` in 3D from rest until the rod has turned once (the
    integrated mean spin about its axis reaches 2 pi), at most ``max_time``
    simulated seconds; print and return the costs."""
    import resource

    from rodmodel.measures import ground_coordinates, mass_centre
    from rodmodel.scene import load_scene, with_updates

    from .dynamics import GeneralizedAlpha, Integrator
    from .simulate import _control, build_model

    scene = with_updates(load_scene(scene_name), {"fem3d.write_fields": False})
    t0 = time.perf_counter()
    model, st = build_model(scene, mesh)
    ctrl = _control(scene, model, st)
    integ = Integrator(model, ctrl, GeneralizedAlpha(st["rho_inf"]))
    stops = sorted({float(t) for s in scene.stimulus for t, _ in s.schedule})
    state = model.initial_state(0.0)  # compiles the kernels
    t_setup = time.perf_counter() - t0
    angle, w_prev, t_prev = 0.0, model.spin(state.u, state.v), state.t
    x0 = mass_centre(model.centreline(state.u)[None])[0]
    t0 = time.perf_counter()
    while abs(angle) < 2 * math.pi and state.t < max_time:
        state = integ.advance(state, state.t + record_every, stops)
        w = model.spin(state.u, state.v)
        angle += 0.5 * (w + w_prev) * (state.t - t_prev)
        w_prev, t_prev = w, state.t
        print(f"\r  t = {state.t:.4f} s, turned {abs(angle) / (2 * math.pi):.3f}, "
              f"{time.perf_counter() - t0:.0f} s wall", end="", flush=True)
    print()
    wall = time.perf_counter() - t0
    s = integ.stats
    x1 = mass_centre(model.centreline(state.u)[None])[0]
    rolled = float(np.linalg.norm(np.diff(ground_coordinates(np.stack([x0, x1]), scene),
                                          axis=0)))
    out = dict(mesh=mesh, n_elements=int(model.ne), n_dofs=int(model.ndof),
               simulated_s=float(state.t), turns=abs(angle) / (2 * math.pi),
               rolled_over_2piR=rolled / (2 * math.pi * scene.rod.radius),
               setup_and_compile_s=t_setup, wall_s=wall, steps=s.steps, rejected=s.rejected,
               newton_iterations=s.iterations, assemblies=s.assemblies,
               krylov_iterations=s.krylov_iterations,
               s_per_iteration=wall / max(s.iterations, 1), s_per_step=wall / max(s.steps, 1),
               time_assembly_s=s.time_assembly, time_contact_s=s.time_contact,
               time_factor_s=s.time_factor, time_solve_s=s.time_solve,
               time_eigenstrain_s=s.time_eps,
               peak_memory_GB=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20)
    integ.fact.release()
    for k, v in out.items():
        print(f"  {k:22s} {v:.4g}" if isinstance(v, float) else f"  {k:22s} {v}")
    return out


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(prog="python -m fem3d.benchmarks", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", nargs="*", default=["timing", "locking"],
                    choices=["timing", "locking", "one-turn"])
    ap.add_argument("--mesh", default="medium", help="mesh preset for one-turn")
    ap.add_argument("--scene", default="light-angle", help="scene for one-turn")
    args = ap.parse_args()
    for what in args.what:
        if what == "timing":
            timing()
        elif what == "locking":
            locking_table()
        else:
            one_turn(args.scene, args.mesh)
