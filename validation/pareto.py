"""Run time against error for the rod model, with the Pareto front marked.

    python -m validation.pareto [--elements 12 16 20 24 32] [--rtol 1e-3 1e-4]
        [--atol 1e-6 1e-4] [--integrators ros34pw2 kvaerno3] [--reference-elements 128]
        [--out DIR]

The light-angle scene (60 deg) runs from rest until its velocity is steady (the scene's
own stop rule), once per setting (elements x rtol x atol x integrator). The error of a
setting is the relative difference of its steady velocity from the reference: the
Richardson extrapolation of three runs at rtol = atol = 1e-6 with n/4, n/2 and n elements
(n = --reference-elements), with the observed order (the finest run when the three are
not monotone). The friction regularisation is held at the scene's value (its own error
is in the README). Each setting is run twice and the second run is timed, so
the wall time excludes compilation (reported separately). A setting is on the Pareto
front when no other setting is both faster and more accurate. Writes ``pareto.csv``,
``pareto.md`` and ``pareto.png`` to ``--out``.

    python -m validation.pareto --model fem3d [--meshes 16x1x14 coarse]
        [--step-tolerances 3e-3 1e-3 3e-4] [--reference-meshes coarse medium [fine]]
        [--window 0.1 0.2] [--out DIR]

The 3D model cannot run to steady on every setting here (coarse: ~30 min, medium:
hours), so its measure is the mean speed over a window of the start (default 0.1-0.2 s,
past the light's ramp, where the rod model and the 3D one are compared in the tests).
Settings: every mesh x step tolerance (``fem3d.step_tolerance``, which sets the step
size). Reference: the Richardson extrapolation over three reference meshes (a
refinement family, h = 2 pi R / n_around; with two, or three not in the asymptotic
range, the finest of them) at the scene's step tolerance, plus the time-step
correction measured on the coarsest reference mesh (its value at the tightest
tolerance minus the one at the scene's); the two errors are taken as separable. Each
run is stored in ``DIR/runs/`` as it finishes: run the command again to resume (a
folder holds one study: a stored run of another scene, setting or window is refused).
Wall times are the runs' own (compilation, ~5 s, excluded).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import time
from pathlib import Path

import numpy as np

from rodmodel.measures import richardson
from rodmodel.scene import builtin_scene, with_updates
from validation.compare import relative_difference

REF_RTOL = REF_ATOL = 1e-6  # the reference runs' tolerances
FIELDS = ("integrator", "elements", "rtol", "atol", "velocity_mm_s", "error", "wall_s",
          "compile_s", "steps", "simulated_s", "status", "pareto")
FEM_FIELDS = ("mesh", "n_elements", "step_tolerance", "velocity_mm_s", "error", "wall_s",
              "steps", "newton_iterations", "status", "pareto")


def pareto_front(wall, error) -> np.ndarray:
    """(n,) bool: points that no other point beats in both wall time and error (ties in
    one and better in the other count as beating)."""
    wall, error = np.asarray(wall, float), np.asarray(error, float)
    better_or_equal = (wall[None, :] <= wall[:, None]) & (error[None, :] <= error[:, None])
    strictly = (wall[None, :] < wall[:, None]) | (error[None, :] < error[:, None])
    return ~np.any(better_or_equal & strictly, axis=1)


def mark_front(rows: list[dict]) -> None:
    """Set each row's "pareto" flag from its "wall_s" and "error"."""
    for r, on in zip(rows, pareto_front([r["wall_s"] for r in rows],
                                        [r["error"] for r in rows])):
        r["pareto"] = bool(on)


