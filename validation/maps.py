"""Parameter maps with the rod model: every combination of the varied fields, run in
batches of ``--batch-size`` scenes (jax.vmap over the scene parameters).

    stimroll map light-angle --vary light.angle=30:90:7 --vary rod.diameter=0.58,0.76,1.32
        [--batch-size 1]

Batch size: a batch steps in lockstep until its slowest member is steady, at the step
its stiffest member needs, so on a CPU it pays only where vmap has cores to spread
over. On the 2-core development machine (32-scene light-angle map, 20 elements,
2026-12-13) one scene at a time took 57.6 s, batches of 4 61.8 s, of 8 68.4 s, one
batch of 32 96.5 s: the default is 1. Every batch size compiles once (a short last
batch is padded).

A range is START:STOP:COUNT (inclusive, evenly spaced) or a comma list; plain numbers
are in the field's display unit (deg for angles, mm for lengths, MPa for moduli, s for
times), and a value may carry its own unit ("0.76 mm"). Every value is validated as a
scene before anything runs. Writes map.csv, map.nc (NetCDF via xarray, one dimension
per varied field) and a line or heat-map plot of the steady velocity.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rodmodel.scene import Scene, SceneError, display_unit, with_updates

OUTPUTS = ("steady_velocity", "mean_velocity", "heading_change", "radius_of_curvature",
           "spin_rate")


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


def run_map(scene: Scene, axes: list[Axis], progress: bool = False, batch_size: int = 1):
    """Run the map; returns an xarray.Dataset with one variable per output (SI)."""
    import xarray as xr

    from rodmodel.simulation import simulate_batch

    if batch_size < 1:
        raise SceneError(f"map: --batch-size must be at least 1, got {batch_size}")
    scenes = map_scenes(scene, axes)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(scenes), unit="scene")
    results, run_time, compile_time = [], 0.0, 0.0
    for i in range(0, len(scenes), batch_size):
        batch = scenes[i:i + batch_size]
        pad = [batch[-1]] * (batch_size - len(batch)) if len(scenes) > batch_size else []
        # maps report no power budgets: the steps need not land on the outputs
        res = simulate_batch(batch + pad, land_on_outputs=False)[:len(batch)]
        run_time += res[0].run_time
        compile_time += res[0].compile_time
        results += res
        if bar:
            bar.update(len(batch))
    if bar:
        bar.close()
    shape = tuple(len(a.values) for a in axes)
    data = {}
    for name in OUTPUTS:
        vals = np.array([r.measures.get(name, math.nan) for r in results], dtype=float)
        data[name] = (tuple(a.key for a in axes), vals.reshape(shape))
    status = np.array([r.status for r in results]).reshape(shape)
    data["status"] = (tuple(a.key for a in axes), status)
    coords = {a.key: (a.key, np.array(a.values), {"units": a.unit}) for a in axes}
    ds = xr.Dataset(data, coords=coords, attrs={
        "scene": scene.name, "model": "rodmodel",
        "run_time_s": run_time, "compile_time_s": compile_time, "batch_size": batch_size})
    for name, unit in zip(OUTPUTS, ("m/s", "m/s", "rad", "m", "rad/s")):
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
