"""Run time against error for the rod model, with the Pareto front marked.

    python -m validation.pareto [--elements 8 16 32] [--rtol 1e-3 1e-4 1e-5]
        [--integrators ros34pw2 kvaerno3] [--reference-elements 64] [--out DIR]

The light-angle scene (60 deg) runs from rest until its velocity is steady (the scene's
own stop rule), once per setting (elements x tolerance x integrator). The error of a
setting is the relative difference of its steady velocity from the reference: the
Richardson extrapolation of three runs at rtol 1e-6 with n/4, n/2 and n elements
(n = --reference-elements), with the observed order (the finest run when the three are
not monotone). The friction regularisation is held at the scene's value (its own error
is in the README). Each setting is run twice and the second run is timed, so
the wall time excludes compilation (reported separately). A setting is on the Pareto
front when no other setting is both faster and more accurate. Writes ``pareto.csv``,
``pareto.md`` and ``pareto.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import time
from pathlib import Path

import numpy as np

from rodmodel.scene import builtin_scene, with_updates
from validation.compare import relative_difference

FIELDS = ("integrator", "elements", "rtol", "velocity_mm_s", "error", "wall_s",
          "compile_s", "steps", "simulated_s", "status", "pareto")


def pareto_front(wall, error) -> np.ndarray:
    """(n,) bool: points that no other point beats in both wall time and error (ties in
    one and better in the other count as beating)."""
    wall, error = np.asarray(wall, float), np.asarray(error, float)
    better_or_equal = (wall[None, :] <= wall[:, None]) & (error[None, :] <= error[:, None])
    strictly = (wall[None, :] < wall[:, None]) | (error[None, :] < error[:, None])
    return ~np.any(better_or_equal & strictly, axis=1)


def richardson(values) -> tuple[float, float]:
    """Extrapolated limit and observed order from values at h, h/2, h/4 (coarse first).
    Falls back to the finest value (order nan) when the differences are not monotone."""
    a, b, c = values
    d1, d2 = b - a, c - b
    if d1 == 0 or d2 == 0 or d2 / d1 <= 0 or abs(d2 / d1) >= 1:
        return float(c), float("nan")
    ratio = d1 / d2
    return float(c + d2 / (ratio - 1.0)), float(np.log2(ratio))


def _timed(scene, measure: str) -> dict:
    from rodmodel.simulation import simulate

    t0 = time.perf_counter()
    simulate(scene, progress=False)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = simulate(scene, progress=False)
    wall = time.perf_counter() - t0
    return dict(velocity_mm_s=1e3 * r.measures[measure], wall_s=wall,
                compile_s=max(first - wall, 0.0), steps=r.steps,
                simulated_s=float(r.t[-1]), status=r.status)


def study(scene, elements, rtols, integrators, reference_elements: int,
          measure: str = "steady_velocity", log=print) -> tuple[dict, list[dict]]:
    """The reference row and one row per setting (dicts with FIELDS)."""
    levels = [reference_elements // 4, reference_elements // 2, reference_elements]
    ref_runs = [_timed(with_updates(scene, {"rod_model.n_elements": n,
                                            "rod_model.rtol": 1e-6}), measure)
                for n in levels]
    v_ref, order = richardson([r["velocity_mm_s"] for r in ref_runs])
    ref = dict(ref_runs[-1], velocity_mm_s=v_ref, integrator=scene.rod_model.integrator,
               elements=reference_elements, rtol=1e-6, error=0.0, order=order)
    log(f"reference: {v_ref:.5f} mm/s (extrapolated from {levels} elements at rtol "
        f"1e-6: " + ", ".join(f"{r['velocity_mm_s']:.5f}" for r in ref_runs)
        + f"; observed order {order:.2f})")
    rows = []
    for integ, n, rtol in itertools.product(integrators, elements, rtols):
        s = with_updates(scene, {"rod_model.integrator": integ, "rod_model.n_elements": n,
                                 "rod_model.rtol": rtol})
        row = dict(integrator=integ, elements=n, rtol=rtol, **_timed(s, measure))
        row["error"] = abs(relative_difference(row["velocity_mm_s"], ref["velocity_mm_s"]))
        rows.append(row)
        log(f"{integ:9s} {n:3d} el. rtol {rtol:.0e}: {row['velocity_mm_s']:.5f} mm/s, "
            f"error {100 * row['error']:.3f}%, {row['wall_s']:.2f} s wall "
            f"({row['steps']} steps, {row['status']})")
    front = pareto_front([r["wall_s"] for r in rows], [r["error"] for r in rows])
    for r, on in zip(rows, front):
        r["pareto"] = bool(on)
    return ref, rows


def write(ref: dict, rows: list[dict], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "pareto.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows([{**ref, "pareto": ""}] + rows)
    lines = [f"Reference: {ref['velocity_mm_s']:.5f} mm/s (Richardson extrapolation to "
             f"{ref['elements']}/4, /2, {ref['elements']} elements at rtol {ref['rtol']:.0e}, "
             f"{ref['integrator']}; observed order {ref['order']:.2f}).", "",
             "| integrator | elements | rtol | velocity mm/s | error % | wall s | steps | "
             "Pareto |", "|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: r["wall_s"]):
        lines.append(f"| {r['integrator']} | {r['elements']} | {r['rtol']:.0e} | "
                     f"{r['velocity_mm_s']:.5f} | {100 * r['error']:.3f} | "
                     f"{r['wall_s']:.2f} | {r['steps']} | {'yes' if r['pareto'] else ''} |")
    (out / "pareto.md").write_text("\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    markers = dict(zip(sorted({r["integrator"] for r in rows}), "os^v"))
    for integ, mk in markers.items():
        sel = [r for r in rows if r["integrator"] == integ]
        ax.scatter([r["wall_s"] for r in sel], [max(r["error"], 1e-6) for r in sel],
                   marker=mk, label=integ, zorder=3)
        for r in sel:
            ax.annotate(f"{r['elements']}/{r['rtol']:.0e}", (r["wall_s"], max(r["error"], 1e-6)),
                        fontsize=6, xytext=(3, 2), textcoords="offset points")
    front = sorted((r for r in rows if r["pareto"]), key=lambda r: r["wall_s"])
    ax.plot([r["wall_s"] for r in front], [max(r["error"], 1e-6) for r in front], "k--",
            lw=1, label="Pareto front", zorder=2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time after compile (s)")
    ax.set_ylabel("relative error of the steady velocity")
    ax.set_title("rod model: run time against error (labels: elements/rtol)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "pareto.png", dpi=150)
    plt.close(fig)
    return [out / "pareto.csv", out / "pareto.md", out / "pareto.png"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="light-angle")
    ap.add_argument("--elements", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--rtol", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5])
    ap.add_argument("--integrators", nargs="+", default=["ros34pw2", "kvaerno3"])
    ap.add_argument("--reference-elements", type=int, default=64)
    ap.add_argument("--measure", default="steady_velocity",
                    choices=["steady_velocity", "mean_velocity"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene override, as for stimroll run (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("pareto"))
    args = ap.parse_args(argv)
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
        for integ, n, rtol in itertools.product(args.integrators, args.elements, args.rtol):
            with_updates(scene, {"rod_model.integrator": integ, "rod_model.n_elements": n,
                                 "rod_model.rtol": rtol})
    except SceneError as err:
        ap.error(str(err))
    ref, rows = study(scene, args.elements, args.rtol, args.integrators,
                      args.reference_elements, args.measure)
    for p in write(ref, rows, args.out):
        print(p)


if __name__ == "__main__":
    main()
