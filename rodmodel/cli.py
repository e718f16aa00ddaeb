"""`stimroll` command line: list, show and run scenes.

    stimroll scenes                      list the built-in scenes
    stimroll show NAME                   print a scene as TOML (to copy and edit)
    stimroll run NAME|FILE [--out DIR] [--set key=value ...] [--quiet]
    stimroll steady NAME|FILE [--set ...]  steady rolling as a relative equilibrium
    stimroll map NAME|FILE --vary KEY=START:STOP:COUNT [--vary ...] [--method steady|simulate]
    stimroll figures [fig11 ...] [--quick] [--fem3d MESH]  regenerate the paper's figures
    stimroll fem NAME|FILE ...           the 3D reference (fem3d)
    stimroll compare NAME|FILE ...       both models on the same scene
    stimroll validate [fig11 ...] [--fem-mesh PRESET] [--quick]  the validation report
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from pathlib import Path

from .scene import SceneError, catalogue, load_scene, scene_to_toml, with_updates


def parse_sets(items: list[str]) -> dict:
    """["rod.length=8 mm", "rod_model.n_elements=40"] -> {key: value} (TOML values or
    plain strings such as '8 mm')."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise SceneError(f"--set {item!r}: expected key=value, e.g. rod.length='8 mm'")
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        out[key.strip()] = value
    return out


def _scene(args):
    scene = load_scene(args.scene)
    return with_updates(scene, parse_sets(args.set)) if args.set else scene


def cmd_scenes(args) -> int:
    cat = catalogue()
    width = max(len(n) for n in cat)
    for name, desc in cat.items():
        print(f"{name:<{width}}  {desc}")
    return 0


def cmd_show(args) -> int:
    print(scene_to_toml(_scene(args)), end="")
    return 0


def cmd_run(args) -> int:
    _enable_compilation_cache()
    from .output import print_summary, write_run
    from .simulation import SimulationError, simulate

    scene = _scene(args)
    out = Path(args.out or Path("runs") / scene.name)
    try:
        result = simulate(scene, progress=not args.quiet)
    except SimulationError as err:
        write_run(err.result, out)
        print(f"error: {err}\n(the trajectory up to the last good state is in {out})",
              file=sys.stderr)
        return 2
    write_run(result, out)
    print_summary(result, out)
    return 0


def cmd_map(args) -> int:
    _enable_compilation_cache()
    from validation.maps import parse_vary, run_map, write_map

    scene = _scene(args)
    if not args.vary:
        raise SceneError("map: give at least one --vary KEY=START:STOP:COUNT")
    axes = [parse_vary(scene, spec) for spec in args.vary]  # all validated before compute
    n = 1
    for a in axes:
        n *= len(a.values)
    print(f"map of {scene.name}: {n} scenes, " + ", ".join(
        f"{a.key} = {a.values[0]:g}..{a.values[-1]:g} {a.unit} ({len(a.values)})" for a in axes))
    ds = run_map(scene, axes, progress=not args.quiet, batch_size=args.batch_size,
                 method=args.method)
    out = Path(args.out or Path("runs") / f"{scene.name}-map")
    files = write_map(ds, out)
    print(f"run time {ds.attrs['run_time_s']:.1f} s (+ {ds.attrs['compile_time_s']:.1f} s "
          f"compile and first chunks); wrote " + ", ".join(str(f) for f in files))
    return 0


