"""The 3D reference points measured by hand, stored with how they were measured.

A settled 3D point of the paper's 13 mm rod costs hours on 2 cores (README,
"fem3d"), so the validation report does not rerun them: it reads the points of
``validation/reference_3d.toml`` (each a fem3d run: scene and updates, mesh,
steady velocity, whether it settled and whether it is mesh-converged, date and
command) and matches them to its cases by the physics of the scene (rod,
damping, ground, stimulus, pushes; not the numerical settings). Where several
meshes were run for one point, the settled run with the most elements is the
reference (a finer run caught before it settled is listed, not used). A point whose
3D rod does not settle at all but runs away from the state the scene starts in is
stored with ``unstable = true`` and no velocity: the report then says so instead of
comparing a speed. One that keeps changing shape without running away (a long rod that
curls on for seconds) is stored with ``drifting = true``, no velocity and its
``track``, the distance it rolled and its end-to-end chord at a few times: the report
compares the rod model's run with that track.

The same file names, for the physics where the rod model is outside the validation
target, what the rod model misses there and what it would take (``[[gap]]``, one per
physics: `load_gaps`, `gap_for`), as measured; the report prints it under the points it
covers.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from rodmodel.scene import (Scene, SceneError, builtin_scene, flat_fields, scene_to_dict,
                            with_updates)
from rodmodel.units import to_si

__all__ = ["ReferencePoint", "Gap", "load_points", "load_gaps", "same_physics", "same_3d_law",
           "reference_for", "gap_for", "DEFAULT_PATH"]

DEFAULT_PATH = Path(__file__).with_name("reference_3d.toml")
_OPTIONAL = {"note", "extrapolated_velocity", "unstable", "radius_of_curvature", "drifting",
             "track", "spin_rate"}

#: the parts of a scene that set its physics (the rest is numerics and output)
PHYSICS = ("rod", "damping", "ground", "stimulus", "push")

_KEYS = {"scene", "set", "mesh", "hex", "steady_velocity", "settled", "mesh_converged",
         "date", "command", "note", "extrapolated_velocity", "unstable", "radius_of_curvature",
         "drifting", "track", "spin_rate"}
#: the columns of a point's `track` (each a list, one value per time), and its optional
#: ones (a turning rod's heading; the tracks stored before 2026-12-15 have none)
_TRACK = {"time_s": "time", "distance_mm": "distance", "chord_mm": "chord"}
_TRACK_OPTIONAL = {"heading_deg": "heading"}
#: each column's factor to SI
_TRACK_SI = {"time_s": 1.0, "distance_mm": 1e-3, "chord_mm": 1e-3, "heading_deg": math.pi / 180}


@dataclass(frozen=True)
class ReferencePoint:
    """One 3D run: ``steady_velocity`` in m/s (nan for an ``unstable`` point, whose
    3D rod ran away instead of settling), ``scene`` the built-in scene with the run's
    ``updates`` applied."""

    scene: Scene
    updates: dict = field(hash=False)
    mesh: str
    hex: int
    steady_velocity: float
    settled: bool
    mesh_converged: bool
    date: str
    command: str
    note: str
    # the mesh limit extrapolated from this and coarser settled levels (m/s; nan: none)
    extrapolated_velocity: float = math.nan
    unstable: bool = False
    # the run's 3D radius of curvature (m; nan: not stored), what Figs. 9-10 plot against
    radius_of_curvature: float = math.nan
    # the 3D rod neither settled nor ran away: it kept changing shape (no velocity)
    drifting: bool = False
    # time (s), distance rolled (m) and ground chord (m), (n,) arrays (rodmodel.measures.
    # shape_track); None: not stored
    track: dict | None = field(default=None, hash=False, compare=False)
    # the run's steady spin about the rod axis (rad/s, signed as its summary's spin_rate;
    # nan: not stored): on the run's own mesh, not extrapolated
    spin_rate: float = math.nan

    @property
    def has_velocity(self) -> bool:
        """Whether the point gives a steady speed to compare (not unstable, drifting)."""
        return not (self.unstable or self.drifting)

    @property
    def velocity(self) -> float:
        """The value to hold the rod model to: the extrapolated mesh limit where the
        point has one, else the run's own steady velocity (m/s)."""
        e = self.extrapolated_velocity
        return e if math.isfinite(e) else self.steady_velocity

    def label(self) -> str:
        """How the report names the value's source, e.g. 'medium, settled'."""
        if self.unstable:
            return f"{self.mesh} ({self.hex} hex), unstable: runs away"
        if self.drifting:
            return (f"{self.mesh} ({self.hex} hex), drifting: no steady speed "
                    f"(its track to {self.track['time'][-1]:.3g} s)")
        state = "settled" if self.settled else "not settled"
        conv = "mesh-converged" if self.mesh_converged else "not mesh-converged"
        extra = (f"; mesh limit extrapolated from {1e3 * self.steady_velocity:.4g} mm/s "
                 "on this mesh" if math.isfinite(self.extrapolated_velocity) else "")
        return f"{self.mesh} ({self.hex} hex), {state}, {conv}{extra}"


