"""Stability stress tests of both models: sweeps far from the paper's rod.

    python -m validation.stress [--sweeps stiffness density ...] [--elements 16]
        [--duration "0.5 s"] [--out DIR]
    python -m validation.stress --model fem3d [--mesh 16x1x14] [--duration "0.1 s"] ...

Each sweep varies one field of the light-angle scene (60 deg) over a wide range
(Young's modulus 1 MPa-1 GPa, density 1e3-1e6 kg/m^3, slenderness L/D 10-250,
eigenstrain amplitude up to 0.3, friction 0-1, step-size tolerance 1e-2-1e-5) and runs
every point twice: at the sweep's settings and refined (rod model: twice the elements,
rtol / 10; fem3d: a quarter of the step tolerance on the same mesh, so its mesh error
is not in the check: see the README's mesh table for that). A point is

- ``ok`` when both runs complete and their mean velocities agree within 5% (or within
  0.1% of the scene's speed scale R / t_ref, when the rod hardly moves);
- ``failed`` when a run stopped with an error (blow-up, step-size collapse, runaway
  energy): the error message is recorded, and the kept trajectory must be finite;
- ``unconverged`` when both complete but disagree: the result at those settings is not
  to be trusted, which this table says instead of the result saying nothing.
- ``refused`` (fem3d) when the 3D model refuses the scene before any compute (e.g. a mesh
  whose layers cannot follow the rod's curl): the error message is recorded.

Writes ``stress.csv``, ``stress.md`` and ``stress.png`` (mean velocity against the swept
value, failures marked) to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rodmodel.scene import SceneError, builtin_scene, with_updates

AGREE = 0.05  # base against refined mean velocity
FLOOR = 1e-3  # of the speed scale R / t_ref: absolute agreement, for rods that hardly move


@dataclass(frozen=True)
class Sweep:
    name: str
    key: str
    values: tuple  # scene values, with units where the field has them
    numeric: tuple  # the same, as numbers for the plot axis
    unit: str


def _slenderness(diameter_mm: float, ratios=(10, 30, 100, 250)) -> Sweep:
    return Sweep("slenderness", "rod.length", tuple(f"{r * diameter_mm:g} mm" for r in ratios),
                 ratios, "L/D")


SWEEPS = {
    "stiffness": Sweep("stiffness", "rod.youngs_modulus",
                       ("1 MPa", "10 MPa", "100 MPa", "1 GPa"), (1e6, 1e7, 1e8, 1e9), "Pa"),
    "density": Sweep("density", "rod.density", ("1e3 kg/m^3", "1e4 kg/m^3", "1e5 kg/m^3",
                                                "1e6 kg/m^3"), (1e3, 1e4, 1e5, 1e6), "kg/m^3"),
    "slenderness": _slenderness(0.58),
    "amplitude": Sweep("amplitude", "light.amplitude", (-0.01, -0.05, -0.1, -0.19, -0.3),
                       (0.01, 0.05, 0.1, 0.19, 0.3), "|eps*|"),
    "friction": Sweep("friction", "ground.friction", (0.0, 0.1, 0.5, 1.0),
                      (0.0, 0.1, 0.5, 1.0), "mu"),
    "tolerance": Sweep("tolerance", "rod_model.rtol", (1e-2, 1e-3, 1e-4, 1e-5),
                       (1e-2, 1e-3, 1e-4, 1e-5), "rtol"),
}

FIELDS = ("sweep", "value", "status", "velocity_mm_s", "refined_velocity_mm_s",
          "difference", "wall_s", "message")


def classify(base, fine, speed_scale: float) -> tuple[str, float, str]:
    """(status, relative difference, message) of a point from its two runs
    (RodResults, or anything with .status, .message, .measures, .x)."""
    for r, label in ((base, "run"), (fine, "refined run")):
        if r.status == "failed":
            if not np.all(np.isfinite(r.x)):
                return "BROKEN", float("nan"), f"{label} kept non-finite states: {r.message}"
            return "failed", float("nan"), f"{label}: {r.message}"
    vb, vf = base.measures["mean_velocity"], fine.measures["mean_velocity"]
    diff = abs(vb - vf) / max(abs(vf), FLOOR * speed_scale / AGREE)
    if diff <= AGREE:
        return "ok", diff, ""
    return "unconverged", diff, (f"settings and refined differ by {100 * diff:.1f}% "
                                 f"({1e3 * vb:.4g} vs {1e3 * vf:.4g} mm/s)")


MODELS = ("rod", "fem3d")


def refined_pair(s, model: str):
    """The point's two scenes: as given and refined (module doc)."""
    if model == "fem3d":
        return s, with_updates(s, {"fem3d.step_tolerance": s.fem3d.step_tolerance / 4})
    from .report import refined

    return s, with_updates(refined(s), {"rod_model.slip_speed": s.rod_model.slip_speed})


