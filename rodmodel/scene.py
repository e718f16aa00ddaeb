"""The scene: one immutable, validated description of what is simulated.

Both models (`rodmodel` and `fem3d`) read this and nothing else. Values are SI floats
(angles in rad); scene files (TOML) may give units as strings ("13 mm", "10 MPa",
"60 deg"). Importing this module does not import JAX.

Lab frame: the ground plane passes through the origin; with no incline its normal is
+z. The rod starts straight along +x, centred at the origin, resting on the ground.
An incline tilts the plane by `ground.incline` about the x axis, so that the slope
rises toward +y ("uphill"). Directions of stimuli and pushes are given in the ground
frame (x: along the initial rod axis, y: across it / uphill, z: ground normal).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import tomllib
from dataclasses import dataclass, field, fields, is_dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .units import SceneError, to_si

__all__ = [
    "Rod", "Damping", "Ground", "Source", "Push", "Run", "RodModelSettings",
    "Fem3dSettings", "Scene", "SceneError", "load_scene", "scene_from_dict",
    "scene_to_dict", "scene_to_toml", "catalogue", "builtin_scene", "with_updates",
    "ground_frame", "display_unit",
]


# --------------------------------------------------------------------------- schema
def _q(default, unit="", display=None, *, gt=None, ge=None, lt=None, le=None, doc=""):
    """A scalar field: SI `unit`, shown in `display` units, with bounds."""
    return field(default=default, metadata=dict(
        unit=unit, display=display or unit, gt=gt, ge=ge, lt=lt, le=le, doc=doc))


_DISPLAY_SCALE = {"mm": 1e-3, "MPa": 1e6, "deg": math.pi / 180, "mm/s": 1e-3,
                  "kg/m^3": 1.0, "s": 1.0, "m": 1.0, "m/s^2": 1.0, "": 1.0, "m/s": 1.0}


def _check_bounds(x: float, md: dict, path: str) -> None:
    disp = md["display"]
    scale = _DISPLAY_SCALE.get(disp, 1.0)

    def show(v):
        return f"{v / scale:g} {disp}".strip()

    if md["gt"] is not None and not x > md["gt"]:
        raise SceneError(f"{path}: must be greater than {show(md['gt'])}, got {show(x)}")
    if md["ge"] is not None and not x >= md["ge"]:
        raise SceneError(f"{path}: must be at least {show(md['ge'])}, got {show(x)}")
    if md["lt"] is not None and not x < md["lt"]:
        raise SceneError(f"{path}: must be less than {show(md['lt'])}, got {show(x)}")
    if md["le"] is not None and not x <= md["le"]:
        raise SceneError(f"{path}: must be at most {show(md['le'])}, got {show(x)}")


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class Rod:
    """Geometry and material of the cylinder (isotropic, linear at small strain)."""

    length: float = _q(13e-3, "m", "mm", gt=0.0, doc="length L")
    diameter: float = _q(0.58e-3, "m", "mm", gt=0.0, doc="diameter D = 2R")
    youngs_modulus: float = _q(10e6, "Pa", "MPa", gt=0.0, doc="Young's modulus E")
    poisson_ratio: float = _q(0.45, "", gt=-1.0, lt=0.5, doc="Poisson ratio nu")
    density: float = _q(1.1e3, "kg/m^3", gt=0.0, doc="mass density rho (paper: mass-scaled)")
    stimulus_poisson_ratio: float = _q(
        0.5, "", ge=-1.0, le=0.5,
        doc="nu_s of the eigenstrain tensor eps*(D D - nu_s (I - D D)); 0.5 volume preserving")
    response_time: float = _q(
        0.0, "s", ge=0.0, doc="tau_r: eigenstrain relaxes toward the field; 0 = instantaneous")

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    @property
    def second_moment(self) -> float:
        """I = pi R^4 / 4."""
        return math.pi * self.radius**4 / 4.0

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def mass(self) -> float:
        return self.density * self.area * self.length


@dataclass(frozen=True)
class Damping:
    """Kelvin–Voigt (stiffness-proportional) damping on the rate of the total strain."""

    time: float = _q(0.1, "s", ge=0.0, doc="beta: viscous stress = beta * C : dE/dt")


@dataclass(frozen=True)
class Ground:
    """The rigid plane, gravity and Coulomb friction."""

    enabled: bool = field(default=True, metadata=dict(doc="false: free rod, no plane"))
    incline: float = _q(0.0, "rad", "deg", ge=0.0, lt=math.pi / 2,
                        doc="tilt of the plane about the x axis; rises toward +y")
    friction: float = _q(0.5, "", ge=0.0, doc="Coulomb friction coefficient mu")
    gravity: float = _q(9.81, "m/s^2", ge=0.0, doc="magnitude of g (acts along -z)")


@dataclass(frozen=True)
class Source:
    """One stimulus source: light (from a direction) or heat from the ground below.

    The eigenstrain it induces is eps_k(t) * mask(s) * exp(-xi/d), xi the depth below
    the lit surface along the ray toward the source, in the current configuration.
    """

    kind: str = field(default="light", metadata=dict(doc="'light' or 'heat' (from below)"))
    amplitude: float = _q(-0.19, "", gt=-1.0, lt=1.0,
                          doc="alpha_t0 * dT: axial eigenstrain at the surface; <0 contracts")
    elevation: float = _q(math.pi / 3, "rad", "deg", ge=0.0, le=math.pi,
                          doc="light: angle of the incoming light above the ground plane "
                              "(paper's theta); 0 = grazing from +y, 90 deg = from above")
    azimuth: float = _q(0.0, "rad", "deg", ge=-math.pi, le=math.pi,
                        doc="light: rotation about the ground normal; 0 = across the rod, "
                            "from the +y side")
    depth: float = _q(0.0, "m", "mm", ge=0.0, doc="penetration depth d; 0 = the rod radius")
    mask: tuple[float, float] = field(default=(0.0, 1.0), metadata=dict(
        doc="lit part of the rod as fractions of the arc length from the -x end"))
    schedule: tuple[tuple[float, float], ...] = field(default=((0.0, 1.0),), metadata=dict(
        doc="piecewise-linear factor on the amplitude: [[time, factor], ...]; "
            "constant beyond the ends"))


@dataclass(frozen=True)
class Push:
    """A brief uniform push: the centre of mass gains `delta_v` over `duration`."""

    start: float = _q(0.0, "s", ge=0.0, doc="when the push starts")
    duration: float = _q(0.02, "s", gt=0.0, doc="how long it lasts")
    delta_v: tuple[float, float, float] = field(default=(0.0, 1e-3, 0.0), metadata=dict(
        unit="m/s", display="mm/s",
        doc="velocity given to the rod, ground frame [along rod, across/uphill, normal]"))


@dataclass(frozen=True)
class Run:
    """How long to simulate, how often to record, when to stop early."""

    duration: float = _q(3.0, "s", gt=0.0, doc="simulated time")
    output_interval: float = _q(0.01, "s", gt=0.0, doc="time between recorded states")
    stop_when_steady: bool = field(default=True, metadata=dict(
        doc="stop once the rolling velocity is steady"))
    steady_window: float = _q(0.5, "s", gt=0.0,
                              doc="window over which the steady velocity is measured")
    steady_tolerance: float = _q(0.01, "", gt=0.0, lt=1.0,
                                 doc="relative change between windows deemed steady")


@dataclass(frozen=True)
class RodModelSettings:
    """Settings of the reduced-order rod model: its numerics and its section law."""

    section_law: str = field(default="linear", metadata=dict(
        doc="how the eigenstrain loads a cross-section: 'linear' (the paper's eq. 2, "
            "default: stiffness of the unstimulated material, load-free strains from the "
            "disk integrals) or 'finite' (the 3D model's multiplicative law reduced to "
            "the section: the contracted, lit material is stiffer per reference strain, "
            "x1.35 in bending at alpha_t0 = -0.19; needs rod.response_time = 0)"))
    section_swelling: bool = field(default=False, metadata=dict(
        doc="the sections swell with the stimulus's transverse eigenstrain: each "
            "element's contact radius is R (1 - nu_s <eps*>), its mean over the section "
            "(the 3D sections do: 1.046 R in the rolling light-angle rod's middle, "
            "measured); off (default): rigid disks of radius R, as in the paper's rod"))
    bending_viscosity: float = _q(1.0, "", gt=0.0, doc="factor on the Kelvin-Voigt "
                                  "bending couple beta B dkappa/dt (1: the uniaxial law's, "
                                  "default). The 3D law's section carries more: 1.216 in "
                                  "the rolling light-angle rod (finite law); "
                                  "validation.section.slice_viscosity computes it from the "
                                  "3D section (fem3d.section.Slice) at the rod's own "
                                  "steady rolling")
    bending_elasticity: float = _q(1.0, "", gt=0.0, doc="factor on the elastic bending "
                                   "couple B (kappa - kappa*) (1: the section law's, "
                                   "default). The 3D law's section carries more on a thick "
                                   "lit rod: 1.10 at 1.32 mm in the rolling light-angle rod "
                                   "(finite law, 24x3 slice), 1.015 at 0.58 mm; "
                                   "validation.section.slice_viscosity(elastic=True) "
                                   "computes it with bending_viscosity")
    elastic_lag: float = _q(0.0, "s", ge=0.0, doc="lag time tau_e of the elastic bending "
                            "couple: it is turned about the rod's axis by atan(omega "
                            "tau_e), omega the section's spin, as the couple of a section "
                            "whose stress pattern trails the lit pattern the material turns "
                            "through (0: none, default); validation.section.slice_viscosity"
                            "(elastic=True, lag=True) takes it from the 3D section "
                            "with bending_elasticity; steady solves reach it by "
                            "continuation from the rolling without it")
    n_elements: int = field(default=20, metadata=dict(doc="rod elements along the length"))
    integrator: str = field(default="ros34pw2", metadata=dict(
        doc="'ros34pw2' (default: Rosenbrock-W, one Jacobian per step; fastest on "
            "the paper's mass-scaled rods), 'kvaerno3_reduced' (ESDIRK 3(2) with Newton "
            "on the dynamic rows, the kinematic ones eliminated: ~4x faster than "
            "ros34pw2 at the real density, where the stiffness is ~1000x higher), "
            "'kvaerno3' (diffrax's, the same method with Newton on the whole state: "
            "2.5-4x slower), 'kvaerno5', 'implicit_euler'"))
    newton: str = field(default="newton", metadata=dict(
        doc="root finder of diffrax's ESDIRK integrators' implicit stages (not used "
            "by ros34pw2 or kvaerno3_reduced): 'newton' (a Jacobian per iteration, "
            "default), "
            "'chord' (one per stage: ~25% faster on damped rolling, far slower on "
            "undamped or tight-tolerance runs), 'verychord' (one per step: fastest on "
            "smooth runs, far slower through stiff transients)"))
    rtol: float = _q(1e-4, "", gt=0.0, lt=1.0, doc="relative tolerance of the step control")
    atol: float = _q(1e-4, "", gt=0.0, lt=1.0, doc="absolute tolerance, in scaled units "
                     "(positions in R, velocities in R / t_ref); sets the steps of the "
                     "default integrator")
    slip_speed: float = _q(0.002, "", gt=0.0, doc="friction regularisation: slip speed "
                           "scale as a fraction of the reference speed R/t_ref")
    contact_penetration: float = _q(2e-3, "", gt=0.0, lt=0.5, doc="penetration under the "
                                    "rod's own weight as a fraction of R (sets the penalty)")
    contact_damping: float = _q(1.0, "", ge=0.0, doc="normal contact damping as a fraction "
                                "of critical (the section on its contact strip); only keeps "
                                "impacts from ringing")


@dataclass(frozen=True)
class Fem3dSettings:
    """Numerical settings of the 3D finite-element reference (not physics)."""

    mesh: str = field(default="medium", metadata=dict(
        doc="mesh preset (coarse/medium/fine) or AROUNDxRINGSxLAYERS, e.g. '16x1x14'"))
    time_step: float = _q(0.0, "s", ge=0.0, doc="initial time step; 0 = automatic")
    max_time_step: float = _q(0.0, "s", ge=0.0, doc="largest time step; 0 = output interval")
    rho_inf: float = _q(0.8, "", ge=0.0, le=1.0, doc="generalized-alpha spectral radius at "
                        "infinite frequency (1 = no numerical dissipation)")
    rtol: float = _q(1e-6, "", gt=0.0, lt=1.0, doc="Newton tolerance relative to the scene's "
                     "force scale")
    contact_penetration: float = _q(2e-3, "", gt=0.0, lt=0.5, doc="penetration under the "
                                    "rod's own weight as a fraction of R (sets the penalty)")
    stick_ratio: float = _q(1.0, "", gt=0.0, doc="tangential (stick) penalty relative to the "
                            "normal penalty")
    contact_points: int = field(default=8, metadata=dict(
        doc="contact sample points around each lateral facet"))
    contact_damping: float = _q(1.0, "", ge=0.0, doc="normal contact damping as a fraction "
                                "of critical (the rod section on its contact strip)")
    step_tolerance: float = _q(1e-3, "", gt=0.0, lt=1.0, doc="local displacement error per "
                               "time step as a fraction of R (sets the step size)")
    max_travel: float = _q(0.5, "", gt=0.0, le=1.0, doc="largest nodal travel per step as a "
                           "fraction of R (a cap; the error tolerance sets the step)")
    eigenstrain_tangent: bool = field(default=False, metadata=dict(
        doc="exact Newton: put d eps/d u into the 3D tangent (GMRES); measured not to pay"))
    viscous_bbar: bool = field(default=False, metadata=dict(
        doc="Kelvin-Voigt stress with the element's mean volumetric rate (B-bar, as F-bar "
            "for the elastic one); off: the stored reference runs are pointwise (README)"))
    surface_depth: bool = field(default=True, metadata=dict(
        doc="the eigenstrain's depth along the ray measured to the section's current "
            "surface (the polygon of its lateral nodes: DESIGN's definition, where the lit "
            "side swells); off: through the disk of the reference radius about the current "
            "centre (the 3D references before 2026-12-14; 6.8% tighter free curl, README)"))
    checkpoint_every: int = field(default=10, metadata=dict(doc="outputs between checkpoints"))
    write_fields: bool = field(default=True, metadata=dict(doc="write ParaView fields (VTU)"))
    field_every: int = field(default=1, metadata=dict(doc="outputs between field files"))


@dataclass(frozen=True)
class Scene:
    name: str = "scene"
    description: str = ""
    rod: Rod = field(default_factory=Rod)
    damping: Damping = field(default_factory=Damping)
    ground: Ground = field(default_factory=Ground)
    stimulus: tuple[Source, ...] = ()
    push: tuple[Push, ...] = ()
    run: Run = field(default_factory=Run)
    rod_model: RodModelSettings = field(default_factory=RodModelSettings)
    fem3d: Fem3dSettings = field(default_factory=Fem3dSettings)

    def __post_init__(self):
        _validate_scene(self)


_LIST_SECTIONS = {"stimulus": Source, "push": Push}
_KINDS = ("light", "heat")
_INTEGRATORS = ("kvaerno3", "kvaerno3_reduced", "kvaerno5", "implicit_euler", "ros34pw2")
_ROOT_FINDERS = ("chord", "newton", "verychord")
_SECTION_LAWS = ("linear", "finite")


# --------------------------------------------------------------------------- validation
def _validate_scene(s: Scene) -> None:
    for f in fields(Rod):
        _check_field(s.rod, f, "rod")
    for sec in ("damping", "ground", "run", "rod_model", "fem3d"):
        for f in fields(getattr(s, sec)):
            _check_field(getattr(s, sec), f, sec)
    for i, src in enumerate(s.stimulus):
        path = f"stimulus[{i}]"
        for f in fields(Source):
            _check_field(src, f, path)
        if src.kind not in _KINDS:
            raise SceneError(f"{path}.kind: must be one of {_KINDS}, got {src.kind!r}")
        s0, s1 = src.mask
        if not (0.0 <= s0 < s1 <= 1.0):
            raise SceneError(f"{path}.mask: need 0 <= start < end <= 1 (fractions of the "
                             f"length), got {list(src.mask)}")
        ts = [t for t, _ in src.schedule]
        if not src.schedule or any(b <= a for a, b in zip(ts, ts[1:])):
            raise SceneError(f"{path}.schedule: need [[time, factor], ...] with strictly "
                             f"increasing times, got {[list(p) for p in src.schedule]}")
        if src.depth and src.depth > 50 * s.rod.diameter:
            raise SceneError(f"{path}.depth: {src.depth:g} m is more than 50 diameters; "
                             "the field would be uniform (give 0 for the default d = R)")
    for i, p in enumerate(s.push):
        for f in fields(Push):
            _check_field(p, f, f"push[{i}]")
    m = s.rod_model
    if not (isinstance(m.n_elements, int) and 4 <= m.n_elements <= 2000):
        raise SceneError(f"rod_model.n_elements: need an integer from 4 to 2000, "
                         f"got {m.n_elements!r}")
    if m.newton not in _ROOT_FINDERS:
        raise SceneError(f"rod_model.newton: must be one of {_ROOT_FINDERS}, got {m.newton!r}")
    if m.section_law not in _SECTION_LAWS:
        raise SceneError(f"rod_model.section_law: must be one of {_SECTION_LAWS}, "
                         f"got {m.section_law!r}")
    if m.section_law == "finite" and s.rod.response_time > 0:
        raise SceneError("rod_model.section_law: 'finite' needs the instantaneous field "
                         "(rod.response_time = 0); use 'linear' with a response time")
    if m.integrator not in _INTEGRATORS:
        raise SceneError(f"rod_model.integrator: must be one of {_INTEGRATORS}, "
                         f"got {m.integrator!r}")
    for name in ("contact_points", "checkpoint_every", "field_every"):
        v = getattr(s.fem3d, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise SceneError(f"fem3d.{name}: need a positive integer, got {v!r}")
    if s.run.output_interval > s.run.duration:
        raise SceneError("run.output_interval: longer than run.duration; make it shorter")
    if s.rod.length < 2 * s.rod.diameter:
        raise SceneError(f"rod.length: {s.rod.length:g} m is less than two diameters; "
                         "the rod models need a slender cylinder (L >= 2 D)")


def _check_field(obj, f: dataclasses.Field, section: str) -> None:
    md = f.metadata
    path = f"{section}.{f.name}"
    v = getattr(obj, f.name)
    if "gt" in md and isinstance(v, (int, float)) and not isinstance(v, bool):
        if not math.isfinite(v):
            raise SceneError(f"{path}: value {v!r} is not finite")
        _check_bounds(float(v), md, path)


# --------------------------------------------------------------------------- dict <-> scene
def scene_from_dict(d: dict[str, Any]) -> Scene:
    """Build a validated Scene from a nested dict (TOML layout; values may carry units)."""
    if not isinstance(d, dict):
        raise SceneError("scene: expected a table of sections")
    allowed = {f.name for f in fields(Scene)}
    _reject_unknown(d, allowed, "scene")
    kw: dict[str, Any] = {}
    for f in fields(Scene):
        if f.name not in d:
            continue
        v = d[f.name]
        if f.name in ("name", "description"):
            kw[f.name] = str(v)
        elif f.name in _LIST_SECTIONS:
            if isinstance(v, dict):
                v = [v]
            if not isinstance(v, list):
                raise SceneError(f"{f.name}: expected a list of tables ([[{f.name}]])")
            kw[f.name] = tuple(_section_from_dict(_LIST_SECTIONS[f.name], item,
                                                  f"{f.name}[{i}]")
                               for i, item in enumerate(v))
        else:
            kw[f.name] = _section_from_dict(type(getattr(Scene(), f.name)), v, f.name)
    return Scene(**kw)


def _reject_unknown(d: dict, allowed: set[str], path: str) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise SceneError(f"{path}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def _section_from_dict(cls, d, path: str):
    if not isinstance(d, dict):
        raise SceneError(f"{path}: expected a table, got {type(d).__name__}")
    _reject_unknown(d, {f.name for f in fields(cls)}, path)
    kw = {}
    for f in fields(cls):
        if f.name not in d:
            continue
        v, fp, md = d[f.name], f"{path}.{f.name}", f.metadata
        if f.type in ("bool",):
            if not isinstance(v, bool):
                raise SceneError(f"{fp}: expected true or false, got {v!r}")
            kw[f.name] = v
        elif f.type == "str":
            if not isinstance(v, str):
                raise SceneError(f"{fp}: expected a string, got {v!r}")
            kw[f.name] = v
        elif f.type == "int":
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            if isinstance(v, numbers.Integral) and not isinstance(v, bool):
                v = int(v)  # numpy integers from a computed update
            if isinstance(v, bool) or not isinstance(v, int):
                raise SceneError(f"{fp}: expected an integer, got {v!r}")
            kw[f.name] = v
        elif f.name == "mask":
            kw[f.name] = _vector(v, 2, "", fp)
        elif f.name == "delta_v":
            kw[f.name] = _vector(v, 3, "m/s", fp)
        elif f.name == "schedule":
            if not isinstance(v, list) or not all(isinstance(p, list) and len(p) == 2
                                                  for p in v):
                raise SceneError(f"{fp}: expected [[time, factor], ...], got {v!r}")
            kw[f.name] = tuple((to_si(t, "s", f"{fp}[{i}][0]"), to_si(a, "", f"{fp}[{i}][1]"))
                               for i, (t, a) in enumerate(v))
        else:
            kw[f.name] = to_si(v, md["unit"], fp)
    try:
        return cls(**kw)
    except SceneError:
        raise
    except TypeError as exc:  # pragma: no cover - defensive
        raise SceneError(f"{path}: {exc}") from None


def _vector(v, n: int, unit: str, path: str) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise SceneError(f"{path}: expected a list of {n} values, got {v!r}")
    return tuple(to_si(x, unit, f"{path}[{i}]") for i, x in enumerate(v))


def scene_to_dict(scene: Scene, *, units: bool = True) -> dict[str, Any]:
    """Nested dict of the scene. With `units`, values are strings in display units."""

    def conv(x: float, md) -> Any:
        disp = md.get("display", "")
        if not units or not disp:
            return x
        return f"{x / _DISPLAY_SCALE.get(disp, 1.0):.12g} {disp}"

    def section(obj):
        out = {}
        for f in fields(obj):
            v = getattr(obj, f.name)
            if f.name == "schedule":
                out[f.name] = [[conv(t, {"display": "s"}), a] for t, a in v]
            elif f.name == "mask":
                out[f.name] = list(v)
            elif f.name == "delta_v":
                out[f.name] = [conv(x, f.metadata) for x in v]
            elif isinstance(v, float):
                out[f.name] = conv(v, f.metadata)
            else:
                out[f.name] = v
        return out

    d: dict[str, Any] = {"name": scene.name, "description": scene.description}
    for f in fields(Scene):
        v = getattr(scene, f.name)
        if f.name in _LIST_SECTIONS:
            d[f.name] = [section(x) for x in v]
        elif is_dataclass(v):
            d[f.name] = section(v)
    return d


def scene_to_toml(scene: Scene) -> str:
    import tomli_w

    return tomli_w.dumps(scene_to_dict(scene, units=True))


def load_scene(name_or_path: str | Path) -> Scene:
    """A built-in scene by name, or a TOML scene file by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise SceneError(f"scene file {str(p)!r} does not exist")
        try:
            d = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{p}: not valid TOML ({exc})") from None
        d.setdefault("name", p.stem)
        return scene_from_dict(d)
    return builtin_scene(str(name_or_path))


