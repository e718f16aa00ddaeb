"""Parameter maps with the rod model: every combination of the varied fields.

    stimroll map light-angle --vary light.angle=30:90:7 --vary rod.diameter=0.58,0.76,1.32
        [--method steady|simulate] [--batch-size 1]

Two methods:
- steady (the default): each point's steady rolling is solved as a relative equilibrium
  (rodmodel.steady): Newton from the neighbouring point's solution, visiting the grid
  in serpentine order so that consecutive points are neighbours (on a straight stretch,
  from the secant through the last two), and a stability check of each solution. The
  first point starts from the straight rod at rest (from a run of it if the scene has
  pushes, which select the branch). A point whose solution does not
  converge or is unstable, and again from rest, is simulated instead (its `method`
  column says so) and the run's end seeds the next point. Status "steady-state
  (drifting)": reached, but a mode that only imperfections excite grows within the run
  (rodmodel.steady). Reports the steady figures
  only: mean velocity and heading change depend on the transient and are NaN.
  1,000 light-angle points (20 elements) take ~1 minute on the 2-core machine.
- simulate: every point integrated in time until steady, in batches of ``--batch-size``
  scenes (jax.vmap over the scene parameters). A batch steps in lockstep until its
  slowest member is steady, at the step its stiffest member needs, so on a CPU it pays
  only where vmap has cores to spread over. On the 2-core development machine
  (32-scene light-angle map, 20 elements, 2026-12-13) one scene at a time took 57.6 s,
  batches of 4 61.8 s, of 8 68.4 s, one batch of 32 96.5 s: the default is 1. Every
  batch size compiles once (a short last batch is padded).

The steady velocity of a steady point is the speed |V| of the relative equilibrium; of
a simulated point, the slope of its CM path over the last window along its rolling
direction (rodmodel.measures). A range is START:STOP:COUNT (inclusive, evenly spaced) or
a comma list; plain numbers are in the field's display unit (deg for angles, mm for
lengths, MPa for moduli, s for times), and a value may carry its own unit ("0.76 mm").
Every value is validated as a scene before anything runs. Writes map.csv, map.nc
(NetCDF via xarray, one dimension per varied field) and a line or heat-map plot of the
steady velocity.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rodmodel.scene import Scene, SceneError, display_unit, with_updates

OUTPUTS = ("steady_velocity", "rolling_direction_angle", "mean_velocity", "heading_change",
           "radius_of_curvature", "lift", "spin_rate", "growth_rate", "rolling_per_turn",
           "feet_distance", "feet_turn")
UNITS = ("m/s", "rad", "m/s", "rad", "m", "m", "rad/s", "1/s", "m/rad", "m", "rad")
METHODS = ("steady", "simulate")
#: steady states a run of the scene reaches (rodmodel.steady.SteadyRolling.status)
REACHED = ("stable", "drifting")


@dataclass(frozen=True)
class Axis:
    key: str
    unit: str
    values: tuple[float, ...]  # in `unit`

    def setting(self, v: float) -> str | float:
        return f"{v:.12g} {self.unit}" if self.unit else v


def parse_vary(scene: Scene, spec: str) -> Axis:
    """"light.angle=0:90:31" or "rod.diameter=0.58,0.76" -> Axis (validated)."""
    if "=" not in spec:
        raise SceneError(f"--vary {spec!r}: expected KEY=START:STOP:COUNT or KEY=A,B,C")
    key, rng = (x.strip() for x in spec.split("=", 1))
    unit = display_unit(scene, key)
    try:
        if ":" in rng:
            a, b, n = rng.split(":")
            a, b, n = float(a), float(b), int(n)
        else:
            values = tuple(float(v) for v in rng.split(",") if v.strip())
    except ValueError:
        raise SceneError(f"--vary {key}: cannot read {rng!r}; write START:STOP:COUNT "
                         f"or A,B,C (numbers in {unit or 'the field units'})") from None
    if ":" in rng:
        if n < 1:
            raise SceneError(f"--vary {key}: the range {rng!r} is empty (COUNT >= 1)")
        values = tuple(np.linspace(a, b, n))
    if not values:
        raise SceneError(f"--vary {key}: no values in {rng!r}")
    axis = Axis(key, unit, values)
    for v in values:  # out-of-domain values fail here, naming the field
        with_updates(scene, {key: axis.setting(v)})
    return axis


def map_scenes(scene: Scene, axes: list[Axis]) -> list[Scene]:
    return [with_updates(scene, {a.key: a.setting(v) for a, v in zip(axes, combo)})
            for combo in itertools.product(*(a.values for a in axes))]


def serpentine(shape: tuple[int, ...]):
    """Grid indices in an order where consecutive ones are neighbours (each dimension
    runs back and forth): the continuation path of a steady map."""
    for flat in range(math.prod(shape)):
        pos = np.unravel_index(flat, shape)
        idx, prefix = [], 0
        for d, n in enumerate(shape):
            idx.append(n - 1 - int(pos[d]) if prefix % 2 else int(pos[d]))
            prefix = prefix * n + int(pos[d])
        yield tuple(idx)


def run_map(scene: Scene, axes: list[Axis], progress: bool = False, batch_size: int = 1,
            method: str = "steady"):
    """Run the map; returns an xarray.Dataset with one variable per output (SI), the
    status and the method of each point."""
    if batch_size < 1:
        raise SceneError(f"map: --batch-size must be at least 1, got {batch_size}")
    if method not in METHODS:
        raise SceneError(f"map: --method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "steady" and not scene.ground.enabled:
        raise SceneError(f"map: {scene.name!r} has no ground (ground.enabled = false), so no "
                         "rolling to solve for; use --method simulate")
    scenes = map_scenes(scene, axes)
    shape = tuple(len(a.values) for a in axes)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(scenes), unit="scene")
    wall = time.perf_counter()
    run = _steady_points if method == "steady" else _simulated_points
    measures, status, methods, compile_time = run(scenes, shape, batch_size, bar)
    if bar:
        bar.close()
    return _dataset(scene, axes, measures, status, methods, dict(
        run_time_s=time.perf_counter() - wall - compile_time, compile_time_s=compile_time,
        batch_size=batch_size, method=method))


def _simulated_points(scenes, shape, batch_size, bar):
    from rodmodel.simulation import simulate_batch

    measures, status, compile_time = [], [], 0.0
    for i in range(0, len(scenes), batch_size):
        batch = scenes[i:i + batch_size]
        pad = [batch[-1]] * (batch_size - len(batch)) if len(scenes) > batch_size else []
        # maps report no power budgets: none is taken at the steps
        res = simulate_batch(batch + pad, budget_at_steps=False)[:len(batch)]
        compile_time += res[0].compile_time
        measures += [r.measures for r in res]
        status += [r.status for r in res]
        if bar:
            bar.update(len(batch))
    return measures, status, ["simulate"] * len(scenes), compile_time


def _steady_points(scenes, shape, batch_size, bar):
    """Continuation over the grid (see the module docstring)."""
    from rodmodel.simulation import simulate_batch
    from rodmodel.steady import solve_steady

    n = len(scenes)
    measures, status, methods = [{}] * n, ["failed"] * n, ["steady"] * n
    compile_time, seed, path = 0.0, None, []  # path: the last two (index, solution)
    for idx in serpentine(shape):
        k = int(np.ravel_multi_index(idx, shape))
        sc = scenes[k]
        usable = seed is not None and (seed.scene.rod_model.n_elements, seed.scene.rod
                                       .response_time > 0) == (sc.rod_model.n_elements,
                                                               sc.rod.response_time > 0)
        guess = seed if usable else None
        if usable and len(path) == 2 and path[1][1] is seed and np.array_equal(
                np.subtract(idx, path[1][0]), np.subtract(path[1][0], path[0][0])):
            # on a straight stretch of the path: start from the secant's prediction
            guess = dataclasses.replace(seed, z=2.0 * seed.z - path[0][1].z)
        c0 = time.perf_counter()
        sol = solve_steady(sc, guess=guess, split_modes=False)
        if sol.status not in REACHED and usable and not sc.push:
            # from rest (its gauge differs: no secant across it)
            sol = solve_steady(sc, split_modes=False)
            path = []
        if seed is None:  # the first solve compiles
            compile_time = time.perf_counter() - c0
        if sol.status in REACHED:
            measures[k], seed = sol.measures, sol
            status[k] = "steady-state" + (" (drifting)" if sol.status == "drifting" else "")
            path = (path + [(idx, sol)])[-2:]
        else:  # not what a run reaches: run it
            res = simulate_batch([sc], budget_at_steps=False)[0]
            measures[k], status[k], methods[k] = res.measures, res.status, "simulate"
            if res.status != "failed":
                polished = solve_steady(sc, guess=res, split_modes=False)
                seed = polished if polished.status in REACHED else seed
            path = []
        if bar:
            bar.update(1)
    return measures, status, methods, compile_time


def _dataset(scene, axes, measures, status, methods, attrs):
    import xarray as xr

    shape = tuple(len(a.values) for a in axes)
    dims = tuple(a.key for a in axes)
    data = {}
    for name in OUTPUTS:
        vals = np.array([m.get(name, math.nan) for m in measures], dtype=float)
        data[name] = (dims, vals.reshape(shape))
    data["status"] = (dims, np.array(status).reshape(shape))
    data["method"] = (dims, np.array(methods).reshape(shape))
    coords = {a.key: (a.key, np.array(a.values), {"units": a.unit}) for a in axes}
    ds = xr.Dataset(data, coords=coords, attrs={"scene": scene.name, "model": "rodmodel",
                                                **attrs})
    for name, unit in zip(OUTPUTS, UNITS):
        ds[name].attrs["units"] = unit
    return ds


def write_map(ds, out: Path) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "map.csv"]
    ds.to_dataframe().to_csv(written[0])
    try:
        ds.to_netcdf(out / "map.nc")
        written.append(out / "map.nc")
    except Exception as exc:  # no NetCDF backend installed: CSV still written
        print(f"note: map.nc not written ({exc})")
    written.append(plot_map(ds, out))
    return written


def plot_map(ds, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = ds["steady_velocity"] * 1e3
    dims = list(v.dims)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    label = lambda d: f"{d} ({ds[d].attrs.get('units', '')})"  # noqa: E731
    if len(dims) == 1:
        ax.plot(ds[dims[0]], v, "o-")
        ax.set_xlabel(label(dims[0]))
        ax.set_ylabel("steady velocity (mm/s)")
        ax.grid(alpha=0.3)
    elif len(dims) == 2:
        m = ax.pcolormesh(ds[dims[1]], ds[dims[0]], v, shading="nearest")
        fig.colorbar(m, ax=ax, label="steady velocity (mm/s)")
        ax.set_xlabel(label(dims[1]))
        ax.set_ylabel(label(dims[0]))
    else:
        for idx in itertools.product(*(range(n) for n in v.shape[1:])):
            ax.plot(ds[dims[0]], v.values[(slice(None),) + idx], "o-", lw=1)
        ax.set_xlabel(label(dims[0]))
        ax.set_ylabel("steady velocity (mm/s)")
    ax.set_title(f"{ds.attrs['scene']}: rod model")
    fig.tight_layout()
    path = out / "map.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
