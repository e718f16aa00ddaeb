"""Run a scene with the 3D model: ``simulate(scene) -> Fem3dResult``.

The rod (an O-grid hex mesh, :mod:`fem3d.mesh`) starts straight and at rest,
lying on the ground plane (its axis at height R along the normal; the section
is turned with the incline so that a polygon vertex touches), and is stepped by
:class:`fem3d.dynamics.Integrator` through the scene's stimulus schedule and
pushes.  States are recorded every ``scene.run.output_interval``; the summary
figures come from :func:`rodmodel.measures.rolling_measures` on the centreline
of node-layer centres, exactly as for the rod model.

Run directory (``out``): ``summary.json``, ``scene.toml``, ``trajectory.npz``
(t, centreline x (n, M, 3), spin, energies), ``cm_path.png``,
``snapshots.png`` (the rod model's plots), ``fields/step_NNNNN.vtu`` and
``fields.pvd`` (ParaView: displacement, velocity, contact pressure on the nodes;
eigenstrain and von Mises stress per element), and ``checkpoint.npz`` (the
complete time-step state every ``checkpoint_every`` outputs; ``resume=True``
continues from it).  A run that fails (Newton below the step floor, non-finite
state, runaway energy) raises :class:`Fem3dError` whose ``.result`` holds every
state recorded before the failure; the run directory is written first.

Numerical settings (``scene.fem3d``, defaults): ``rho_inf`` (0.8), ``rtol``
(1e-6), ``contact_penetration`` (2e-3), ``stick_ratio`` (1.0),
``contact_damping`` (1.0 = critical), ``contact_points`` (8 around per facet),
``step_tolerance`` (local displacement error per step, 1e-3 R),
``max_time_step`` (output interval), ``max_travel`` (a cap, 0.5 R per step),
``eigenstrain_tangent`` (False), ``viscous_bbar`` (False), ``surface_depth`` (True),
``checkpoint_every`` (10 outputs), ``write_fields`` (True), ``field_every`` (1).
"""
from __future__ import annotations

import json
import dataclasses
import math
import warnings
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rodmodel.measures import energy_scale
from rodmodel.simulation import SimulationError
from rodmodel.scene import Scene, SceneError, flat_fields, ground_frame, scene_to_dict

__all__ = ["Fem3dResult", "Fem3dError", "build_model", "simulate", "check_supported",
           "settings", "write_run", "lab_mesh", "transfer_state", "export_state",
           "stored_state", "checkpoint_mesh", "law_of", "LAW_FIELDS"]

_POWER_KEYS = ("stimulus", "viscous", "contact", "push")


def settings(scene: Scene) -> dict:
    """Numerical settings (scene.fem3d) as a dict."""
    return dataclasses.asdict(scene.fem3d)


class Fem3dError(SimulationError):
    """A 3D run that could not continue; ``.result`` holds the part that ran."""


@dataclass
class Fem3dResult:
    scene: Scene
    t: np.ndarray                # (n,) s
    x: np.ndarray                # (n, M, 3) centreline (node-layer centres), m
    spin_rate: np.ndarray        # (n,) rad/s about the rod axis
    kinetic: np.ndarray          # (n,) J
    power_records: dict = field(default_factory=dict)  # (n,) arrays, W (DynamicModel.power_budget)
    mesh_info: dict = field(default_factory=dict)
    status: str = "completed"    # completed | steady | failed
    message: str = ""
    compile_time: float = 0.0
    run_time: float = 0.0
    steps: int = 0
    rejected_steps: int = 0
    stats: dict = field(default_factory=dict)
    measures: dict = field(default_factory=dict)

    @property
    def spin(self):
        return self.spin_rate

    def trajectory_arrays(self) -> dict:
        return dict(t=self.t, x=self.x, spin=self.spin_rate, kinetic=self.kinetic,
                    **{f"power_{k}": v for k, v in self.power_records.items()})

    @property
    def budget_t(self) -> np.ndarray:
        """(n,) s: the times of `power`, the records (as RodResult.budget_t)."""
        return self.t

    def power(self) -> dict:
        """The power budget of every recorded state (W), (n,) arrays with the
        rod model's keys (:meth:`fem3d.dynamics.DynamicModel.power_budget`):
        stimulus (the drive), viscous (>= 0, lost), contact, push."""
        return dict(self.power_records)

    def mean_power(self) -> dict:
        """The power budget (W) averaged over the last steady window."""
        from rodmodel.measures import window_mean

        if not self.power_records:
            return {}
        return window_mean(self.t, self.power_records, self.scene.run.steady_window)

    def summary(self) -> dict:
        try:
            from rodmodel import __version__
        except Exception:  # noqa: BLE001
            __version__ = "?"
        return {
            "model": "fem3d", "version": __version__, "scene": self.scene.name,
            "status": self.status, "message": self.message,
            "simulated_time": float(self.t[-1] - self.t[0]) if len(self.t) else 0.0,
            "compile_time_s": self.compile_time, "run_time_s": self.run_time,
            "steps": self.steps, "rejected_steps": self.rejected_steps,
            **self.mesh_info, "solver": self.stats, **self.measures,
            "power_W": self.mean_power(),
        }


