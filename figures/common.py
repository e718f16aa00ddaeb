"""Shared pieces of the figure scripts: parameter curves from rod-model maps, and rod
snapshots of a scene. Each figNN.py states what it plots and what the paper reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rodmodel.scene import builtin_scene, with_updates

# reduced settings for the test suite: few elements, short runs (shapes only, not values)
QUICK = {"rod_model.n_elements": 8, "run.duration": "0.1 s", "run.stop_when_steady": False,
         "run.output_interval": "0.02 s"}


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
    from validation.maps import parse_vary, run_map

    s = scene(scene_name, quick, **(extra or {}))
    axis = parse_vary(s, vary)
    ds = run_map(s, [axis], method=map_method(quick))
    x = np.asarray(ds[axis.key]) if x_of is None else x_of(ds)
    v = np.asarray(ds["steady_velocity"]) * 1e3
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(x, v, "o-", label="stimroll rod model")
    for i, (px, pv, lab) in enumerate(paper_points):
        ax.plot([px], [pv], "r*", ms=12, label=lab if i == 0 else None)
    path = _finish_velocity_plot(plt, fig, ax, name, xlabel, quick, paper_note, out)
    ds.to_dataframe().to_csv(out / f"{name}.csv")
    return path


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
    rows = []
    for D in diameters_mm:
        s = scene(scene_name, quick, **{"rod.diameter": f"{D} mm"})
        axis = parse_vary(s, "heat.amplitude=" + ",".join(str(a) for a in amplitudes))
        ds = run_map(s, [axis], method=map_method(quick))
        rc = np.asarray(ds["radius_of_curvature"]) * 1e3
        v = np.asarray(ds["steady_velocity"]) * 1e3
        ax.plot(rc, v, "o-", label=f"D = {D} mm")
        rows += [(D, a, r, vv) for a, r, vv in zip(amplitudes, rc, v)]
    path = _finish_velocity_plot(plt, fig, ax, name, "radius of curvature (mm)", quick, note,
                                 out)
    np.savetxt(out / f"{name}.csv", np.array(rows), delimiter=",",
               header="diameter_mm,amplitude,radius_of_curvature_mm,steady_velocity_mm_s")
    return path


def snapshots(name: str, scene_name: str, out: Path, quick: bool = False,
              title: str = "") -> Path:
    """Rod-model snapshots of a scene: ground-plane view and side view over time
    (the paper's Figs. 3-8 show 3D FE snapshots; fem3d will add those)."""
    from rodmodel.measures import ground_coordinates
    from rodmodel.simulation import simulate

    r = simulate(scene(scene_name, quick))
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    n = min(8, len(r.t))
    for k, i in enumerate(np.linspace(0, len(r.t) - 1, n).astype(int)):
        c = plt.cm.viridis(k / max(n - 1, 1))
        g = ground_coordinates(r.x[i], r.scene) * 1e3
        ax[0].plot(g[:, 1], g[:, 0], color=c, lw=2, label=f"t = {r.t[i]:.2f} s")
        ax[1].plot(r.x[i][:, 1] * 1e3, r.x[i][:, 2] * 1e3, color=c, lw=1)
    ax[0].set_xlabel("y (mm)")
    ax[0].set_ylabel("x (mm)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_title("from above")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("y (mm)")
    ax[1].set_ylabel("height z (mm)")
    ax[1].set_title("end-on view")
    fig.suptitle(f"{name}: {title}" + (" (quick settings)" if quick else ""), fontsize=10)
    return _save(plt, fig, out, name)