def plot_front(rows: list[dict], group, label, xlabel: str, ylabel: str, title: str,
               path: Path) -> None:
    """Error against wall time (log-log), one marker per group(row), each point
    labelled with label(row), the Pareto front dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for g, mk in zip(dict.fromkeys(group(r) for r in rows), "os^vD<>"):
        sel = [r for r in rows if group(r) == g]
        ax.scatter([r["wall_s"] for r in sel], [max(r["error"], 1e-6) for r in sel],
                   marker=mk, label=g, zorder=3)
        for r in sel:
            ax.annotate(label(r), (r["wall_s"], max(r["error"], 1e-6)), fontsize=6,
                        xytext=(3, 2), textcoords="offset points")
    front = sorted((r for r in rows if r["pareto"]), key=lambda r: r["wall_s"])
    ax.plot([r["wall_s"] for r in front], [max(r["error"], 1e-6) for r in front], "k--",
            lw=1, label="Pareto front", zorder=2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _timed(scene, measure: str) -> dict:
    from rodmodel.simulation import simulate

    t0 = time.perf_counter()
    simulate(scene, progress=False, budget=False)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = simulate(scene, progress=False, budget=False)
    wall = time.perf_counter() - t0
    return dict(velocity_mm_s=1e3 * r.measures[measure], wall_s=wall,
                compile_s=max(first - wall, 0.0), steps=r.steps,
                simulated_s=float(r.t[-1]), status=r.status)


def study(scene, elements, rtols, atols, integrators, reference_elements: int,
          measure: str = "steady_velocity", log=print) -> tuple[dict, list[dict]]:
    """The reference row and one row per setting (dicts with FIELDS)."""
    levels = [reference_elements // 4, reference_elements // 2, reference_elements]
    ref_runs = [_timed(with_updates(scene, {"rod_model.n_elements": n,
                                            "rod_model.rtol": REF_RTOL,
                                            "rod_model.atol": REF_ATOL}), measure)
                for n in levels]
    order, v_ref = richardson([1.0 / n for n in levels], [r["velocity_mm_s"] for r in ref_runs])
    if math.isnan(v_ref):  # not monotone: the finest level is the reference
        v_ref = ref_runs[-1]["velocity_mm_s"]
    ref = dict(ref_runs[-1], velocity_mm_s=v_ref, integrator=scene.rod_model.integrator,
               elements=reference_elements, rtol=REF_RTOL, atol=REF_ATOL, error=0.0,
               order=order)
    log(f"reference: {v_ref:.5f} mm/s (extrapolated from {levels} elements at rtol "
        f"{REF_RTOL:.0e}, atol {REF_ATOL:.0e}: "
        + ", ".join(f"{r['velocity_mm_s']:.5f}" for r in ref_runs)
        + f"; observed order {order:.2f})")
    rows = []
    for integ, n, rtol, atol in itertools.product(integrators, elements, rtols, atols):
        s = with_updates(scene, {"rod_model.integrator": integ, "rod_model.n_elements": n,
                                 "rod_model.rtol": rtol, "rod_model.atol": atol})
        row = dict(integrator=integ, elements=n, rtol=rtol, atol=atol, **_timed(s, measure))
        row["error"] = abs(relative_difference(row["velocity_mm_s"], ref["velocity_mm_s"]))
        rows.append(row)
        log(f"{integ:9s} {n:3d} el. rtol {rtol:.0e} atol {atol:.0e}: "
            f"{row['velocity_mm_s']:.5f} mm/s, "
            f"error {100 * row['error']:.3f}%, {row['wall_s']:.2f} s wall "
            f"({row['steps']} steps, {row['status']})")
    mark_front(rows)
    return ref, rows


def write(ref: dict, rows: list[dict], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "pareto.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows([{**ref, "pareto": ""}] + rows)
    lines = [f"Reference: {ref['velocity_mm_s']:.5f} mm/s (Richardson extrapolation to "
             f"{ref['elements']}/4, /2, {ref['elements']} elements at rtol {ref['rtol']:.0e}, "
             f"atol {ref['atol']:.0e}, "
             f"{ref['integrator']}; observed order {ref['order']:.2f}).", "",
             "| integrator | elements | rtol | atol | velocity mm/s | error % | wall s | "
             "steps | Pareto |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: r["wall_s"]):
        lines.append(f"| {r['integrator']} | {r['elements']} | {r['rtol']:.0e} | "
                     f"{r['atol']:.0e} | "
                     f"{r['velocity_mm_s']:.5f} | {100 * r['error']:.3f} | "
                     f"{r['wall_s']:.2f} | {r['steps']} | {'yes' if r['pareto'] else ''} |")
    (out / "pareto.md").write_text("\n".join(lines) + "\n")

    plot_front(rows, group=lambda r: r["integrator"],
               label=lambda r: f"{r['elements']}/{r['rtol']:.0e}/{r['atol']:.0e}",
               xlabel="wall time after compile (s)",
               ylabel="relative error of the steady velocity",
               title="rod model: run time against error (labels: elements/rtol/atol)",
               path=out / "pareto.png")
    return [out / "pareto.csv", out / "pareto.md", out / "pareto.png"]


# --------------------------------------------------------------------------- fem3d
def _fem3d_run(scene, mesh: str, tol: float, window, store: Path) -> dict:
    """One fem3d setting, from ``store`` if it ran before (resumable studies)."""
    from fem3d.mesh import resolve_mesh
    from fem3d.simulate import simulate
    from rodmodel.measures import window_velocity

    from rodmodel.scene import scene_to_dict

    path = store / f"{mesh}_{tol:.0e}.json"
    s = with_updates(scene, {"fem3d.step_tolerance": tol, "fem3d.mesh": mesh})
    # what the stored run was run with, so another study in the same folder is refused
    key = json.loads(json.dumps(dict(scene=scene_to_dict(s, units=False),
                                     window=list(window))))
    if path.exists():
        row = json.loads(path.read_text())
        if row.get("key") != key:
            raise SystemExit(f"error: {path} holds a run of another scene, setting or "
                             "window; use another --out (or delete it to rerun)")
        return row
    res = simulate(s, progress=True)  # s carries the mesh
    summ = res.summary()
    row = dict(mesh=mesh, n_around=resolve_mesh(mesh, scene.rod.length,
                                                scene.rod.radius).n_around,
               n_elements=summ["n_elements"], step_tolerance=tol,
               velocity_mm_s=1e3 * window_velocity(res.t, res.x, scene, window),
               wall_s=summ["run_time_s"], steps=summ["steps"],
               newton_iterations=summ["solver"]["newton_iterations"],
               status=summ["status"], key=key)
    store.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(row))
    return row


def fem3d_study(scene, meshes, tolerances, reference_meshes, window, out: Path,
                log=print) -> tuple[dict, list[dict]]:
    """The reference and one row per mesh x step tolerance (dicts with FEM_FIELDS)."""
    scene = with_updates(scene, {"run.duration": window[1], "run.stop_when_steady": False})
    tol0 = scene.fem3d.step_tolerance
    store = out / "runs"
    run = lambda m, tol: _fem3d_run(scene, m, tol, window, store)  # noqa: E731
    # the most expensive run first: it is the one a study would rather not repeat
    levels = [run(m, tol0) for m in reversed(reference_meshes)][::-1]
    tight = run(reference_meshes[0], min(tolerances + [tol0]))
    correction = tight["velocity_mm_s"] - levels[0]["velocity_mm_s"]
    v = [r["velocity_mm_s"] for r in levels]
    order, v_mesh = (richardson([2 * math.pi * scene.rod.radius / r["n_around"]
                                 for r in levels], v)
                     if len(levels) == 3 else (math.nan, math.nan))
    if math.isnan(v_mesh):  # not in the asymptotic range: the finest level
        v_mesh = v[-1]
    ref = dict(velocity_mm_s=v_mesh + correction, order=order, meshes=reference_meshes,
               levels=v, step_tolerance=tol0, time_correction=correction,
               window=list(window))
    log(f"reference: {ref['velocity_mm_s']:.5f} mm/s over {window[0]}-{window[1]} s "
        f"(meshes {', '.join(reference_meshes)}: " + ", ".join(f"{x:.5f}" for x in v)
        + f"; observed order {order:.2f}; time-step correction {correction:+.5f})")
    rows = []
    for m, tol in itertools.product(meshes, tolerances):
        row = dict(run(m, tol))
        row["error"] = abs(relative_difference(row["velocity_mm_s"], ref["velocity_mm_s"]))
        rows.append(row)
        log(f"{m:9s} tol {tol:.0e}: {row['velocity_mm_s']:.5f} mm/s, error "
            f"{100 * row['error']:.3f}%, {row['wall_s']:.1f} s wall ({row['steps']} steps)")
    mark_front(rows)
    return ref, rows


def write_fem3d(ref: dict, rows: list[dict], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "pareto.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FEM_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    (out / "reference.json").write_text(json.dumps(ref, indent=2))
    w0, w1 = ref["window"]
    how = (f"Richardson over {', '.join(ref['meshes'])}: "
           + ", ".join(f"{x:.5f}" for x in ref["levels"])
           + f" mm/s, observed order {ref['order']:.2f}") if math.isfinite(ref["order"]) else (
        f"the finest of {', '.join(ref['meshes'])}: "
        + ", ".join(f"{x:.5f}" for x in ref["levels"])
        + " mm/s, not extrapolated (needs three levels in the asymptotic range), so its own "
        "mesh error is not in the errors below")
    lines = [f"Reference: {ref['velocity_mm_s']:.5f} mm/s, the mean speed over {w0}-{w1} s "
             f"({how}; plus the time-step correction {ref['time_correction']:+.5f} mm/s).",
             "",
             "| mesh | hex | step tolerance | velocity mm/s | error % | wall s | steps | "
             "Newton | Pareto |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: r["wall_s"]):
        lines.append(f"| {r['mesh']} | {r['n_elements']} | {r['step_tolerance']:.0e} | "
                     f"{r['velocity_mm_s']:.5f} | {100 * r['error']:.3f} | {r['wall_s']:.1f} "
                     f"| {r['steps']} | {r['newton_iterations']} | "
                     f"{'yes' if r['pareto'] else ''} |")
    (out / "pareto.md").write_text("\n".join(lines) + "\n")

    plot_front(rows, group=lambda r: f"{r['mesh']} ({r['n_elements']} hex)",
               label=lambda r: f"{r['step_tolerance']:.0e}", xlabel="wall time (s)",
               ylabel=f"relative error of the mean speed over {w0}-{w1} s",
               title="fem3d: run time against error (labels: step tolerance)",
               path=out / "pareto.png")
    return [out / "pareto.csv", out / "pareto.md", out / "pareto.png"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", choices=["rod", "fem3d"], default="rod")
    ap.add_argument("--scene", default="light-angle")
    ap.add_argument("--elements", type=int, nargs="+", default=[12, 16, 20, 24, 32])
    ap.add_argument("--rtol", type=float, nargs="+", default=[1e-3, 1e-4])
    ap.add_argument("--atol", type=float, nargs="+", default=[1e-6, 1e-4],
                    help="absolute tolerances (scaled units, as rod_model.atol)")
    ap.add_argument("--integrators", nargs="+", default=["ros34pw2", "kvaerno3"])
    ap.add_argument("--reference-elements", type=int, default=128)
    ap.add_argument("--measure", default="steady_velocity",
                    choices=["steady_velocity", "mean_velocity"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene override, as for stimroll run (repeatable)")
    ap.add_argument("--meshes", nargs="+", default=["16x1x14", "coarse"],
                    help="fem3d: mesh presets or AROUNDxRINGSxLAYERS")
    ap.add_argument("--step-tolerances", type=float, nargs="+", default=[3e-3, 1e-3, 3e-4],
                    help="fem3d: values of fem3d.step_tolerance")
    ap.add_argument("--reference-meshes", nargs="+", default=["coarse", "medium"],
                    help="fem3d: a refinement family for the reference (three for an "
                         "extrapolated one: add fine, ~4 h for 0.2 s on 2 cores)")
    ap.add_argument("--window", type=float, nargs=2, default=[0.1, 0.2], metavar=("T0", "T1"),
                    help="fem3d: the mean speed over this time window (s) is the measure")
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (default pareto, or pareto-fem3d)")
    args = ap.parse_args(argv)
    if args.model == "fem3d":
        return _main_fem3d(ap, args)
    args.out = args.out or Path("pareto")
    if args.reference_elements <= max(args.elements) or args.reference_elements < 16:
        ap.error("--reference-elements must be at least 16 (its quarter is the coarsest "
                 "reference level) and exceed every --elements value")
    from rodmodel.cli import parse_sets

    overrides = parse_sets(args.set)
    scene = with_updates(builtin_scene(args.scene), {**overrides,
                                                     "run.stop_when_steady": True}
                         if args.measure == "steady_velocity" else overrides)
    from rodmodel.scene import SceneError

    try:  # every setting is validated here, before any compute
        for integ, n, rtol, atol in itertools.product(args.integrators, args.elements,
                                                      args.rtol, args.atol):
            with_updates(scene, {"rod_model.integrator": integ, "rod_model.n_elements": n,
                                 "rod_model.rtol": rtol, "rod_model.atol": atol})
    except SceneError as err:
        ap.error(str(err))
    ref, rows = study(scene, args.elements, args.rtol, args.atol, args.integrators,
                      args.reference_elements, args.measure)
    for p in write(ref, rows, args.out):
        print(p)



def _main_fem3d(ap, args) -> None:
    from fem3d.mesh import resolve_mesh
    from fem3d.simulate import check_supported
    from rodmodel.cli import parse_sets
    from rodmodel.scene import SceneError

    scene = builtin_scene(args.scene)
    t0, t1 = args.window
    if not 0 <= t0 < t1:
        ap.error(f"--window {t0} {t1}: need 0 <= T0 < T1 (s)")
    try:  # every setting is validated here, before any compute
        scene = with_updates(scene, parse_sets(args.set))
        for m, tol in itertools.product(args.meshes + args.reference_meshes,
                                        args.step_tolerances):
            s = with_updates(scene, {"fem3d.mesh": m, "fem3d.step_tolerance": tol})
            check_supported(s)
    except SceneError as err:
        ap.error(str(err))
    if len(args.reference_meshes) == 3:
        sizes = [resolve_mesh(m, scene.rod.length, scene.rod.radius).n_around
                 for m in args.reference_meshes]
        if not sizes[0] < sizes[1] < sizes[2]:
            ap.error("--reference-meshes: need three meshes refining around the section "
                     f"(n_around increasing), got {sizes}")
    out = args.out or Path("pareto-fem3d")
    ref, rows = fem3d_study(scene, args.meshes, args.step_tolerances, args.reference_meshes,
                            (t0, t1), out)
    for p in write_fem3d(ref, rows, out):
        print(p)


if __name__ == "__main__":
    main()