def check_supported(scene: Scene) -> None:
    """Raise SceneError naming the field of a scene the 3D model cannot run."""
    for src in scene.stimulus:
        if src.kind not in ("light", "heat"):
            raise SceneError(f"stimulus.kind: the 3D model supports light and heat, got {src.kind!r}")
    lo = sum(min(s.amplitude, 0.0) for s in scene.stimulus)
    hi = sum(max(s.amplitude, 0.0) for s in scene.stimulus)
    nu_s = scene.rod.stimulus_poisson_ratio
    fmax = max([abs(f) for s in scene.stimulus for _, f in s.schedule], default=1.0)
    if 1 + fmax * lo <= 0.05 or 1 - nu_s * fmax * lo <= 0.05 or 1 - nu_s * fmax * hi <= 0.05:
        raise SceneError("stimulus.amplitude: the summed eigenstrain of the sources would "
                         "collapse the material stretch (1 + eps or 1 - nu_s eps <= 0.05) "
                         "in the 3D model")
    from .mesh import resolve_mesh
    try:
        res = resolve_mesh(scene.fem3d.mesh, scene.rod.length, scene.rod.radius)
    except ValueError as exc:
        raise SceneError(f"fem3d.mesh: {exc}") from None
    if res.n_elements > 60000:
        raise SceneError(f"fem3d.mesh: {scene.fem3d.mesh!r} gives {res.n_elements} elements "
                         "for this rod; the 3D model is limited to 60,000 here")
    # the layers must follow the rod's curl: the largest eigen-curvature its sources can
    # give (linear law, any obliquity) over the length, per layer. A layer bent through
    # more than half a turn cannot represent it (a long lit rod coils: L/D = 250 at the
    # paper's amplitude curls through 42 rad, 3.2 rad per layer of 16x1x14); through
    # more than half a radian a hex8 layer misses the arc's chord by > 1%, which a
    # short run that never curls that far (tests, first milliseconds) may accept
    from rodmodel.stimulus import largest_eigen_curvature

    k_max = largest_eigen_curvature(scene)
    turn = k_max * scene.rod.length / res.n_along
    if turn > 0.5:
        need = math.ceil(k_max * scene.rod.length / 0.5)
        msg = (f"fem3d.mesh: {scene.fem3d.mesh!r} has {res.n_along} layers along this "
               f"{1e3 * scene.rod.length:g} mm rod, and its stimulus can curl it by "
               f"{k_max * 1e-3:.3g} /mm: {turn:.2f} rad per layer. Use at least {need} "
               f"layers, e.g. '{res.n_around}x{res.n_radial}x{need}'")
        if turn > math.pi:
            raise SceneError(msg + " (more than half a turn per layer cannot work)")
        warnings.warn(msg + " (more than 0.5 rad per layer: > 1% chord error once it "
                      "curls)", stacklevel=2)


