"""Calibrate the Kelvin–Voigt damping time beta to one reference velocity.

    python -m validation.calibrate [--scene light-angle] [--target 1.35] [--set k=v ...]

The paper gives its FE velocity at one point (1.35 mm/s at 60 deg light, Fig. 11) but
not the dissipation that set it. With an instantaneous Eulerian eigenstrain the driving
power grows linearly with the spin rate and the Kelvin–Voigt losses quadratically, so
the steady velocity falls monotonically with beta (about as 1/beta): a secant iteration
in log(beta) against log(v) converges in a few runs.
"""

from __future__ import annotations

import argparse
import math

from rodmodel.cli import parse_sets
from rodmodel.scene import builtin_scene, load_scene, with_updates
from rodmodel.simulation import simulate


def steady_velocity(scene, beta: float) -> float:
    r = simulate(with_updates(scene, {"damping.time": beta}), budget=False)
    return r.measures["steady_velocity"]


def calibrate_damping(scene, target: float, beta0: float | None = None, rtol: float = 0.005,
                      max_iter: int = 8, log=print) -> tuple[float, list[tuple[float, float]]]:
    """beta (s) such that the steady velocity of `scene` is `target` (m/s)."""
    b0 = beta0 or scene.damping.time
    history = [(b0, steady_velocity(scene, b0))]
    log(f"beta = {b0:.4g} s -> v = {history[-1][1] * 1e3:.4g} mm/s")
    b1 = b0 * history[0][1] / target  # v ~ 1/beta
    for _ in range(max_iter):
        v1 = steady_velocity(scene, b1)
        history.append((b1, v1))
        log(f"beta = {b1:.4g} s -> v = {v1 * 1e3:.4g} mm/s")
        if abs(v1 / target - 1) < rtol:
            return b1, history
        (ba, va), (bb, vb) = history[-2], history[-1]
        slope = (math.log(vb) - math.log(va)) / (math.log(bb) - math.log(ba))
        b1 = bb * math.exp((math.log(target) - math.log(vb)) / slope)
    raise RuntimeError(f"calibration did not converge: {history}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="light-angle")
    ap.add_argument("--target", type=float, default=1.35, help="mm/s")
    ap.add_argument("--set", action="append")
    args = ap.parse_args(argv)
    scene = load_scene(args.scene) if args.scene.endswith(".toml") else builtin_scene(args.scene)
    if args.set:
        scene = with_updates(scene, parse_sets(args.set))
    beta, hist = calibrate_damping(scene, args.target * 1e-3)
    print(f"calibrated damping.time = {beta:.4g} s ({len(hist)} runs)")


if __name__ == "__main__":
    main()
