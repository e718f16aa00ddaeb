"""Shared pieces of the figure scripts: parameter curves from rod-model maps, and rod
snapshots of a scene. Each figNN.py states what it plots and what the paper reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rodmodel.scene import builtin_scene, with_updates

# reduced settings for the test suite: few elements, short runs (shapes only, not values)
QUICK = {"rod_model.n_elements": 8, "run.duration": "0.1 s", "run.stop_when_steady": False,
         "run.output_interval": "0.02 s"}
# and for a quick 3D snapshot: a 3D step on a small mesh costs ~0.3 s, 0.1 s ~200 steps
QUICK_FEM3D = {"run.duration": "0.02 s", "run.output_interval": "0.005 s"}


def map_method(quick: bool) -> str:
    """The rod-model map method: steady rolling solved directly, except at the quick
    settings, which simulate. Why: a quick scene stops at 0.1 s, before a heat scene's
    push, so the steady method would fall back to a run per point (the push selects
    the branch), and compile the Newton and stability problems besides (fig09: 73 s
    against ~25 s); quick plots are shapes only."""
    return "simulate" if quick else "steady"


def scene(name: str, quick: bool, **updates):
    s = builtin_scene(name)
    return with_updates(s, {**(QUICK if quick else {}), **updates})


def fem3d_run_dir(out: Path, name: str, mesh: str) -> Path:
    """Where a snapshot figure keeps its 3D run (fields, checkpoint, summary)."""
    return Path(out) / f"{name}-fem3d-{mesh}"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, out: Path, name: str) -> Path:
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def velocity_curve(name: str, scene_name: str, vary: str, xlabel: str, out: Path,
                   quick: bool = False, paper_points=(), paper_note: str = "",
                   x_of=None, extra: dict | None = None) -> Path:
    """Steady velocity against one varied field (a rod-model map)."""
    from rodmodel.measures import end_speed
    from validation.maps import parse_vary, run_map

    s = scene(scene_name, quick, **(extra or {}))
    axis = parse_vary(s, vary)
    ds = run_map(s, [axis], method=map_method(quick))
    x = np.asarray(ds[axis.key]) if x_of is None else x_of(ds)
    v = np.asarray(ds["steady_velocity"]) * 1e3
    refs = stored_3d_points(s, axis)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    # a point that did not settle (it runs away, e.g. at 90 deg) reports its last
    # window's speed: drawn apart, at the top edge, so it does not set the scale (quick
    # runs stop before any point settles: all drawn as the curve)
    settled = np.isin(np.asarray(ds["status"]), ("steady", "steady-state")) | quick
    ax.plot(x[settled], v[settled], "o-", label="stimroll rod model")
    # a rod-model state that no longer lies on the ground (its highest point more than
    # a diameter above a lying rod's axis: the 16-19 mm rods fold into a standing U)
    # is another state, not the rolling of the others: say so beside the point
    radius = np.array([with_updates(s, {axis.key: axis.setting(a)}).rod.radius
                       for a in axis.values])
    lift = np.asarray(ds["lift"])
    lifted = settled & (lift > 2 * radius)
    for xi, vi, li, ai in zip(x[lifted], v[lifted], lift[lifted],
                              np.asarray(ds["rolling_direction_angle"])[lifted]):
        ax.annotate(f"rod stands up\n(lift {1e3 * li:.2g} mm,\ntoward {np.degrees(ai):.0f}°)",
                    (xi, vi), textcoords="offset points", xytext=(0, 8), ha="center",
                    fontsize=6.5, color="C0")
    steady = [(xi, 1e3 * r.velocity) for xi, r in zip(x, refs) if r and r.has_velocity]
    if steady:
        ax.plot(*zip(*steady), "s", ms=8, mfc="none", mew=1.5, color="k",
                label="stimroll 3D (fem3d): mesh limit or finest settled mesh")
    away = [xi for xi, r in zip(x, refs) if r and r.unstable]
    if away:
        ax.plot(away, [0.0] * len(away), "^", ms=9, mfc="none", mew=1.5, color="k",
                label="stimroll 3D: runs away from rest (no steady speed)")
    drift = [(xi, 1e3 * end_speed(r.track["time"], r.track["distance"]), r.track["time"][-1])
             for xi, r in zip(x, refs) if r and r.drifting]
    if drift:
        ax.plot([d[0] for d in drift], [d[1] for d in drift], "D", ms=7, mfc="none",
                mew=1.5, color="k", label="stimroll 3D: no steady speed, still curling "
                "(its speed at the run's end)")
        for xi, vi, te in drift:
            ax.annotate(f"3D at {te:.2g} s", (xi, vi), textcoords="offset points",
                        xytext=(-8, -3), ha="right", va="center", fontsize=7)
    for i, (px, pv, lab) in enumerate(paper_points):
        ax.plot([px], [pv], "r*", ms=12, label=lab if i == 0 else None)
    if not settled.all():
        top = ax.get_ylim()[1]
        ax.plot(x[~settled], [top] * int((~settled).sum()), "o", mfc="none", color="C0",
                clip_on=False, label="rod model, not steady by the run's end")
        for xi, vi in zip(x[~settled], v[~settled]):
            ax.annotate(f"{vi:.3g} mm/s", (xi, top), textcoords="offset points",
                        xytext=(-4, -12), ha="right", fontsize=7, color="C0")
        ax.set_ylim(top=top)
    path = _finish_velocity_plot(plt, fig, ax, name, xlabel, quick, paper_note, out)
    table = ds.to_dataframe()
    # the stored 3D point of each value (m/s; nan: none stored, or its 3D rod runs away
    # or keeps curling)
    table["fem3d_reference_velocity"] = [r.velocity if r else np.nan for r in refs]
    table["fem3d_reference"] = [r.label() if r else "" for r in refs]
    table.to_csv(out / f"{name}.csv")
    return path


def stored_3d_points(s, axis) -> list:
    """The stored 3D reference point (validation/reference_3d.toml) of each value of
    the axis, or None: what the curves mark beside the rod model. Hours of 3D per
    point, so the figures read them instead of running fem3d."""
    from validation.reference import load_points, reference_for

    points = load_points()
    return [reference_for(with_updates(s, {axis.key: axis.setting(v)}), points)
            for v in axis.values]


def _finish_velocity_plot(plt, fig, ax, name, xlabel, quick, note, out: Path) -> Path:
    ax.set_xlabel(xlabel)
    ax.set_ylabel("steady rolling velocity (mm/s)")
    ax.set_title(f"{name}" + (" (quick settings)" if quick else ""))
    if note:
        ax.text(0.02, 0.02, note, transform=ax.transAxes, fontsize=7, va="bottom")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, out, name)


def curvature_curves(name: str, scene_name: str, diameters_mm, amplitudes, out: Path,
                     quick: bool = False, note: str = "") -> Path:
    """Velocity against radius of curvature for heat-driven rods, one curve per diameter
    (the amplitude is swept to move along a curve; paper Figs. 9-10)."""
    from validation.maps import parse_vary, run_map

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    rows, marked = [], False
    for k, D in enumerate(diameters_mm):
        s = scene(scene_name, quick, **{"rod.diameter": f"{D} mm"})
        axis = parse_vary(s, "heat.amplitude=" + ",".join(str(a) for a in amplitudes))
        ds = run_map(s, [axis], method=map_method(quick))
        rc = np.asarray(ds["radius_of_curvature"]) * 1e3
        v = np.asarray(ds["steady_velocity"]) * 1e3
        ax.plot(rc, v, "o-", color=f"C{k}", label=f"D = {D} mm")
        # the stored 3D points of this diameter, at their own radius of curvature
        refs = stored_3d_points(s, axis)
        at = [(1e3 * r.radius_of_curvature, 1e3 * r.velocity) for r in refs
              if r and r.has_velocity and np.isfinite(r.radius_of_curvature)]
        if at:
            ax.plot(*zip(*at), "s", ms=8, mfc="none", mew=1.5, color=f"C{k}",
                    label=None if marked else "stimroll 3D (fem3d), finest settled mesh")
            marked = True
        rows += [(D, a, r, vv, 1e3 * ref.radius_of_curvature if ref else np.nan,
                  1e3 * ref.velocity if ref and ref.has_velocity else np.nan)
                 for a, r, vv, ref in zip(amplitudes, rc, v, refs)]
    path = _finish_velocity_plot(plt, fig, ax, name, "radius of curvature (mm)", quick, note,
                                 out)
    np.savetxt(out / f"{name}.csv", np.array(rows), delimiter=",",
               header="diameter_mm,amplitude,radius_of_curvature_mm,steady_velocity_mm_s,"
               "fem3d_radius_of_curvature_mm,fem3d_reference_velocity_mm_s")
    return path


def snapshots(name: str, scene_name: str, out: Path, quick: bool = False,
              title: str = "", fem3d: str | None = None) -> Path:
    """Snapshots of a scene over time: ground-plane view and end-on view of the rod
    model's centreline (solid) and, with ``fem3d`` a mesh (preset or AROUNDxRINGSxLAYERS),
    of the 3D model's on the same scene (dashed, same colour at the same time; the
    paper's Figs. 3-8 are 3D snapshots). A 3D run costs minutes to hours (README,
    "fem3d"): the figures run it only when asked (`stimroll figures --fem3d MESH`)."""
    from rodmodel.measures import ground_coordinates
    from rodmodel.simulation import simulate

    s = scene(scene_name, quick)
    runs = [("rod model", simulate(s, budget=False), "-", 2.0)]
    if fem3d is not None:
        from fem3d.simulate import simulate as simulate_fem

        # ParaView fields every 10 outputs (0.1 s): a scene's seconds, not 100s of MB
        s3 = with_updates(s, {"fem3d.mesh": fem3d, "fem3d.field_every": 10,
                              **(QUICK_FEM3D if quick else {})})
        # into its own run directory beside the figure, with checkpoints: a 3D run of a
        # scene's seconds takes hours, and the same command run again continues it
        # (fem3d's --resume, which refuses a checkpoint of another scene or mesh)
        r3 = simulate_fem(s3, progress=not quick, out=fem3d_run_dir(out, name, fem3d),
                          resume=True)
        if r3.status == "failed":
            raise RuntimeError(f"{name}: the 3D run on {fem3d!r} failed: {r3.message}")
        runs.append((f"3D ({fem3d})", r3, "--", 1.5))
    # common times: within every run (a run may stop early once steady)
    t_end = min(r.t[-1] for _, r, _, _ in runs)
    times = np.linspace(0.0, t_end, 8 if len(runs[0][1].t) >= 8 else len(runs[0][1].t))
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for k, tk in enumerate(times):
        c = plt.cm.viridis(k / max(len(times) - 1, 1))
        for j, (model, r, ls, lw) in enumerate(runs):
            i = int(np.argmin(np.abs(r.t - tk)))
            g = ground_coordinates(r.x[i], r.scene) * 1e3
            label = f"t = {r.t[i]:.2f} s" if j == 0 else None
            ax[0].plot(g[:, 1], g[:, 0], ls, color=c, lw=lw, label=label)
            ax[1].plot(r.x[i][:, 1] * 1e3, r.x[i][:, 2] * 1e3, ls, color=c, lw=lw / 2)
    for model, _, ls, lw in runs if len(runs) > 1 else ():  # which line is which model
        ax[1].plot([], [], ls, color="0.3", lw=lw, label=model)
    ax[0].set_xlabel("y (mm)")
    ax[0].set_ylabel("x (mm)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_title("from above")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("y (mm)")
    ax[1].set_ylabel("height z (mm)")
    ax[1].set_title("end-on view" + ("" if len(runs) > 1 else " (rod model)"))
    if len(runs) > 1:
        ax[1].legend(fontsize=7)
    fig.suptitle(f"{name}: {title}" + (" (quick settings)" if quick else ""), fontsize=10)
    return _save(plt, fig, out, name)