def _rotation_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def lab_mesh(scene: Scene, mesh):
    """The reference O-grid (:func:`fem3d.mesh.cylinder_mesh`, axis along x) and
    the rod's start placement in the lab (the same mesh turned with the incline
    and lifted to lie on the ground), both ``skfem.MeshHex``."""
    import skfem

    from .mesh import cylinder_mesh

    ref = cylinder_mesh(scene.rod.length, scene.rod.radius, mesh)
    n = np.array(ground_frame(scene.ground)[2])
    p = _rotation_x(scene.ground.incline) @ ref.p + scene.rod.radius * n[:, None]
    return ref, skfem.MeshHex(p, ref.t, sort_t=False)


def build_model(scene: Scene, mesh=None):
    """The :class:`fem3d.dynamics.DynamicModel` of a scene (mesh = preset name,
    MeshResolution, or None for ``scene.fem3d.mesh``) and its settings."""
    from rodmodel.stimulus import point_eigenstrain, source_arrays

    from . import kernels as kn
    from .contact import contact_law
    from .dynamics import DynamicModel

    check_supported(scene)
    st = settings(scene)
    rod, gr = scene.rod, scene.ground
    R = rod.radius
    ref, lab = lab_mesh(scene, st["mesh"] if mesh is None else mesh)
    ex, ey, n = (np.array(v) for v in ground_frame(gr))
    mat = kn.material(rod.youngs_modulus, rod.poisson_ratio, rod.stimulus_poisson_ratio,
                      scene.damping.time)
    gravity = np.array([0.0, 0.0, -gr.gravity])
    law = (contact_law(rod, gr, penetration=st["contact_penetration"],
                       stick_ratio=st["stick_ratio"], damping=st["contact_damping"])
           if gr.enabled else None)
    pushes = [(pu.start, pu.duration,
               (pu.delta_v[0] * ex + pu.delta_v[1] * ey + pu.delta_v[2] * n) / pu.duration)
              for pu in scene.push]
    stim = None
    if scene.stimulus:
        import jax.numpy as jnp

        src = source_arrays(scene)

        def stim(points, centres, axes, s_frac, t, surface=None):
            return point_eigenstrain(points, centres, axes, s_frac, t, src, R, jnp, surface)

    model = DynamicModel(lab, mat, rod.density, gravity, R, law=law, stimulus=stim,
                         response_time=rod.response_time, pushes=pushes,
                         n_circ=int(st["contact_points"]),
                         eigenstrain_tangent=bool(st["eigenstrain_tangent"]),
                         viscous_bbar=bool(st["viscous_bbar"]),
                         surface_depth=bool(st["surface_depth"]))
    model.reference_mesh = ref
    return model, st


def _control(scene: Scene, model, st):
    from .dynamics import StepControl

    rod = scene.rod
    dt_out = scene.run.output_interval
    dt0 = st["time_step"] if st["time_step"] > 0 else 0.25 * dt_out
    dt_max = st["max_time_step"] if st["max_time_step"] > 0 else dt_out
    amp = max([abs(s.amplitude) for s in scene.stimulus], default=0.0)
    weight = model.mass * scene.ground.gravity
    bend = rod.youngs_modulus * rod.second_moment * amp / (rod.radius * rod.length)
    push = max([model.mass * float(np.linalg.norm(pu.delta_v)) / pu.duration
                for pu in scene.push], default=0.0)
    F = max(weight, bend, push, 1e-9 * rod.youngs_modulus * rod.radius**2)
    return StepControl(dt=min(dt0, dt_max), dt_min=1e-4 * min(dt0, dt_max), dt_max=dt_max,
                       rtol=st["rtol"], force_scale=F, length_scale=rod.radius,
                       max_travel=st["max_travel"], error_tolerance=st["step_tolerance"])


def _checkpoint_path(source) -> Path:
    path = Path(source)
    return path / "checkpoint.npz" if path.is_dir() else path