def run_sweep(scene, sweep: Sweep, log=print, model: str = "rod") -> list[dict]:
    from rodmodel.rod import reference_time
    from rodmodel.simulation import SimulationError

    if model == "fem3d":
        from fem3d.simulate import simulate
        rod_only = {}
    else:
        from rodmodel.simulation import simulate
        rod_only = {"budget": False}  # the sweep reports the motion only

    rows = []
    for value, num in zip(sweep.values, sweep.numeric):
        s = with_updates(scene, {sweep.key: value})
        caveats = []
        if model == "fem3d":  # a scene the 3D model refuses is a result, not a crash
            from fem3d.simulate import check_supported

            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    check_supported(s)
                caveats = [str(w.message) for w in caught]
            except SceneError as err:
                rows.append(dict(sweep=sweep.name, value=num, status="refused",
                                 velocity_mm_s=float("nan"), refined_velocity_mm_s=float("nan"),
                                 difference=float("nan"), wall_s=0.0, message=str(err)))
                log(f"{sweep.name:12s} {value!s:>12}: refused     {err}")
                continue
        t0 = time.perf_counter()
        runs = []
        with warnings.catch_warnings():
            # the mesh caveats above, said once in the row
            warnings.filterwarnings("ignore", message="fem3d.mesh:")
            for sc in refined_pair(s, model):
                try:
                    runs.append(simulate(sc, progress=False, **rod_only))
                except SimulationError as err:  # keeps the good part in err.result
                    runs.append(err.result)
        wall = time.perf_counter() - t0
        status, diff, msg = classify(*runs, s.rod.radius / reference_time(s))
        msg = "; ".join([m for m in [msg] + caveats if m])
        row = dict(sweep=sweep.name, value=num, status=status,
                   velocity_mm_s=1e3 * runs[0].measures.get("mean_velocity", float("nan")),
                   refined_velocity_mm_s=1e3 * runs[1].measures.get("mean_velocity",
                                                                   float("nan")),
                   difference=diff, wall_s=wall, message=msg)
        rows.append(row)
        log(f"{sweep.name:12s} {value!s:>12}: {status:11s} {row['velocity_mm_s']:.4g} / "
            f"{row['refined_velocity_mm_s']:.4g} mm/s  {wall:.1f} s  {msg}")
    return rows


def write(rows: list[dict], out: Path, settings: str, model: str = "rod") -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "stress.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    how = ("fem3d stress sweeps ({}; refined: step tolerance / 4, same mesh)" if model == "fem3d"
           else "Rod model stress sweeps ({}; refined: 2x elements, rtol / 10)")
    lines = [how.format(settings) + ".", "",
             "| sweep | value | status | mean v mm/s | refined mm/s | difference | wall s | "
             "message |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        d = "" if np.isnan(r["difference"]) else f"{100 * r['difference']:.2f}%"
        lines.append(f"| {r['sweep']} | {r['value']:g} | {r['status']} | "
                     f"{r['velocity_mm_s']:.4g} | {r['refined_velocity_mm_s']:.4g} | {d} | "
                     f"{r['wall_s']:.1f} | {r['message']} |")
    (out / "stress.md").write_text("\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["sweep"] for r in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.0), squeeze=False)
    for ax, name in zip(axes[0], names):
        sel = [r for r in rows if r["sweep"] == name]
        x = np.array([r["value"] for r in sel], float)
        ok = np.array([r["status"] == "ok" for r in sel])
        v = np.array([r["velocity_mm_s"] for r in sel], float)
        ax.plot(x[ok], v[ok], "o-", label="ok")
        bad = ~ok
        ax.plot(x[bad], np.where(np.isfinite(v[bad]), v[bad], 0.0), "rx", ms=9,
                label="failed / unconverged / refused")
        if np.all(x > 0) and x.max() / x.min() > 50:
            ax.set_xscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(SWEEPS[name].unit if name in SWEEPS else "value", fontsize=8)
    axes[0][0].set_ylabel("mean velocity (mm/s)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "stress.png", dpi=130)
    plt.close(fig)
    return [out / "stress.csv", out / "stress.md", out / "stress.png"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sweeps", nargs="+", default=None, metavar="NAME",
                    help=f"any of {', '.join(SWEEPS)} (default: all; fem3d: all but "
                         "tolerance)")
    ap.add_argument("--model", choices=MODELS, default="rod")
    ap.add_argument("--elements", type=int, default=16, help="rod model elements")
    ap.add_argument("--mesh", default="16x1x14", help="fem3d mesh (preset or AxRxL)")
    ap.add_argument("--duration", default=None,
                    help="simulated from rest (default 0.5 s rod model, 0.1 s fem3d)")
    ap.add_argument("--out", type=Path, default=Path("stress"))
    args = ap.parse_args(argv)
    if args.sweeps is None:
        args.sweeps = [n for n in SWEEPS if args.model == "rod" or n != "tolerance"]
    unknown = [s for s in args.sweeps if s not in SWEEPS]
    if unknown:
        ap.error(f"--sweeps: unknown {unknown}; choose from {list(SWEEPS)}")
    if args.elements < 2:
        ap.error("--elements: at least 2")
    if args.model == "fem3d" and "tolerance" in args.sweeps:
        ap.error("--sweeps tolerance: the rod model's rtol; fem3d's step is its own refined run")
    duration = args.duration or ("0.1 s" if args.model == "fem3d" else "0.5 s")
    scene = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": args.elements, "run.duration": duration,
        "run.stop_when_steady": False, "fem3d.mesh": args.mesh, "fem3d.write_fields": False})
    if args.model == "fem3d":
        from fem3d.mesh import resolve_mesh

        try:
            resolve_mesh(args.mesh, scene.rod.length, scene.rod.radius)
        except ValueError as err:
            ap.error(f"--mesh: {err}")
    for name in args.sweeps:  # every point validates before any compute
        for value in SWEEPS[name].values:
            with_updates(scene, {SWEEPS[name].key: value})
    rows = [row for name in args.sweeps
            for row in run_sweep(scene, SWEEPS[name], model=args.model)]
    size = f"mesh {args.mesh}" if args.model == "fem3d" else f"{args.elements} elements"
    for p in write(rows, args.out, f"light-angle 60 deg, {size}, {duration} from rest",
                   model=args.model):
        print(p)


if __name__ == "__main__":
    main()
