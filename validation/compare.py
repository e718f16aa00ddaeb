"""Run one scene in both models and hold them side by side.

    stimroll compare NAME|FILE [--mesh PRESET] [--out DIR] [--set key=value ...]

Both models read the same Scene and the same eigenstrain law, and are measured by the
same code (`rodmodel.measures.rolling_measures`), so a difference here is a difference
of the models (or of their numerical settings), not of bookkeeping.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rodmodel.measures import ground_coordinates, mass_centre
from rodmodel.output import jsonable
from rodmodel.scene import Scene

COMPARED = ("mean_velocity", "steady_velocity", "spin_rate", "heading_change",
            "radius_of_curvature")
POWER = ("stimulus", "viscous", "contact")  # W, averaged over the last steady window


def relative_difference(rod: float, ref: float) -> float:
    """(rod - ref) / |ref|; nan when the reference is zero or not finite."""
    if not (math.isfinite(rod) and math.isfinite(ref)) or ref == 0:
        return math.nan
    return (rod - ref) / abs(ref)


def compare(scene: Scene, mesh: str | None = None, progress: bool = False,
            out: Path | None = None) -> dict:
    """Run `scene` with the rod model and fem3d; returns the comparison table (SI)."""
    from fem3d.simulate import simulate as simulate_fem
    from rodmodel.simulation import simulate as simulate_rod

    rod = simulate_rod(scene, progress=progress)
    fem = simulate_fem(scene, mesh=mesh, progress=progress,
                       out=None if out is None else Path(out) / "fem3d")
    rows = {k: {"rod": rod.measures.get(k, math.nan), "fem3d": fem.measures.get(k, math.nan)}
            for k in COMPARED}
    # the power budgets over the last steady window: why each model rolls this fast
    pr, pf = rod.mean_power(), fem.mean_power()
    for k in POWER:
        rows[f"power_{k}"] = {"rod": pr.get(k, math.nan), "fem3d": pf.get(k, math.nan)}
    for r in rows.values():
        r["relative_difference"] = relative_difference(r["rod"], r["fem3d"])
    table = {"scene": scene.name, "rod_run_time_s": rod.run_time,
             "fem3d_run_time_s": fem.run_time, "rows": rows}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "compare.json").write_text(json.dumps(jsonable(table), indent=2))
        plot_paths(rod, fem, scene, out / "compare.png")
    return table


def plot_paths(rod, fem, scene: Scene, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for res, label in ((rod, "rod model"), (fem, "fem3d")):
        g = ground_coordinates(mass_centre(res.x), scene) * 1e3
        ax[0].plot(g[:, 1], g[:, 0], label=label)
        ax[1].plot(res.t, np.linalg.norm(g - g[0], axis=1), label=label)
    ax[0].set_xlabel("across / uphill y (mm)")
    ax[0].set_ylabel("along x (mm)")
    ax[0].set_title("centre-of-mass paths")
    ax[1].set_xlabel("time (s)")
    ax[1].set_ylabel("CM distance on the ground (mm)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(scene.name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def print_table(table: dict) -> None:
    units = {"mean_velocity": ("mm/s", 1e3), "steady_velocity": ("mm/s", 1e3),
             "spin_rate": ("rad/s", 1.0), "heading_change": ("deg", 180 / math.pi),
             "radius_of_curvature": ("mm", 1e3),
             **{f"power_{k}": ("uW", 1e6) for k in POWER}}
    print(f"{'':22s}{'rod model':>12s}{'fem3d':>12s}{'difference':>12s}")
    for k, r in table["rows"].items():
        u, f = units[k]
        d = r["relative_difference"]
        print(f"{k + ' (' + u + ')':22s}{r['rod'] * f:12.4g}{r['fem3d'] * f:12.4g}"
              f"{'' if math.isnan(d) else f'{100 * d:+.1f} %':>12s}")
    print(f"run time: rod {table['rod_run_time_s']:.1f} s, fem3d {table['fem3d_run_time_s']:.1f} s")