def _point(d: dict, where: str) -> ReferencePoint:
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise SceneError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
    for key in ("unstable", "drifting"):
        if not isinstance(d.get(key, False), bool):
            raise SceneError(f"{where}.{key}: true or false, got {d[key]!r}")
    unstable, drifting = d.get("unstable", False), d.get("drifting", False)
    kind = "unstable" if unstable else "drifting" if drifting else None
    if unstable and drifting:
        raise SceneError(f"{where}: a point is unstable (runs away) or drifting (keeps "
                         "changing shape), not both")
    # an unstable or drifting point has no steady velocity to give
    missing = sorted(_KEYS - set(d) - _OPTIONAL - ({"steady_velocity"} if kind else set()))
    if missing:
        raise SceneError(f"{where}: missing {missing}")
    if kind and ("steady_velocity" in d or "extrapolated_velocity" in d or d["settled"]
                 or d["mesh_converged"]):
        raise SceneError(f"{where}: a {kind} point has no steady or extrapolated velocity "
                         "and is neither settled nor mesh-converged; say what it did in `note`")
    if drifting and "track" not in d:
        raise SceneError(f"{where}.track: a drifting point needs its track (time_s, "
                         "distance_mm, chord_mm): what the rod model is compared with")
    track = _track(d["track"], f"{where}.track") if "track" in d else None
    from fem3d.mesh import resolve_mesh

    scene = with_updates(builtin_scene(d["scene"]), dict(d["set"]))
    try:
        resolve_mesh(d["mesh"], scene.rod.length, scene.rod.radius)
    except ValueError as err:
        raise SceneError(f"{where}.mesh: {err}") from None
    v = math.nan if kind else to_si(d["steady_velocity"], "m/s", f"{where}.steady_velocity")
    if not (kind or v > 0):
        raise SceneError(f"{where}.steady_velocity: must be > 0, got {d['steady_velocity']!r}")
    for key in ("settled", "mesh_converged"):
        if not isinstance(d[key], bool):
            raise SceneError(f"{where}.{key}: true or false, got {d[key]!r}")
    extra = _optional_positive(d, "extrapolated_velocity", "m/s", where)
    radius = _optional_positive(d, "radius_of_curvature", "m", where)
    spin = math.nan
    if "spin_rate" in d:
        if kind:
            raise SceneError(f"{where}.spin_rate: the point is {kind}, with no steady "
                             "spin; say what it did in `note`")
        spin = to_si(d["spin_rate"], "rad/s", f"{where}.spin_rate")
        if spin == 0:
            raise SceneError(f"{where}.spin_rate: a rolling run's spin is not 0; give its "
                             "summary's spin_rate, e.g. '-9.7 rad/s'")
    return ReferencePoint(scene, dict(d["set"]), str(d["mesh"]), int(d["hex"]), v,
                          d["settled"], d["mesh_converged"], str(d["date"]),
                          str(d["command"]), str(d.get("note", "")), extra, unstable, radius,
                          drifting, track, spin)