def checkpoint_mesh(source, d: dict | None = None) -> str:
    """The mesh (preset or AROUNDxRINGSxLAYERS) of a 3D run's checkpoint or state
    file (``source``: its directory or the file; ``d``: its arrays, if read)."""
    ck = _checkpoint_path(source)
    if d is None:
        with np.load(ck, allow_pickle=False) as f:
            d = {k: f[k] for k in f.files if k == "mesh"}
    if "mesh" in d:
        return str(d["mesh"])
    # checkpoints before 2026-12-13 name no mesh: the run's summary does
    summary = ck.parent / "summary.json"
    if not summary.exists():
        raise SceneError(f"start_from: {ck} does not say its mesh and there is no "
                         f"{summary} beside it; rerun the source with this version")
    return str(json.loads(summary.read_text())["mesh"])


def transfer_state(source, scene: Scene, model):
    """The state of another 3D run of ``scene``'s rod, on any mesh, carried onto
    ``model``'s mesh: ``(DynState, info)``.

    ``source`` is that run's directory (or its ``checkpoint.npz``).  Displacement
    and velocity are interpolated node by node through the reference
    configuration (:func:`fem3d.mesh.interpolation_matrix`: exact for rigid
    motions, so a rod that has turned many times arrives turned), and the rod is
    lifted along the ground normal until it is no deeper in the ground than the
    source was (a finer polygon bulges out between the coarser one's vertices); a lagged
    eigenstrain (``rod.response_time`` > 0) is taken from the nearest source
    element; the acceleration is interpolated too and the start taken to be in
    dynamic balance with it, while the incompatible modes (solved for elastic
    equilibrium, their rates following the nodes') and the contact's stick
    anchors relax over the first steps
    (:meth:`fem3d.dynamics.DynamicModel.initial_state`).  The time continues from
    the source's.  Why: a finer mesh started from a coarser mesh's steady state
    only has to settle the difference (mesh sequencing), not the whole
    transient from rest, which is hours on the medium mesh.
    """
    from scipy.spatial import cKDTree

    from .mesh import interpolation_matrix

    ck = _checkpoint_path(source)
    if not ck.exists():
        raise SceneError(f"start_from: no checkpoint at {ck}; give the directory of a 3D "
                         "run (stimroll fem ... --out DIR) or its checkpoint.npz")
    d = dict(np.load(ck, allow_pickle=False))
    src_mesh = checkpoint_mesh(ck, d)
    for key, ours in (("rod_length", scene.rod.length), ("rod_radius", scene.rod.radius)):
        if key in d and not math.isclose(float(d[key]), ours, rel_tol=1e-9):
            raise SceneError(f"start_from: the source run's {key} is {float(d[key]):.6g} m, "
                             f"this scene's {ours:.6g} m; start from a run of the same rod")
    _, src_lab = lab_mesh(scene, src_mesh)
    n_src = src_lab.nvertices
    if d["u"].shape != (3 * n_src,):
        raise SceneError(f"start_from: {ck} holds {d['u'].size // 3} nodes, its mesh "
                         f"{src_mesh!r} has {n_src}; the checkpoint and its mesh disagree")
    P = interpolation_matrix(src_lab, model.mesh.p)
    u0 = P @ d["u"].reshape(-1, 3)
    v0 = (P @ d["v"].reshape(-1, 3)).ravel()
    # A finer polygon's surface nodes between the coarser one's vertices land below
    # the ground by up to R (1 - cos(pi / n_around)) (0.02 R from 16 around), ten
    # times the static contact penetration: a violent start (Newton failed).  Lift
    # the rod, rigidly, so that its lowest node is as deep as the source's.
    n = np.array(ground_frame(scene.ground)[2])
    depth_src = -np.min((src_lab.p.T + d["u"].reshape(-1, 3)) @ n)
    depth_new = -np.min((model.mesh.p.T + u0) @ n)
    u0 = (u0 + max(depth_new - depth_src, 0.0) * n).ravel()
    eps0 = None
    if model.response_time > 0:
        centre = lambda m: m.p[:, m.t].mean(axis=1).T  # noqa: E731
        _, near = cKDTree(centre(src_lab)).query(centre(model.mesh))
        eps_src = d["eps"].astype(float)
        eps0 = np.repeat(eps_src.mean(axis=1)[near][:, None], eps_src.shape[1], axis=1)
    t0 = float(d["t"])
    info = dict(run=str(source), mesh=src_mesh, t=t0)
    a0 = (P @ d["a"].reshape(-1, 3).astype(float)).ravel()
    return model.initial_state(t0, u0, v0, eps0=eps0, a0=a0), info