# --------------------------------------------------------------------------- catalogue
def _catalogue_files() -> dict[str, Any]:
    root = resources.files("rodmodel") / "scenes"
    return {f.name[:-5]: f for f in root.iterdir() if f.name.endswith(".toml")}


def catalogue() -> dict[str, str]:
    """Built-in scene names and their one-line descriptions."""
    out = {}
    for name, f in sorted(_catalogue_files().items()):
        d = tomllib.loads(f.read_text())
        out[name] = d.get("description", "")
    return out


def builtin_scene(name: str) -> Scene:
    files = _catalogue_files()
    if name not in files:
        raise SceneError(f"no built-in scene {name!r}; `stimroll scenes` lists them: "
                         f"{sorted(files)}")
    d = tomllib.loads(files[name].read_text())
    d.setdefault("name", name)
    return scene_from_dict(d)


# --------------------------------------------------------------------------- updates
_ALIASES = {"light": "kind=light", "heat": "kind=heat"}


def flat_fields(x, prefix: str = ""):
    """(dotted key, value) pairs of a nested scene dict (`scene_to_dict`), lists as
    key# (their length) and key[i]: what comparisons of two scenes' fields walk."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield from flat_fields(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(x, (list, tuple)):
        yield f"{prefix}#", len(x)
        for i, v in enumerate(x):
            yield from flat_fields(v, f"{prefix}[{i}]")
    else:
        yield prefix, x


def with_updates(scene: Scene, updates: dict[str, Any]) -> Scene:
    """A copy of `scene` with dotted-key updates, validated again.

    Keys: "rod.length", "ground.friction", "stimulus.0.elevation" (or "stimulus[0]..."),
    and "light.X" / "heat.X" for the first source of that kind ("light.angle" is an
    alias of "light.elevation"). Values may carry units ("8 mm").
    """
    d = scene_to_dict(scene, units=False)
    for key, value in updates.items():
        _set_path(d, key, value)
    return scene_from_dict(d)


def display_unit(scene: Scene, key: str) -> str:
    """The unit a dotted scene key is shown in ("light.angle" -> "deg", "rod.length" ->
    "mm"); raises SceneError if the key is not a scalar scene field."""
    d = scene_to_dict(scene, units=False)
    parts = _resolve(d, key)
    cls: Any = Scene
    for p in parts:
        if p.isdigit():
            continue
        f = {f.name: f for f in fields(cls)}.get(p)
        if f is None:
            raise SceneError(f"{key}: no scene field {p!r}")
        if p in _LIST_SECTIONS:
            cls = _LIST_SECTIONS[p]
        elif is_dataclass(getattr(Scene(), p, None)):
            cls = type(getattr(Scene(), p))
        else:
            if "unit" not in f.metadata:
                raise SceneError(f"{key}: not a numeric field; it cannot be varied")
            return f.metadata["display"]
    raise SceneError(f"{key}: names a section, not a field")


def _resolve(d: dict, key: str) -> list[str]:
    """Dotted key -> path parts, with the light./heat. aliases resolved."""
    parts = key.replace("[", ".").replace("]", "").split(".")
    if parts[0] in _ALIASES:
        kind = parts[0]
        idx = [i for i, s in enumerate(d.get("stimulus", [])) if s["kind"] == kind]
        if not idx:
            raise SceneError(f"{key}: the scene has no {kind} source")
        attr = {"angle": "elevation"}.get(parts[1], parts[1]) if len(parts) > 1 else ""
        parts = ["stimulus", str(idx[0]), attr]
    return parts


def _set_path(d: dict, key: str, value: Any) -> None:
    parts = _resolve(d, key)
    node: Any = d
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise SceneError(f"{key}: {'.'.join(parts[:i])} has no item {p!r} "
                                 f"(it has {len(node)})")
            node = node[int(p)]
        elif isinstance(node, dict) and p in node:
            node = node[p]
        else:
            raise SceneError(f"{key}: no scene field {'.'.join(parts[:i + 1])!r}; "
                             f"sections: {sorted(d)}")
    last = parts[-1]
    if not isinstance(node, dict) or last not in node:
        have = sorted(node) if isinstance(node, dict) else []
        raise SceneError(f"{key}: no scene field {last!r} here; fields: {have}")
    node[last] = value


# --------------------------------------------------------------------------- geometry
def ground_frame(ground: Ground) -> tuple[tuple[float, ...], tuple[float, ...],
                                          tuple[float, ...]]:
    """Unit vectors (along, across/uphill, normal) of the ground plane, lab frame."""
    a = ground.incline
    return (1.0, 0.0, 0.0), (0.0, math.cos(a), math.sin(a)), (0.0, -math.sin(a), math.cos(a))


def source_direction(src: Source, ground: Ground) -> tuple[float, float, float]:
    """Unit vector u_k from the rod toward the source (lab frame)."""
    ex, ey, n = ground_frame(ground)
    if src.kind == "heat":
        return tuple(-c for c in n)
    ce, se = math.cos(src.elevation), math.sin(src.elevation)
    ca, sa = math.cos(src.azimuth), math.sin(src.azimuth)
    return tuple(ce * (ca * y + sa * x) + se * z for x, y, z in zip(ex, ey, n))


def effective_depth(src: Source, rod: Rod) -> float:
    return src.depth if src.depth > 0 else rod.radius