def _optional_positive(d: dict, key: str, unit: str, where: str) -> float:
    """An optional positive quantity of a point in SI (nan where it is not given)."""
    if key not in d:
        return math.nan
    x = to_si(d[key], unit, f"{where}.{key}")
    if not x > 0:
        raise SceneError(f"{where}.{key}: must be > 0, got {d[key]!r}")
    return x


def _track(t: object, where: str) -> dict:
    """A point's track table, checked (equal lengths, increasing times, finite) and in
    SI: time (s), distance (m), chord (m), and heading (rad) where it has one."""
    import numpy as np

    known = set(_TRACK) | set(_TRACK_OPTIONAL)
    if not isinstance(t, dict) or not set(_TRACK) <= set(t) <= known:
        raise SceneError(f"{where}: a table of exactly {sorted(_TRACK)} and optionally "
                         f"{sorted(_TRACK_OPTIONAL)} (lists, one value per time), got "
                         f"{sorted(t) if isinstance(t, dict) else t!r}")
    cols = {}
    for key, name in {**_TRACK, **_TRACK_OPTIONAL}.items():
        if key not in t:
            continue
        try:
            a = np.asarray(t[key], dtype=float)
        except (TypeError, ValueError):
            raise SceneError(f"{where}.{key}: a list of numbers, got {t[key]!r}") from None
        if a.ndim != 1 or len(a) < 2 or not np.all(np.isfinite(a)):
            raise SceneError(f"{where}.{key}: at least two finite numbers, got {t[key]!r}")
        cols[name] = _TRACK_SI[key] * a
    if len({len(a) for a in cols.values()}) != 1:
        raise SceneError(f"{where}: the track's columns need one value per time "
                         f"(got {[len(a) for a in cols.values()]})")
    if np.any(np.diff(cols["time"]) <= 0):
        raise SceneError(f"{where}.time_s: must increase")
    return cols


def track_of_run(run, every: float = 0.1) -> dict:
    """The `track` table of a 3D run directory (its checkpoint.npz) every ``every``
    seconds, ready to paste into reference_3d.toml (time_s, distance_mm, chord_mm,
    heading_deg)."""
    import json

    import numpy as np

    from rodmodel.measures import shape_track
    from rodmodel.scene import scene_from_dict

    d = np.load(Path(run) / "checkpoint.npz", allow_pickle=False)
    scene = scene_from_dict(json.loads(str(d["scene_json"])))
    t = d["rec_t"]
    times = np.arange(t[0], t[-1] + 1e-9, every)
    tr = shape_track(t, d["rec_x"], scene, times)
    return {"time_s": [round(float(x), 4) for x in tr["time"]],
            "distance_mm": [round(1e3 * float(x), 4) for x in tr["distance"]],
            "chord_mm": [round(1e3 * float(x), 4) for x in tr["chord"]],
            "heading_deg": [round(math.degrees(float(x)), 4) for x in tr["heading"]]}


def load_points(path: Path | str = DEFAULT_PATH) -> list[ReferencePoint]:
    """Every point of the file, validated (scene, updates, mesh, units) before use."""
    path, data = _read(path)
    return [_point(d, f"{path.name}: point {i + 1}") for i, d in enumerate(data.get("point", []))]


def _read(path: Path | str) -> tuple[Path, dict]:
    path = Path(path)
    try:
        return path, tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise SceneError(f"3D reference points: cannot read {path}: {err}") from None


_GAP_KEYS = {"scene", "sets", "misses", "would_take", "see"}


@dataclass(frozen=True)
class Gap:
    """What the rod model misses against the 3D model for some physics, as measured:
    ``scenes`` the built-in scene under each of the entry's ``sets`` of updates,
    ``misses`` the physics it leaves out there, ``would_take`` what having it would
    take, ``see`` where the measurements are."""

    scenes: tuple = field(hash=False)
    misses: str
    would_take: str
    see: str