#: what :func:`transfer_state` reads from a checkpoint
_START_KEYS = ("t", "u", "v", "a", "eps", "mesh", "rod_length", "rod_radius")
#: what :func:`stored_state` also needs to rebuild the state exactly on its own mesh
_EXACT_KEYS = ("mode_alpha", "mode_v", "G")


def export_state(source, path) -> Path:
    """Write the part of a 3D run's last checkpoint that another run can start
    from (``start_from=path``) and that :func:`stored_state` rebuilds exactly on
    its own mesh: time, displacement, velocity, the incompatible modes' amplitudes
    and rates, and the contact's stick anchors (float64); acceleration, force and
    eigenstrain (float32: seed quantities that relax over the first steps, or
    are recomputed); mesh and rod size; compressed, ~1/10 of the checkpoint (the
    modes' sensitivities and accelerations and the records stay behind)."""
    d = dict(np.load(_checkpoint_path(source), allow_pickle=False))
    missing = [k for k in _START_KEYS + _EXACT_KEYS if k not in d]
    if missing:
        raise SceneError(f"export_state: {source} lacks {missing}; resume it once with "
                         "this version so that its checkpoint names its mesh")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = _START_KEYS + _EXACT_KEYS + (("contact_tau",) if "contact_tau" in d else ())
    out = {k: d[k].astype(np.float32) if k in ("a", "eps", "G") else d[k] for k in keys}
    if "scene_json" in d:  # the 3D law the state is in balance with (stored_state checks it)
        out["law"] = np.array(json.dumps(law_of(json.loads(str(d["scene_json"])))))
    np.savez_compressed(path, **out)
    return path


#: the fem3d settings that change the 3D model's law (not only its numerics): a stored
#: state's stresses are in balance with these
LAW_FIELDS = ("viscous_bbar", "surface_depth")


def law_of(scene: Scene | dict) -> dict:
    """The 3D law (LAW_FIELDS) a scene asks for, {field: bool}; a scene as written by
    scene_to_dict (a checkpoint's scene_json) that does not name a setting predates it:
    off (both came in as options; surface_depth is on by default since 2026-12-14)."""
    if isinstance(scene, Scene):
        return {k: bool(getattr(scene.fem3d, k)) for k in LAW_FIELDS}
    given = scene.get("fem3d", {})
    return {k: bool(given.get(k, False)) for k in LAW_FIELDS}


def stored_state(source, scene: Scene, model):
    """A stored 3D state (a run directory, its checkpoint, or an
    :func:`export_state` file) as a :class:`fem3d.dynamics.DynState` of
    ``model``: ``(DynState, exact)``.  On the source's own mesh, and where it
    carries the incompatible modes and their rates, it is the run's state
    itself (``exact`` True), which is what a diagnosis of its stresses and
    dissipation needs; otherwise it is carried over by :func:`transfer_state`,
    whose modes are re-solved for elastic equilibrium (a rolling rod's are
    rate-dominated: re-solved, the 16x1x14 light-angle state dissipates 492.7
    against its own 444.9 uW, the section's in-plane part 85.9 against 37.3)."""
    from .dynamics import DynState

    ck = _checkpoint_path(source)
    if not ck.exists():
        raise SceneError(f"no 3D state at {ck}; give a 3D run directory, its checkpoint.npz "
                         "or a state file of fem3d.simulate.export_state")
    with np.load(ck, allow_pickle=False) as f:
        d = {k: f[k] for k in f.files}
    same = d["u"].shape == (model.ndof,) and np.allclose(
        lab_mesh(scene, checkpoint_mesh(ck, d))[1].p, model.mesh.p, rtol=0,
        atol=1e-9 * scene.rod.radius)
    if same and all(k in d for k in _EXACT_KEYS) and (
            model.contact is None or "contact_tau" in d):
        if "law" in d:  # its own state is only in balance under the law it was run with
            ran, want = json.loads(str(d["law"])), law_of(scene)
            for k in LAW_FIELDS:
                if k in ran and ran[k] != want[k]:
                    raise SceneError(
                        f"fem3d.{k}: {source} was run with fem3d.{k} = "
                        f"{str(ran[k]).lower()}, the scene asks for {str(want[k]).lower()}; "
                        f"its stresses are in balance only under its own law: set "
                        f"fem3d.{k}={str(ran[k]).lower()} (--set) or give a state run "
                        "with this one")
        d = {k: np.asarray(v, dtype=np.float64) for k, v in d.items()
             if np.issubdtype(np.asarray(v).dtype, np.number)}
        # an exported state leaves out what it can rebuild: the modes were solved at u,
        # and their acceleration only seeds the integrator
        d.setdefault("mode_u", d["u"])
        d.setdefault("mode_a", np.zeros_like(d["mode_v"]))
        return DynState.from_arrays(d, model.ne), True
    return transfer_state(source, scene, model)[0], False