def cmd_steady(args) -> int:
    _enable_compilation_cache()
    import json

    from .output import per_turn_note
    from .steady import solve_steady

    scene = _scene(args)
    viscosity = None
    for flag, given in (("--section-elasticity", args.section_elasticity),
                        ("--section-lag", args.section_lag),
                        ("--section-stations", args.section_stations != "0.5")):
        if given and not args.section_viscosity:
            raise SceneError(f"{flag} needs --section-viscosity AROUNDxRINGS (the slice the "
                             "factors come from), e.g. --section-viscosity 24x3")
    try:
        stations = tuple(float(x) for x in args.section_stations.split(","))
    except ValueError:
        raise SceneError(f"--section-stations {args.section_stations!r}: expected "
                         "fractions of the length separated by commas, e.g. 0.5,0.7,0.9")
    if args.section_viscosity:
        from validation.section import slice_viscosity

        def report(h):
            if not args.quiet:
                print(f"  bending_viscosity {h['factor']:.4f}, bending_elasticity "
                      f"{h['elastic_factor']:.4f}, elastic_lag {1e3 * h['elastic_lag']:.3g} "
                      f"ms: {h['velocity'] * 1e3:.4g} mm/s, "
                      f"the 3D section's viscous / uniaxial couple {h['ratio']:.4f} "
                      f"(its elastic / the rod law's {h['elastic_ratio']:.4f})", flush=True)

        what = ("couples" if args.section_elasticity or args.section_lag else
                "viscous couple")
        print(f"{scene.name}: the 3D section's {what} (slice {args.section_viscosity}, "
              "finite section law), to a fixed point ...", flush=True)
        try:
            viscosity = slice_viscosity(scene, args.section_viscosity, progress=report,
                                        elastic=args.section_elasticity or args.section_lag,
                                        lag=args.section_lag, stations=stations)
        except ValueError as exc:  # refused before any compute
            raise SceneError(f"--section-viscosity: {exc}") from None
        except RuntimeError as exc:  # no steady rolling, or no fixed point
            print(f"error: {exc}", file=sys.stderr)
            return 1
        scene = with_updates(scene, {"rod_model.section_law": "finite",
                                     "rod_model.bending_viscosity": viscosity["factor"],
                                     "rod_model.bending_elasticity":
                                         viscosity["elastic_factor"],
                                     "rod_model.elastic_lag": viscosity["elastic_lag"]})
    sol = solve_steady(scene)
    out = Path(args.out or Path("runs") / f"{scene.name}-steady")
    out.mkdir(parents=True, exist_ok=True)
    summary = sol.summary()
    if viscosity:
        summary["section_viscosity"] = {k: viscosity[k] for k in
                                        ("factor", "elastic_factor", "elastic_lag",
                                         "iterations", "mesh")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    m = sol.measures
    print(f"{scene.name}: steady state {sol.status} ({sol.iterations} Newton iterations, "
          f"residual {sol.residual:.1e}, {sol.run_time:.2f} s)")
    if m:
        print(f"  velocity         {m['steady_velocity'] * 1e3:.4g} mm/s toward "
              f"{math.degrees(m['rolling_direction_angle']):.1f} deg (ground frame)\n"
              f"  spin             {m['spin_rate']:.4g} rad/s\n"
              f"  radius of curv.  {m['radius_of_curvature'] * 1e3:.4g} mm\n"
              f"  lift             {m['lift'] * 1e3:.3g} mm (highest point above a lying "
              f"rod's axis)\n"
              f"  rolling per turn {per_turn_note(m)}\n"
              f"  fastest growth   {sol.growth_rate:.3g} /s (stable: no mode grows e-fold "
              f"within the run's {scene.run.duration:g} s)\n"
              f"  settling time    {m['settling_time']:.3g} s (slowest mode's decay)")
        if math.isfinite(sol.odd_growth_rate):
            print(f"  mirror-odd modes {sol.odd_growth_rate:.3g} /s (a symmetric run excites "
                  "them only by round-off)")
    if viscosity:
        taken = ("all three" if args.section_lag else "the first two"
                 if args.section_elasticity else "the first")
        print(f"  with the finite section law, bending_viscosity {viscosity['factor']:.4f}, "
              f"bending_elasticity {viscosity['elastic_factor']:.4f} and elastic_lag "
              f"{1e3 * viscosity['elastic_lag']:.3g} ms ({taken} from the 3D section, "
              f"slice {viscosity['mesh']}, stations {args.section_stations})")
    print(f"written {out}/summary.json")
    return 0 if sol.status in ("stable", "drifting") else 1


def cmd_figures(args) -> int:
    _enable_compilation_cache()
    from figures import FIGURES, SNAPSHOTS, check_fem3d, make

    names = args.names or (list(SNAPSHOTS) if args.fem3d else sorted(FIGURES))
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise SceneError(f"figures: unknown {unknown}; figures: {sorted(FIGURES)}")
    for name in names:  # before any compute
        try:
            check_fem3d(name, args.fem3d)
        except ValueError as err:
            raise SceneError(str(err)) from None
    out = Path(args.out or "figures/out")
    for name in names:
        print(f"{name}: {make(name, out, quick=args.quick, fem3d=args.fem3d)}", flush=True)
    return 0


def cmd_compare(args) -> int:
    _enable_compilation_cache()
    from validation.compare import compare, print_table

    scene = _scene(args)
    from fem3d.simulate import check_supported

    check_supported(scene)  # before any compute
    out = Path(args.out or Path("runs") / f"{scene.name}-compare")
    table = compare(scene, mesh=args.mesh, progress=not args.quiet, out=out)
    print_table(table)
    print(f"written {out}/compare.json, compare.png, fem3d/")
    return 0


def cmd_validate(args) -> int:
    _enable_compilation_cache()
    from validation.report import validate

    out = Path(args.out or "runs/validate")
    section = None if args.section_mesh in ("none", "") else args.section_mesh
    path = validate(args.names or None, quick=args.quick, fem_mesh=args.fem_mesh, out=out,
                    progress=not args.quiet, section_mesh=section)
    print(f"written {path} (and report.json, one PNG per figure)")
    return 0


def cmd_fem(args) -> int:
    try:
        from fem3d.cli import run as fem_run
    except ImportError as exc:
        print(f"error: the 3D model is not available in this build ({exc})", file=sys.stderr)
        return 2
    return fem_run(args)


def _enable_compilation_cache() -> None:
    """Keep compiled solvers between runs (the first run of a scene structure compiles
    for tens of seconds; rodmodel.jitcache). Off with STIMROLL_NO_CACHE=1."""
    if os.environ.get("STIMROLL_NO_CACHE"):
        return
    from . import jitcache

    jitcache.enable()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="stimroll", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("scenes", help="list the built-in scenes").set_defaults(fn=cmd_scenes)
    fig = sub.add_parser("figures", help="regenerate the paper's figures from our models")
    fig.add_argument("names", nargs="*", help="fig03 ... fig13 (default: all)")
    fig.add_argument("--quick", action="store_true", help="reduced settings (seconds)")
    fig.add_argument("--out", help="output folder (default figures/out)")
    fig.add_argument("--fem3d", metavar="MESH",
                     help="also run the 3D model on this mesh (preset or AROUNDxRINGSxLAYERS) "
                     "for the snapshot figures fig03-fig08, drawn beside the rod model "
                     "(minutes to hours each; default: all six)")
    fig.set_defaults(fn=cmd_figures)
    val = sub.add_parser("validate", help="validation report: the rod model on Figs. 9-13, "
                         "refined, and against fem3d")
    val.add_argument("names", nargs="*", help="fig09 ... fig13 (default: all)")
    val.add_argument("--fem-mesh", help="also run fem3d on every point with this mesh preset "
                     "(coarse/medium/fine; hours per point)")
    val.add_argument("--quick", action="store_true", help="reduced settings (shapes only)")
    val.add_argument("--section-mesh", default="24x3", help="slice of the 3D section for the "
                     "'rod + 3D section' column, AROUNDxRINGS (default 24x3, the medium "
                     "mesh's section; ~7 min per point with a 3D value); 'none' leaves it out")
    val.add_argument("--out", help="output folder (default runs/validate)")
    val.add_argument("--quiet", action="store_true", help="no progress bar")
    val.set_defaults(fn=cmd_validate)
    for name, fn, hlp in [("show", cmd_show, "print a scene as TOML"),
                          ("run", cmd_run, "run a scene with the rod model"),
                          ("steady", cmd_steady, "steady rolling of a scene as a relative "
                           "equilibrium (rod model, seconds)"),
                          ("map", cmd_map, "parameter map with the rod model"),
                          ("fem", cmd_fem, "run a scene with the 3D FE reference"),
                          ("compare", cmd_compare, "run a scene in both models, side by side")]:
        p = sub.add_parser(name, help=hlp)
        p.add_argument("scene", help="built-in scene name or a .toml scene file")
        p.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scene field, e.g. --set rod.length='8 mm' "
                            "--set light.angle='30 deg'")
        if name != "show":
            p.add_argument("--out", help="run directory (default runs/SCENE)")
            p.add_argument("--quiet", action="store_true", help="no progress bar")
        if name == "map":
            p.add_argument("--vary", action="append", metavar="KEY=START:STOP:COUNT",
                           help="a field to vary, e.g. light.angle=30:90:7 (display units: "
                                "deg, mm, MPa, s) or rod.diameter=0.58,0.76,1.32")
            p.add_argument("--method", default="steady", choices=("steady", "simulate"),
                           help="steady (default): solve each point's steady rolling, "
                                "continued from its neighbour; simulate: integrate each "
                                "point in time (also gives mean velocity and heading)")
            p.add_argument("--batch-size", type=int, default=1, metavar="N",
                           help="--method simulate: scenes per jax.vmap batch (default 1: "
                                "the fastest on the 2-core development machine, see "
                                "validation/maps.py)")
        if name == "steady":
            p.add_argument("--section-viscosity", metavar="AROUNDxRINGS",
                           help="first take rod_model.bending_viscosity from the 3D "
                                "section (a slice of this mesh, e.g. 24x3) at the rod's own "
                                "steady rolling, with the finite section law "
                                "(validation.section.slice_viscosity; minutes)")
            p.add_argument("--section-elasticity", action="store_true",
                           help="with --section-viscosity: also take "
                                "rod_model.bending_elasticity from the same section (its "
                                "elastic couple over the finite law's), both to one fixed "
                                "point")
            p.add_argument("--section-lag", action="store_true",
                           help="with --section-viscosity: also take "
                                "rod_model.elastic_lag (the elastic couple's direction) "
                                "and bending_elasticity from the section")
            p.add_argument("--section-stations", default="0.5", metavar="S1,S2,...",
                           help="with --section-viscosity: the sections put on the slice, "
                                "fractions of the length (default 0.5, the middle; each "
                                "costs a slice per iteration; half the rod, e.g. "
                                "0.5,0.58,0.66,0.74,0.82,0.9, for a mirror-symmetric "
                                "rolling)")
        if name in ("fem", "compare"):
            p.add_argument("--mesh", help="mesh preset (coarse, medium, fine) or "
                           "AROUNDxRINGSxLAYERS, e.g. 16x1x14")
        if name == "fem":
            p.add_argument("--resume", action="store_true", help="continue from checkpoints")
            p.add_argument("--start-from", metavar="RUN_DIR|STATE.npz",
                           help="start from the last checkpoint of another 3D run of the "
                                "same rod, on any mesh (e.g. a coarse run's steady state "
                                "for a finer mesh, or validation/states/*.npz), instead "
                                "of from rest")
        p.set_defaults(fn=fn)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except SceneError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