def load_gaps(path: Path | str = DEFAULT_PATH) -> list[Gap]:
    """Every ``[[gap]]`` of the file, validated (keys, scene, updates) before use."""
    path, data = _read(path)
    gaps = []
    for i, d in enumerate(data.get("gap", [])):
        where = f"{path.name}: gap {i + 1}"
        unknown, missing = sorted(set(d) - _GAP_KEYS), sorted(_GAP_KEYS - set(d))
        if unknown:
            raise SceneError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(_GAP_KEYS)}")
        if missing:
            raise SceneError(f"{where}: missing {missing}")
        if not (isinstance(d["sets"], list) and d["sets"]
                and all(isinstance(s, dict) for s in d["sets"])):
            raise SceneError(f"{where}.sets: a list of --set tables, e.g. [{{}}, "
                             "{ \"light.angle\" = \"45 deg\" }]")
        for key in ("misses", "would_take", "see"):
            if not (isinstance(d[key], str) and d[key].strip()):
                raise SceneError(f"{where}.{key}: a non-empty text")
        scenes = tuple(with_updates(builtin_scene(d["scene"]), dict(s)) for s in d["sets"])
        gaps.append(Gap(scenes, d["misses"].strip(), d["would_take"].strip(), d["see"].strip()))
    return gaps


def gap_for(scene: Scene, gaps: list[Gap] | None = None) -> Gap | None:
    """The stored gap of this scene's physics (`same_physics`), None if there is none."""
    gaps = load_gaps() if gaps is None else gaps
    return next((g for g in gaps if any(same_physics(s, scene) for s in g.scenes)), None)


def same_physics(a: Scene, b: Scene, rtol: float = 1e-9) -> bool:
    """Whether two scenes describe the same physical set-up (the sections of PHYSICS
    equal, numbers to ``rtol``), whatever their names, run and model settings."""
    fa = dict(flat_fields({k: v for k, v in scene_to_dict(a, units=False).items() if k in PHYSICS}))
    fb = dict(flat_fields({k: v for k, v in scene_to_dict(b, units=False).items() if k in PHYSICS}))
    if fa.keys() != fb.keys():
        return False
    for k, x in fa.items():
        y = fb[k]
        if isinstance(x, float) or isinstance(y, float):
            if not math.isclose(float(x), float(y), rel_tol=rtol, abs_tol=1e-300):
                return False
        elif x != y:
            return False
    return True


def same_3d_law(a: Scene, b: Scene) -> bool:
    """Whether two scenes ask the 3D model for the same law (fem3d.simulate.law_of: a
    run with the depth through the reference disk is not a reference for one with the
    depth to the sections' surface)."""
    from fem3d.simulate import law_of

    return law_of(a) == law_of(b)


def reference_for(scene: Scene, points: list[ReferencePoint] | None = None):
    """The stored 3D point of this scene's physics and 3D law: the settled run on the
    finest mesh, else (none settled) the finest run; None if there is none."""
    points = load_points() if points is None else points
    matches = [p for p in points if same_physics(p.scene, scene) and same_3d_law(p.scene, scene)]
    return max(matches, key=lambda p: (p.settled, p.hex)) if matches else None


def track_toml(run, every: float = 0.1) -> str:
    """``[point.track]`` of a 3D run directory as TOML text (track_of_run), to paste under
    its point in reference_3d.toml."""
    tr = track_of_run(run, every)

    def wrapped(v):  # ten values a line
        rows = [", ".join(f"{x:g}" for x in v[i:i + 10]) for i in range(0, len(v), 10)]
        return "[\n    " + ",\n    ".join(rows) + ",\n]"

    return "[point.track]\n" + "".join(f"{k} = {wrapped(v)}\n" for k, v in tr.items())


if __name__ == "__main__":  # python -m validation.reference RUN_DIR: a run's track as TOML
    import sys

    if len(sys.argv) != 2:
        sys.exit("usage: python -m validation.reference RUN_DIR  (a fem3d run with a "
                 "checkpoint.npz): prints its [point.track] table")
    print(track_toml(sys.argv[1]), end="")