def simulate(scene: Scene, mesh=None, progress: bool = False, out=None,
             resume: bool = False, start_from=None) -> Fem3dResult:
    """Run ``scene`` with the 3D model (see the module doc).  ``out``: run
    directory for fields and checkpoints (and, at the end, summary and plots);
    ``resume``: continue from ``out/checkpoint.npz`` when it exists;
    ``start_from``: instead of from rest, start from the last checkpoint of
    another 3D run of the same rod on any mesh (:func:`transfer_state`; ignored
    when resuming).  The summary then names it (``started_from``) and its
    figures cover the part simulated here."""
    from rodmodel.measures import (loading_events, progress_note, rolling_measures,
                                   steady_change)

    from .dynamics import ConvergenceError, DynState, GeneralizedAlpha, Integrator
    from .mesh import resolution_string, resolve_mesh

    t_wall0 = time.perf_counter()
    model, st = build_model(scene, mesh)
    ctrl = _control(scene, model, st)
    integ = Integrator(model, ctrl, GeneralizedAlpha(st["rho_inf"]))
    run = scene.run
    dt_out = run.output_interval
    n_out = int(math.ceil(run.duration / dt_out - 1e-9))
    stops = loading_events(scene)  # the steps land on schedule points and pushes
    out = Path(out) if out is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)  # checkpoints go there, fields or not
    writer = _FieldWriter(model, out / "fields", out / "fields.pvd") if (
        out is not None and st["write_fields"]) else None
    ck = out / "checkpoint.npz" if out is not None else None

    rec_t, rec_x, rec_spin, rec_ke, rec_pw = [], [], [], [], []
    k0 = 0
    started_from = None
    if resume and ck is not None and ck.exists():
        d = dict(np.load(ck, allow_pickle=False))
        if "scene_json" in d:  # checkpoints before 2026-12-14 do not say their scene
            _check_resumed_scene(json.loads(str(d["scene_json"])), scene, ck)
        state = DynState.from_arrays(d, model.ne)
        k0 = int(d["k"])
        if "started_from" in d:
            started_from = json.loads(str(d["started_from"])) or None
        ctrl.dt = float(d["dt"])
        rec_t, rec_x = list(d["rec_t"]), list(d["rec_x"])
        rec_spin, rec_ke = list(d["rec_spin"]), list(d["rec_ke"])
        # checkpoints before 2026-12-12 have no power records: NaN for those
        rec_pw = list(d["rec_power"]) if "rec_power" in d else [
            np.full(len(_POWER_KEYS), np.nan)] * len(rec_t)
        if writer is not None:
            writer.entries = [tuple(e) for e in json.loads(str(d["pvd"]))]
    elif start_from is not None:
        state, started_from = transfer_state(start_from, scene, model)
        k0 = int(round(state.t / dt_out))
        if k0 >= n_out:
            raise SceneError(f"run.duration: the run starts at t = {state.t:.4g} s (from "
                             f"{started_from['run']}) and its duration is "
                             f"{run.duration:.4g} s; set a longer run.duration")
    else:
        state = model.initial_state(0.0)
    mesh_spec = st["mesh"] if mesh is None else mesh
    resolution = resolution_string(resolve_mesh(mesh_spec, scene.rod.length, scene.rod.radius))
    mesh_name = mesh_spec if isinstance(mesh_spec, str) else resolution
    # what another run needs to start from this one's checkpoints (transfer_state)
    identity = dict(mesh=resolution,
                    rod_length=scene.rod.length, rod_radius=scene.rod.radius,
                    started_from=json.dumps(started_from),
                    scene_json=json.dumps(scene_to_dict(scene, units=False)))
    e_ref = energy_scale(scene, model.mass)
    compile_time = time.perf_counter() - t_wall0

    def record(s):
        rec_t.append(s.t)
        rec_x.append(model.centreline(s.u))
        rec_spin.append(model.spin(s.u, s.v))
        rec_ke.append(model.kinetic_energy(s.v))
        pw = model.power_budget(s)
        rec_pw.append(np.array([pw[k] for k in _POWER_KEYS]))

    if not rec_t:
        record(state)
        if writer is not None:
            writer.write(state, 0)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=run.duration, unit="sim s", initial=state.t,
                   bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} sim s "
                   "[{elapsed}<{remaining}{postfix}]")
    status, message = "completed", ""
    for k in range(k0, n_out):
        t_target = min(run.duration, (k + 1) * dt_out)
        try:
            state = integ.advance(state, t_target, stops)
            if not (np.all(np.isfinite(state.u)) and np.all(np.isfinite(state.v))):
                raise ConvergenceError(f"non-finite state at t = {state.t:.6g} s", state.t,
                                       ctrl.dt, math.inf)
            ke = model.kinetic_energy(state.v)
            if ke > 100 * e_ref:
                raise ConvergenceError(
                    f"the kinetic energy ran away at t = {state.t:.6g} s ({ke:.3g} J, more "
                    f"than 100x the scene's energy scale {e_ref:.3g} J)", state.t, ctrl.dt,
                    math.inf)
        except ConvergenceError as err:
            status, message = "failed", f"stopped at t = {rec_t[-1]:.4g} s: {err}"
            break
        record(state)
        if writer is not None and (k + 1) % int(st["field_every"]) == 0:
            writer.write(state, k + 1)
        if bar is not None:
            bar.set_postfix_str(progress_note(rec_t, rec_x, scene), refresh=False)
            bar.update(state.t - bar.n)
        if ck is not None and ((k + 1) % int(st["checkpoint_every"]) == 0):
            _checkpoint(ck, state, k + 1, ctrl.dt, rec_t, rec_x, rec_spin, rec_ke, rec_pw, writer,
                        identity)
        if run.stop_when_steady and len(rec_t) > 3:
            if steady_change(np.array(rec_t), np.array(rec_x), scene) < run.steady_tolerance:
                status, message = "steady", f"velocity steady at t = {state.t:.4g} s"
                break
    if bar is not None:
        bar.close()
    if ck is not None and status != "failed":
        _checkpoint(ck, state, len(rec_t) - 1, ctrl.dt, rec_t, rec_x, rec_spin, rec_ke, rec_pw,
                    writer, identity)
    integ.fact.release()
    stats = integ.stats
    res = Fem3dResult(
        scene=scene, t=np.array(rec_t), x=np.array(rec_x), spin_rate=np.array(rec_spin),
        kinetic=np.array(rec_ke),
        power_records={k: np.array(rec_pw)[:, i] for i, k in enumerate(_POWER_KEYS)},
        mesh_info=dict(n_elements=int(model.ne), n_nodes=int(model.ndof // 3), n_dofs=int(model.ndof),
                       mesh=mesh_name,
                       **({"started_from": started_from} if started_from else {})),
        status=status, message=message, compile_time=compile_time,
        run_time=time.perf_counter() - t_wall0 - compile_time, steps=stats.steps,
        rejected_steps=stats.rejected,
        stats=dict(newton_iterations=stats.iterations, factorizations=stats.factorizations,
                   assemblies=stats.assemblies, time_assembly_s=stats.time_assembly,
                   time_contact_s=stats.time_contact, time_factor_s=stats.time_factor,
                   time_solve_s=stats.time_solve, time_eigenstrain_s=stats.time_eps,
                   final_time_step_s=ctrl.dt))
    if len(res.t) >= 2:
        res.measures = rolling_measures(res.t, res.x, scene, spin=res.spin_rate,
                                        ground_load=model.layer_loads(state.pressure))
    res.final_state = state
    res.model = model
    if out is not None:
        write_run(res, out)
    if status == "failed":
        raise Fem3dError(f"{scene.name}: {message}", res)
    return res


#: what a resumed run may change: how long it runs and how it stops and writes
_RESUME_MAY_CHANGE = ("name", "run.duration", "run.stop_when_steady", "run.steady_tolerance",
                      "fem3d.checkpoint_every", "fem3d.write_fields", "fem3d.field_every")


def _check_resumed_scene(stored: dict, scene: Scene, ck) -> None:
    """Refuse to resume a checkpoint with a scene that differs from the one it was run
    with in anything but ``_RESUME_MAY_CHANGE`` (a resumed run must be the same run)."""
    old = {k: json.dumps(v) for k, v in flat_fields(stored)}
    new = {k: json.dumps(v) for k, v in flat_fields(scene_to_dict(scene, units=False))}
    changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k)
                     and k not in _RESUME_MAY_CHANGE)
    if changed:
        first = ", ".join(f"{k} ({old.get(k, 'unset')} -> {new.get(k, 'unset')})"
                          for k in changed[:3])
        raise SceneError(f"resume: {ck} was run with another scene: {first}"
                         f"{' ...' if len(changed) > 3 else ''}; resume with its scene "
                         f"(only {', '.join(_RESUME_MAY_CHANGE)} may change), or start a "
                         "new run from its state with --start-from")


