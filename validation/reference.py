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
comparing a speed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from rodmodel.scene import (Scene, SceneError, builtin_scene, flat_fields, scene_to_dict,
                            with_updates)
from rodmodel.units import to_si

__all__ = ["ReferencePoint", "load_points", "same_physics", "same_3d_law", "reference_for",
           "DEFAULT_PATH"]

DEFAULT_PATH = Path(__file__).with_name("reference_3d.toml")
_OPTIONAL = {"note", "extrapolated_velocity", "unstable"}

#: the parts of a scene that set its physics (the rest is numerics and output)
PHYSICS = ("rod", "damping", "ground", "stimulus", "push")

_KEYS = {"scene", "set", "mesh", "hex", "steady_velocity", "settled", "mesh_converged",
         "date", "command", "note", "extrapolated_velocity", "unstable"}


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
        state = "settled" if self.settled else "not settled"
        conv = "mesh-converged" if self.mesh_converged else "not mesh-converged"
        extra = (f"; mesh limit extrapolated from {1e3 * self.steady_velocity:.4g} mm/s "
                 "on this mesh" if math.isfinite(self.extrapolated_velocity) else "")
        return f"{self.mesh} ({self.hex} hex), {state}, {conv}{extra}"


def _point(d: dict, where: str) -> ReferencePoint:
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise SceneError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
    unstable = d.get("unstable", False)
    if not isinstance(unstable, bool):
        raise SceneError(f"{where}.unstable: true or false, got {unstable!r}")
    # an unstable point has no steady velocity to give
    missing = sorted(_KEYS - set(d) - _OPTIONAL - ({"steady_velocity"} if unstable else set()))
    if missing:
        raise SceneError(f"{where}: missing {missing}")
    if unstable and ("steady_velocity" in d or "extrapolated_velocity" in d or d["settled"]
                     or d["mesh_converged"]):
        raise SceneError(f"{where}: an unstable point has no steady or extrapolated velocity "
                         "and is neither settled nor mesh-converged; say what it did in `note`")
    from fem3d.mesh import resolve_mesh

    scene = with_updates(builtin_scene(d["scene"]), dict(d["set"]))
    try:
        resolve_mesh(d["mesh"], scene.rod.length, scene.rod.radius)
    except ValueError as err:
        raise SceneError(f"{where}.mesh: {err}") from None
    v = math.nan if unstable else to_si(d["steady_velocity"], "m/s", f"{where}.steady_velocity")
    if not (unstable or v > 0):
        raise SceneError(f"{where}.steady_velocity: must be > 0, got {d['steady_velocity']!r}")
    for key in ("settled", "mesh_converged"):
        if not isinstance(d[key], bool):
            raise SceneError(f"{where}.{key}: true or false, got {d[key]!r}")
    extra = math.nan
    if "extrapolated_velocity" in d:
        extra = to_si(d["extrapolated_velocity"], "m/s", f"{where}.extrapolated_velocity")
        if not extra > 0:
            raise SceneError(f"{where}.extrapolated_velocity: must be > 0, got "
                             f"{d['extrapolated_velocity']!r}")
    return ReferencePoint(scene, dict(d["set"]), str(d["mesh"]), int(d["hex"]), v,
                          d["settled"], d["mesh_converged"], str(d["date"]),
                          str(d["command"]), str(d.get("note", "")), extra, unstable)


def load_points(path: Path | str = DEFAULT_PATH) -> list[ReferencePoint]:
    """Every point of the file, validated (scene, updates, mesh, units) before use."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise SceneError(f"3D reference points: cannot read {path}: {err}") from None
    return [_point(d, f"{path.name}: point {i + 1}") for i, d in enumerate(data.get("point", []))]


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
