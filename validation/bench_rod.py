"""Rod-model benchmark: compile time, wall time, throughput (simulated s per wall s).

    python -m validation.bench_rod [--repeats 3] [--duration 0.5] [--elements 20 50]
        [--integrators ros34pw2 kvaerno3 kvaerno3_reduced] [--newton newton chord]
    python -m validation.bench_rod --steady [--repeats 3] [--elements 20 32]
    python -m validation.bench_rod --from-rolling 1 --duration "2 s" [--output-interval "0.05 s"]
    python -m validation.bench_rod --duration "5 s" --densities "1.1e3 kg/m^3"

Runs the light-angle scene (60 deg) at the paper's mass-scaled density (1.1e6 kg/m^3)
and at the real density (1.1e3 kg/m^3). Each case compiles once (reported), then is run
`repeats` times; the median wall time is reported. Timings are of this machine only.
--steady times `rodmodel.steady.solve_steady` instead (from rest, stability included)
and gives its velocity's error against REFERENCE_MM_S.
--from-rolling T starts each run from the rod model's own state at T s of a run from
rest, with the light held on, so that the throughput is that of the rolling alone: from
rest, the light coming on and the rod's fall onto its side take most of the steps of
the first second at the real density (175 of 246 in its first 60 ms, 50 elements,
50 ms outputs). A run is integrated in chunks of a twentieth of its duration (at most
half the steady window), each ending on a step, so a short --duration caps the steps
too (1 s: 50 ms chunks); the scene's own 5 s runs in 0.25 s chunks.
"""

from __future__ import annotations

import argparse
import statistics
import time

from rodmodel.scene import builtin_scene, with_updates
from rodmodel.simulation import simulate


def timed(fn, repeats: int):
    """Call fn once (compiling) and then `repeats` times: (first result, last result,
    compile time = first wall - median, median wall)."""
    t0 = time.perf_counter()
    first = fn()
    first_wall = time.perf_counter() - t0
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        last = fn()
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    return first, last, first_wall - wall, wall


def rolling_start(scene, settle_s: float):
    """(scene, state): the rod model's state after ``settle_s`` seconds of `scene` from
    rest, and `scene` with its light held on from t = 0, to run on from that state."""
    r = simulate(with_updates(scene, {"run.duration": f"{settle_s} s"}))
    return with_updates(scene, {"light.schedule": [["0 s", 1.0]]}), r.states()[-1]


def bench(scene, repeats: int, initial=None) -> dict:
    first, r, compile_s, wall = timed(lambda: simulate(scene, initial=initial), repeats)
    sim = float(r.t[-1] - r.t[0])
    return {"compile_s": compile_s, "wall_s": wall, "simulated_s": sim,
            "throughput": sim / wall, "steps": r.steps, "rejected": r.rejected_steps,
            "steady_velocity_mm_s": 1e3 * r.measures["steady_velocity"],
            "status": first.status}


# light-angle at 60 deg: the Richardson limit of 32/64/128 elements at rtol = atol = 1e-6
# (README, element convergence table), the refined run the steady velocity is held to
REFERENCE_MM_S = 1.34468


def bench_steady(scene, repeats: int) -> dict:
    from rodmodel.steady import solve_steady

    _, sol, compile_s, wall = timed(lambda: solve_steady(scene), repeats)
    v = 1e3 * sol.measures["steady_velocity"]
    return {"compile_s": compile_s, "wall_s": wall, "iterations": sol.iterations,
            "steady_velocity_mm_s": v, "error": v / REFERENCE_MM_S - 1, "status": sol.status}


def main_steady(args) -> None:
    base = builtin_scene("light-angle")
    print("| elements | compile s | wall s (median) | Newton iterations | steady v mm/s | "
          f"error vs {REFERENCE_MM_S} | status |")
    print("|---|---|---|---|---|---|---|")
    for n in args.elements:
        b = bench_steady(with_updates(base, {"rod_model.n_elements": n}), args.repeats)
        print(f"| {n} | {b['compile_s']:.1f} | {b['wall_s']:.2f} | {b['iterations']} | "
              f"{b['steady_velocity_mm_s']:.5f} | {100 * b['error']:+.2f}% | {b['status']} |",
              flush=True)


# the integrators that `rod_model.newton` does not apply to, and what they solve with
OWN_ROOT_FINDER = {"ros34pw2": "—", "kvaerno3_reduced": "own Newton"}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", default="0.5 s")
    ap.add_argument("--elements", type=int, nargs="+", default=[20, 50])
    ap.add_argument("--integrators", nargs="+",
                    default=["ros34pw2", "kvaerno3", "kvaerno3_reduced"])
    ap.add_argument("--newton", nargs="+", default=["newton"],
                    help="root finders of diffrax's ESDIRK stages (chord, newton, verychord)")
    ap.add_argument("--densities", nargs="+", default=["1.1e6 kg/m^3", "1.1e3 kg/m^3"],
                    help="rod densities (default: the paper's mass-scaled and the real one)")
    ap.add_argument("--steady", action="store_true",
                    help="time the steady-rolling solve (rodmodel.steady) instead of runs")
    ap.add_argument("--output-interval", default=None, metavar="DT",
                    help="the runs' output interval (default: the scene's, 0.01 s)")
    ap.add_argument("--from-rolling", type=float, default=None, metavar="T",
                    help="start from the rod model's own state at T s of a run from rest "
                         "(light held on): the throughput of the rolling alone")
    args = ap.parse_args(argv)
    if args.steady:
        return main_steady(args)
    base = builtin_scene("light-angle")
    start = "rest" if args.from_rolling is None else f"rolling at {args.from_rolling:g} s"
    print("| elements | density kg/m^3 | integrator | root finder | start | compile s | "
          "wall s (median) | sim s / wall s | steps (rejected) | steady v mm/s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in args.elements:
        for rho in args.densities:
            # ros34pw2 has no root finder and kvaerno3_reduced its own: one row each
            for integ, newton in dict.fromkeys(
                    (i, r if i not in OWN_ROOT_FINDER else "newton")
                    for i in args.integrators for r in args.newton):
                s = with_updates(base, {"rod_model.n_elements": n, "rod.density": rho,
                                        "rod_model.integrator": integ,
                                        "rod_model.newton": newton,
                                        "run.duration": args.duration,
                                        "run.stop_when_steady": False,
                                        **({"run.output_interval": args.output_interval}
                                           if args.output_interval else {})})
                initial = None
                if args.from_rolling is not None:
                    s, initial = rolling_start(s, args.from_rolling)
                b = bench(s, args.repeats, initial)
                finder = OWN_ROOT_FINDER.get(integ, newton)
                print(f"| {n} | {rho.split()[0]} | {integ} | {finder} | {start} | "
                      f"{b['compile_s']:.1f} | "
                      f"{b['wall_s']:.2f} | {b['throughput']:.3f} | {b['steps']} "
                      f"({b['rejected']}) | {b['steady_velocity_mm_s']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