def _checkpoint(path, state, k, dt, rec_t, rec_x, rec_spin, rec_ke, rec_pw, writer, identity):
    tmp = path.with_suffix(".tmp.npz")
    pvd = json.dumps(writer.entries if writer is not None else [])
    np.savez(tmp, **state.arrays(), k=np.int64(k), dt=np.float64(dt), rec_t=np.array(rec_t),
             rec_x=np.array(rec_x), rec_spin=np.array(rec_spin), rec_ke=np.array(rec_ke),
             rec_power=np.array(rec_pw), pvd=np.array(pvd),
             **{key: np.array(v) for key, v in identity.items()})
    tmp.replace(path)


def write_run(result: Fem3dResult, out) -> Path:
    """summary.json, scene.toml, trajectory.npz and plots, as the rod model writes them."""
    from rodmodel.output import write_run as write_rod_layout

    return write_rod_layout(result, Path(out))


class _FieldWriter:
    """VTU per output plus a .pvd collection (ParaView), via meshio."""

    def __init__(self, model, folder: Path, pvd: Path):
        import skfem.io.meshio as skm

        self.model = model
        self.folder = Path(folder)
        self.pvd = Path(pvd)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.base = skm.to_meshio(model.mesh)
        self.entries = []

    def write(self, state, k: int):
        import meshio

        m = self.model
        pd = {"displacement": state.u.reshape(-1, 3), "velocity": state.v.reshape(-1, 3)}
        if m.contact is not None and state.pressure is not None:
            pd["contact_pressure"] = m.contact.nodal_pressure(state.pressure)
        w = m.geometry_np.wdet
        cd = {"eigenstrain": [np.einsum("eq,eq->e", w, state.eps) / w.sum(axis=1)],
              "von_mises": [m.von_mises(state)]}
        mesh = meshio.Mesh(self.base.points, self.base.cells, point_data=pd, cell_data=cd)
        name = f"step_{k:05d}.vtu"
        meshio.write(self.folder / name, mesh)
        self.entries = [e for e in self.entries if e[1] != f"{self.folder.name}/{name}"]
        self.entries.append((float(state.t), f"{self.folder.name}/{name}"))
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                 "  <Collection>"]
        lines += [f'    <DataSet timestep="{t:.9g}" group="" part="0" file="{f}"/>'
                  for t, f in sorted(self.entries)]
        lines += ["  </Collection>", "</VTKFile>"]
        self.pvd.write_text("\n".join(lines) + "\n")
