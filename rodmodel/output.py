"""Run directories: summary.json, trajectory.npz and PNG plots; the one-screen summary."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .measures import ground_coordinates, mass_centre
from .scene import scene_to_dict, scene_to_toml


def jsonable(v):
    """v with non-finite floats as strings (valid JSON)."""
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    return v


def write_run(result, out: Path) -> Path:
    """Write summary.json, scene.toml, trajectory.npz and plots into `out` (either
    model's result: it needs .summary(), .scene, .t, .x and .trajectory_arrays())."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary()
    summary["scene_definition"] = scene_to_dict(result.scene)
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
    (out / "scene.toml").write_text(scene_to_toml(result.scene))
    np.savez_compressed(out / "trajectory.npz", **result.trajectory_arrays())
    if len(result.t) >= 2:
        plot_run(result, out)
    return out


def plot_run(result, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = result.scene
    mm = 1e3
    g = ground_coordinates(mass_centre(result.x), scene) * mm
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    ax[0].plot(g[:, 1], g[:, 0], "-", color="C0")
    ax[0].plot(g[0, 1], g[0, 0], "o", color="C0", label="start")
    ax[0].plot(g[-1, 1], g[-1, 0], "s", color="C3", label="end")
    n_snap = min(6, len(result.t))
    for k, i in enumerate(np.linspace(0, len(result.t) - 1, n_snap).astype(int)):
        c = ground_coordinates(result.x[i], scene) * mm
        ax[0].plot(c[:, 1], c[:, 0], "-", lw=2, alpha=0.35 + 0.65 * k / max(n_snap - 1, 1),
                   color="k", label="rod" if k == 0 else None)
    ax[0].set_xlabel("across / uphill y (mm)")
    ax[0].set_ylabel("along x (mm)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_title("centre-of-mass path and rod snapshots (ground plane)")
    ax[0].legend(loc="best", fontsize=8)
    dist = np.linalg.norm(g - g[0], axis=1)
    ax[1].plot(result.t, dist, label="CM distance on the ground (mm)")
    ax[1].plot(result.t, g[:, 1] - g[0, 1], "--", label="CM across/uphill y (mm)")
    ax[1].set_xlabel("time (s)")
    ax[1].set_title(f"{scene.name}: steady velocity "
                    f"{result.measures.get('steady_velocity', float('nan')) * mm:.3g} mm/s")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "cm_path.png", dpi=110)
    plt.close(fig)

    if hasattr(result, "power"):  # the rod model's power budget: why it rolls this fast
        P, t = result.power(), result.budget_t  # at the steps of a single run
        fig, axp = plt.subplots(figsize=(7, 4))
        uw = 1e6
        axp.plot(t, P["stimulus"] * uw, label="drive: stress power on the eigenstrain")
        axp.plot(t, -P["viscous"] * uw, label="Kelvin-Voigt dissipation (-)")
        axp.plot(t, P["contact"] * uw, label="ground: friction and contact")
        if np.any(P["push"]):
            axp.plot(t, P["push"] * uw, label="push")
        axp.set_xlabel("time (s)")
        axp.set_ylabel("power (uW)")
        axp.set_title(f"{scene.name}: power budget")
        axp.legend(fontsize=8)
        axp.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "power.png", dpi=110)
        plt.close(fig)

    fig = plt.figure(figsize=(6, 4.5))
    ax3 = fig.add_subplot(projection="3d")
    for k, i in enumerate(np.linspace(0, len(result.t) - 1, n_snap).astype(int)):
        x = result.x[i] * mm
        ax3.plot(x[:, 0], x[:, 1], x[:, 2], "-", color=plt.cm.viridis(k / max(n_snap - 1, 1)),
                 label=f"t = {result.t[i]:.2f} s")
    ax3.set_xlabel("x (mm)")
    ax3.set_ylabel("y (mm)")
    ax3.set_zlabel("z (mm)")
    ax3.set_title("rod snapshots")
    ax3.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "snapshots.png", dpi=110)
    plt.close(fig)


def per_turn_note(m: dict) -> str:
    """How far a rod rolls per radian of spin and where it stands, from its measures,
    e.g. "0.0805 mm per rad of spin; the feet 3.18 mm from the middle, turned 74.4 deg
    from square: R cos = 0.078 mm" (measures.feet)."""
    return (f"{m['rolling_per_turn'] * 1e3:.4g} mm per rad of spin; the feet "
            f"{m['feet_distance'] * 1e3:.3g} mm from the middle, turned "
            f"{math.degrees(m['feet_turn']):.1f} deg from square: R cos = "
            f"{m['feet_rolling_per_turn'] * 1e3:.4g} mm")


def print_summary(result, out: Path | None = None) -> None:
    m = result.measures
    mm = 1e3
    d = m.get("rolling_direction", [0.0, 0.0])
    lines = [
        f"scene            {result.scene.name}   ({result.status}: {result.message or 'ran to the end'})",
        f"simulated        {m.get('duration', 0.0):.4g} s in {result.run_time:.2f} s wall "
        f"(+ {result.compile_time:.1f} s compile and first chunk), {result.steps} steps "
        f"({result.rejected_steps} rejected)",
        f"mean velocity    {m.get('mean_velocity', 0.0) * mm:.4g} mm/s  "
        f"(CM displacement on the ground / duration)",
        f"steady velocity  {m.get('steady_velocity', 0.0) * mm:.4g} mm/s  "
        f"over the last {result.scene.run.steady_window:g} s",
        f"direction        ({d[0]:+.3f} along x, {d[1]:+.3f} across/uphill y)",
        f"spin rate        {m.get('spin_rate', 0.0):.4g} rad/s about the rod axis",
        f"heading change   {math.degrees(m.get('heading_change', 0.0)):+.2f} deg "
        f"(counter-clockwise seen from above)",
        f"curvature radius {m.get('radius_of_curvature', math.inf) * mm:.4g} mm (3D), "
        f"{m.get('ground_radius_of_curvature', math.inf) * mm:.4g} mm (on the ground)",
        f"lift             {m.get('lift', math.nan) * mm:.3g} mm (highest point above a "
        f"lying rod's axis)",
    ]
    if math.isfinite(m.get("feet_turn", math.nan)):
        lines.append(f"rolling per turn {per_turn_note(m)}")
    power = result.summary().get("power_W") if hasattr(result, "mean_power") else None
    if power:
        uw = 1e6
        lines.append(f"power budget     drive {power['stimulus'] * uw:.4g} uW = viscous "
                     f"{power['viscous'] * uw:.4g} uW + friction/contact "
                     f"{-power['contact'] * uw:.4g} uW + d(energy)/dt (last window)")
    if out is not None:
        lines.append(f"written          {out}/summary.json, trajectory.npz, cm_path.png, "
                     "snapshots.png" + (", power.png" if power else ""))
    print("\n".join(lines))
