"""Reproduce the numbers quoted for fem3d: ``python -m fem3d.benchmarks [WHAT]``.

* ``locking``: tip deflection of the clamped 13 mm x 0.29 mm rod under
  gravity over beam theory (Euler-Bernoulli + Timoshenko shear, with the
  discrete polygonal section's A and I), for the element variants and mesh
  aspect ratios;
* ``timing``: residual + tangent assembly and linear solve on a 4,968-hex mesh;
* ``one-turn [--mesh PRESET] [--scene NAME]``: the light-angle scene (60 deg)
  from rest until the rod has turned once about its axis (the integrated spin
  reaches 2 pi): wall time, steps, Newton iterations, time per iteration and
  per step, where the time goes, peak memory;
* ``creep``: a free lit rod (no ground, no gravity, light from above switched
  on over 5 ms, beta = 10 ms) creeping into its bend in both models, at
  alpha_t0 = -0.01 and -0.19: curvature of the middle half at 4-30 ms, 3D over
  rod (the finite-strain Kelvin-Voigt check of the README, ~2 min);
* ``shape [--meshes coarse,medium] [--amplitudes -0.01,-0.1,-0.19] [--set K=V]``: the
  light-angle rod's static shape in both models (rod model with the linear and
  the finite section law, 80 elements; fem3d on each mesh), free (no ground, no
  gravity, beta = 5 ms, real density) and lying (light from straight above, on
  the ground under the scene's own mass-scaled weight, 0.6 s): chord, curvature
  of the middle half and of the first millimetre, height of the middle; whether
  the two models part in the free curl or in how the weight deforms it (~15 min
  per medium-mesh row);
* ``convergence [--scene NAME] [--meshes coarse,medium,fine] [--out DIR]
  [--from-rest] [--steady-tolerance TOL]``: the scene to steady on each mesh
  (one run directory per mesh under DIR, checkpointed: run it again to resume an
  interrupted level), then the table of steady velocities, with the speeds over
  the last four half-windows (is it settled?), the observed order and the
  Richardson-extrapolated value (``DIR/convergence.md``, ``.json``).  Each
  level after the first starts from the previous level's last state (mesh
  sequencing, ``simulate(start_from=...)``) and runs until steady by the scene's
  criterion (or ``--steady-tolerance``), at least two steady windows;
  ``--from-rest`` starts every level from rest (hours per level beyond coarse:
  the light-angle rod curls up over its first ~2 s).  The table says how each
  level started.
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


def free_rod_creep(amplitudes=(-0.01, -0.19), times=(0.004, 0.008, 0.012, 0.02, 0.03)):
    """Curvature (1/m) of the middle half of a free lit rod against time in the
    rod model and fem3d (MeshResolution(16, 2, 12)); prints and returns rows
    (amplitude, t, rod, fem3d)."""
    from rodmodel.scene import Scene, scene_from_dict, scene_to_dict, with_updates
    from rodmodel.simulation import simulate as simulate_rod

    from .simulate import simulate as simulate_fem

    def curvature(c):  # of the middle half (1/m)
        return 1e3 * _shape_row("", c)["middle_curvature_per_mm"]

    rows = []
    for amp in amplitudes:
        scene = with_updates(Scene(), {
            "rod.length": "6 mm", "rod.diameter": "1 mm", "rod.density": 1000.0,
            "rod.youngs_modulus": "1 MPa", "rod.poisson_ratio": 0.3, "damping.time": 0.01,
            "ground.enabled": False, "ground.gravity": 0.0, "run.duration": max(times),
            "run.output_interval": 0.002, "run.stop_when_steady": False})
        sd = scene_to_dict(scene, units=False)
        sd.update({"name": "free-creep", "stimulus": [{
            "kind": "light", "amplitude": amp, "elevation": math.pi / 2,
            "schedule": [[0.0, 0.0], [0.005, 1.0]]}]})
        scene = scene_from_dict(sd)
        rod = simulate_rod(scene)
        fem = simulate_fem(scene, mesh=MeshResolution(16, 2, 12))
        for t in times:
            i, j = int(np.argmin(np.abs(rod.t - t))), int(np.argmin(np.abs(fem.t - t)))
            kr, kf = curvature(rod.x[i]), curvature(fem.x[j])
            rows.append((amp, t, kr, kf))
            print(f"  amplitude {amp:+.2f}  t = {t * 1e3:4.0f} ms  rod {kr:8.3f}  "
                  f"fem3d {kf:8.3f}  1/m   fem3d/rod {kf / kr:.4f}", flush=True)
    return rows


def _shape_row(model: str, x, ground_normal=None) -> dict:
    """Figures of a static centreline x (M, 3), m: chord (mm), curvature of the
    middle half (least-squares circle in its best-fit plane) and mean curvature
    of the first and last millimetre (turning angle per length, the two ends
    averaged), 1/mm; with a ground normal, the middle's and the ends' height above
    z = 0 (mm)."""
    from rodmodel.measures import circle_radius, curvature_radius_3d

    x = np.asarray(x)
    m = x.shape[0]
    mid = x[m // 4: m - m // 4]
    mid = mid - mid.mean(0)
    plane = np.linalg.svd(mid, full_matrices=False)[2][:2]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
    ends = (x[s <= 1e-3 + 1e-12], x[s >= s[-1] - 1e-3 - 1e-12])
    row = dict(model=model, chord_mm=1e3 * float(np.linalg.norm(x[-1] - x[0])),
               middle_curvature_per_mm=1e-3 / circle_radius(mid @ plane.T),
               end_curvature_per_mm=1e-3 * float(np.mean(
                   [1.0 / curvature_radius_3d(e) for e in ends])))
    if ground_normal is not None:
        h = x @ np.asarray(ground_normal)
        row.update(middle_height_mm=1e3 * float(h[m // 2]),
                   end_height_mm=1e3 * float(0.5 * (h[0] + h[-1])))
    return row


def static_shapes(meshes=("coarse", "medium"), amplitudes=(-0.01, -0.1, -0.19),
                  lying: bool = True, updates: dict | None = None) -> list:
    """The light-angle rod's static shape in both models (module doc, ``shape``);
    prints and returns the rows (dicts of :func:`_shape_row` plus case and
    amplitude). ``updates``: scene fields changed in every case (e.g. the Poisson
    ratio), checked before anything runs."""
    import json

    from rodmodel.scene import load_scene, with_updates
    from rodmodel.simulation import simulate as simulate_rod

    from .simulate import simulate as simulate_fem

    base = with_updates(load_scene("light-angle"), {
        "run.stop_when_steady": False, "run.output_interval": "5 ms", **(updates or {})})
    cases = [("free", a, with_updates(base, {
        "ground.enabled": False, "ground.gravity": 0.0, "damping.time": "5 ms",
        "rod.density": "1100 kg/m^3", "run.duration": "150 ms",
        "stimulus.0.amplitude": a})) for a in amplitudes]
    if lying:
        # light from straight above: the rod curls ends-up and rests on its middle;
        # 0.6 s = the 0.05 s ramp and 7 damping times (the straight state's rolling
        # instability takes longer to grow from round-off: the CM speed says)
        cases.append(("lying", -0.19, with_updates(base, {
            "stimulus.0.elevation": "90 deg", "run.duration": "0.6 s"})))
    rows = []
    for case, amp, scene in cases:
        normal = (0.0, 0.0, 1.0) if scene.ground.enabled else None

        def report(model, x):
            row = dict(case=case, amplitude=amp, **_shape_row(model, x[-1], normal))
            # static? the middle's curvature 10 ms earlier, and the CM's drift
            row["middle_curvature_10ms_before"] = _shape_row(model, x[-3])[
                "middle_curvature_per_mm"]
            row["cm_drift_mm"] = 1e3 * float(np.linalg.norm(
                x[-1].mean(0) - x[-3].mean(0)))
            rows.append(row)
            print(json.dumps(row), flush=True)

        for law in ("linear", "finite"):
            r = simulate_rod(with_updates(scene, {
                "rod_model.section_law": law, "rod_model.n_elements": 80,
                "rod_model.integrator": "kvaerno3_reduced"}))
            report(f"rod {law}", r.x)
        for mesh in meshes:
            report(f"fem3d {mesh}", simulate_fem(with_updates(scene, {"fem3d.mesh": mesh})).x)
    return rows


def convergence(scene_name: str = "light-angle", meshes=("coarse", "medium", "fine"),
                out: str = "runs/convergence", sequence: bool = True,
                steady_tolerance: float | None = None) -> dict:
    """Steady velocity of ``scene_name`` on each mesh (preset or AROUNDxRINGSxLAYERS;
    module doc); ``sequence``: start each level from the previous one's last state;
    ``steady_tolerance``: overrides the scene's ``run.steady_tolerance``."""
    import json
    from pathlib import Path

    from rodmodel.measures import richardson, window_speeds
    from rodmodel.output import jsonable
    from rodmodel.scene import load_scene, with_updates

    from .mesh import polygon_section, resolve_mesh
    from .simulate import Fem3dError, simulate

    scene = load_scene(scene_name)
    if steady_tolerance is not None:
        scene = with_updates(scene, {"run.steady_tolerance": steady_tolerance})
    root = Path(out) / scene.name
    rows = []
    previous = None
    for mesh in meshes:
        res_mesh = resolve_mesh(mesh, scene.rod.length, scene.rod.radius)
        run_dir = root / mesh
        print(f"{scene.name} on {mesh} ({res_mesh.n_elements} hex) -> {run_dir}", flush=True)
        level, start = scene, None
        if sequence and previous is not None and (previous / "checkpoint.npz").exists():
            start = previous
            t0 = float(np.load(previous / "checkpoint.npz")["t"])
            # the duration counts from t = 0: give the level the scene's own span again
            level = with_updates(scene, {"run.duration": t0 + scene.run.duration})
        try:
            res = simulate(level, mesh=mesh, progress=True, out=run_dir, resume=True,
                           start_from=start)
        except Fem3dError as err:
            res = err.result
        previous = run_dir
        s = res.summary()
        origin = s.get("started_from")
        area, inertia = polygon_section(res_mesh.n_around)
        rows.append(dict(mesh=mesh, n_around=res_mesh.n_around, n_elements=s["n_elements"],
                         # the polygon's bending stiffness per weight against the disk's
                         section_EI_per_weight=inertia / area,
                         n_dofs=s["n_dofs"], status=s["status"],
                         started=(f"{Path(origin['run']).name} at {origin['t']:.3g} s"
                                  if origin else "rest"),
                         simulated_s=s["simulated_time"], end_s=float(res.t[-1]),
                         steady_velocity=s.get("steady_velocity", math.nan),
                         mean_velocity=s.get("mean_velocity", math.nan),
                         last_windows=window_speeds(res.t, res.x, scene),
                         run_time_s=s["run_time_s"]))
    table = dict(scene=scene.name, rows=rows)
    done = [r for r in rows if r["status"] == "steady"]
    if len(done) == 3:
        p, v0 = richardson([2 * math.pi * scene.rod.radius / r["n_around"] for r in done],
                           [r["steady_velocity"] for r in done])
        table.update(observed_order=p, extrapolated_steady_velocity=v0)
    root.mkdir(parents=True, exist_ok=True)
    (root / "convergence.json").write_text(json.dumps(jsonable(table), indent=2))
    lines = [f"# {scene.name}: steady velocity against the 3D mesh", "",
             "| mesh | hex | dofs | section EI/weight | started from | status "
             "| simulated (s) | until (s) | steady (mm/s) | last four half-windows (mm/s) "
             "| mean (mm/s) | wall, this call (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        halves = " / ".join(f"{v * 1e3:.4g}" for v in r["last_windows"])
        lines.append(f"| {r['mesh']} | {r['n_elements']} | {r['n_dofs']} | "
                     f"{r['section_EI_per_weight']:.4f} | {r['started']} | "
                     f"{r['status']} | {r['simulated_s']:.3g} | {r['end_s']:.3g} | "
                     f"{r['steady_velocity'] * 1e3:.4g} | {halves} | "
                     f"{r['mean_velocity'] * 1e3:.4g} | {r['run_time_s']:.0f} |")
    if "observed_order" in table:
        p, v0 = table["observed_order"], table["extrapolated_steady_velocity"]
        lines += ["", "extrapolated (Richardson, h = 2 pi R / n_around): "
                  + ("not in the asymptotic range (differences change sign or no order fits)"
                     if math.isnan(p) else f"{v0 * 1e3:.4g} mm/s, observed order {p:.2f}")]
    else:
        lines += ["", "extrapolation needs all three levels steady; run again to resume"]
    (root / "convergence.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return table


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(prog="python -m fem3d.benchmarks", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", nargs="*", default=["timing", "locking"],
                    choices=["timing", "locking", "one-turn", "creep", "shape", "convergence"])
    ap.add_argument("--mesh", default="medium", help="mesh preset for one-turn")
    ap.add_argument("--scene", default="light-angle", help="scene for one-turn, convergence")
    ap.add_argument("--meshes", default=None,
                    help="comma-separated meshes for convergence (default coarse,medium,"
                         "fine: three for the extrapolation) and shape (default coarse,"
                         "medium), presets or AROUNDxRINGSxLAYERS")
    ap.add_argument("--amplitudes", default="-0.01,-0.1,-0.19",
                    help="shape: comma-separated eigenstrain amplitudes of the free rod")
    ap.add_argument("--no-lying", action="store_true", help="shape: free rod only")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="shape: a scene field for every case, e.g. rod.poisson_ratio=0")
    ap.add_argument("--out", default="runs/convergence", help="run folder for convergence")
    ap.add_argument("--steady-tolerance", type=float, default=None,
                    help="convergence: run.steady_tolerance for every level (default: the "
                         "scene's)")
    ap.add_argument("--from-rest", action="store_true",
                    help="convergence: start every level from rest, not from the previous "
                         "level's last state")
    args = ap.parse_args()
    from rodmodel.cli import parse_sets
    from rodmodel.scene import SceneError, load_scene, with_updates
    try:
        updates = parse_sets(args.set)
        with_updates(load_scene("light-angle"), updates)  # bad input fails before compute
    except (SceneError, ValueError) as err:
        ap.error(f"--set: {err}")
    for what in args.what:
        if what == "timing":
            timing()
        elif what == "locking":
            locking_table()
        elif what == "one-turn":
            one_turn(args.scene, args.mesh)
        elif what == "creep":
            free_rod_creep()
        elif what == "shape":
            static_shapes([m.strip() for m in (args.meshes or "coarse,medium").split(",")
                           if m.strip()],
                          [float(a) for a in args.amplitudes.split(",") if a.strip()],
                          lying=not args.no_lying, updates=updates)
        else:
            meshes = [m.strip() for m in (args.meshes or "coarse,medium,fine").split(",")
                      if m.strip()]
            from .mesh import resolve_mesh
            for m in meshes:
                try:
                    resolve_mesh(m, 1.0, 1.0)
                except ValueError as err:
                    ap.error(f"--meshes: {err}")
            convergence(args.scene, meshes, args.out, sequence=not args.from_rest,
                        steady_tolerance=args.steady_tolerance)
