"""Run one scene in both models and hold them side by side.

    stimroll compare NAME|FILE [--mesh PRESET] [--out DIR] [--set key=value ...]

Both models read the same Scene and the same eigenstrain law, and are measured by the
same code (`rodmodel.measures.rolling_measures`), so a difference here is a difference
of the models (or of their numerical settings), not of bookkeeping.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rodmodel.measures import ground_coordinates, mass_centre
from rodmodel.output import jsonable
from rodmodel.scene import Scene
from validation.section import (couple_factors, lag_time, nearest_rotation,
                                rod_section_load, roll_slice, section_slice,
                                viscous_split_couple)

COMPARED = ("mean_velocity", "steady_velocity", "spin_rate", "heading_change",
            "radius_of_curvature", "rolling_per_turn", "feet_distance", "feet_turn")
POWER = ("stimulus", "viscous", "contact")  # W, averaged over the last steady window


def relative_difference(rod: float, ref: float) -> float:
    """(rod - ref) / |ref|; nan when the reference is zero or not finite."""
    if not (math.isfinite(rod) and math.isfinite(ref)) or ref == 0:
        return math.nan
    return (rod - ref) / abs(ref)


def track_difference(t, centreline, scene: Scene, track: dict, window: float = 0.5) -> dict:
    """A run (t (n,), centreline (n, M, 3)) against a stored track of another run of the
    same scene (validation.reference: time (s), distance (m), chord (m), (k,) arrays),
    at the track's times up to the end both reach:

    - distance: the largest difference of the distance rolled, over the track's distance
      at the common end;
    - curl: the largest difference of the end-to-end chord, over how far the track's
      rod has curled in (rod length minus its chord) at the common end;
    - speed, reference_speed: each run's over the last ``window`` s before the common
      end (m/s);
    - half_time, reference_half_time: when each run's chord first passes half-way
      from the track's first chord to its last (s; nan if it does not): when the curl
      (or a fold) happens, which the largest differences above mix with how far;
    - heading, reference_heading: each run's turn at the common end (rad), where the
      track has headings (nan otherwise);
    - series: both runs at the track's times (time, distance, chord, heading and the
      track's reference_distance, reference_chord, reference_heading where it has
      them; lists, SI), for a plot.
    """
    from rodmodel.measures import end_speed, shape_track

    t = np.asarray(t)
    keep = track["time"] <= t[-1] + 1e-9
    times = track["time"][keep]
    if len(times) < 2:
        raise ValueError(f"the run ends at {t[-1]:.3g} s, before the track's second time")
    mine = shape_track(t, centreline, scene, times)
    d_ref, c_ref = track["distance"][keep], track["chord"][keep]
    curl = scene.rod.length - c_ref[-1]
    half = 0.5 * (c_ref[0] + c_ref[-1])

    def half_time(chord):  # linear between the two records around the crossing
        side = (chord - half) * np.sign(c_ref[0] - c_ref[-1])
        k = np.flatnonzero(side <= 0)
        if len(k) == 0 or k[0] == 0 or c_ref[0] == c_ref[-1]:
            return math.nan
        i = k[0]
        return float(times[i - 1] + (times[i] - times[i - 1]) * side[i - 1]
                     / (side[i - 1] - side[i]))

    h_ref = track["heading"][keep] if "heading" in track else None
    series = {"time": times.tolist(), "distance": mine["distance"].tolist(),
              "chord": mine["chord"].tolist(), "heading": mine["heading"].tolist(),
              "reference_distance": d_ref.tolist(), "reference_chord": c_ref.tolist()}
    if h_ref is not None:
        series["reference_heading"] = h_ref.tolist()
    return {"until": float(times[-1]),
            "distance": float(np.max(np.abs(mine["distance"] - d_ref)) / d_ref[-1]),
            "curl": float(np.max(np.abs(mine["chord"] - c_ref)) / curl) if curl > 0 else math.nan,
            "speed": end_speed(times, mine["distance"], window),
            "reference_speed": end_speed(times, d_ref, window),
            "half_time": half_time(mine["chord"]), "reference_half_time": half_time(c_ref),
            "heading": float(mine["heading"][-1]),
            "reference_heading": float(h_ref[-1]) if h_ref is not None else math.nan,
            "series": series}


def compare(scene: Scene, mesh: str | None = None, progress: bool = False,
            out: Path | None = None) -> dict:
    """Run `scene` with the rod model and fem3d; returns the comparison table (SI)."""
    from fem3d.simulate import simulate as simulate_fem
    from rodmodel.simulation import simulate as simulate_rod

    rod = simulate_rod(scene, progress=progress)
    fem = simulate_fem(scene, mesh=mesh, progress=progress,
                       out=None if out is None else Path(out) / "fem3d")
    rows = {k: {"rod": rod.measures.get(k, math.nan), "fem3d": fem.measures.get(k, math.nan)}
            for k in COMPARED}
    # the power budgets over the last steady window: why each model rolls this fast
    pr, pf = rod.mean_power(), fem.mean_power()
    for k in POWER:
        rows[f"power_{k}"] = {"rod": pr.get(k, math.nan), "fem3d": pf.get(k, math.nan)}
    for r in rows.values():
        r["relative_difference"] = relative_difference(r["rod"], r["fem3d"])
    table = {"scene": scene.name, "rod_run_time_s": rod.run_time,
             "fem3d_run_time_s": fem.run_time, "rows": rows}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "compare.json").write_text(json.dumps(jsonable(table), indent=2))
        plot_paths(rod, fem, scene, out / "compare.png")
    return table


def plot_paths(rod, fem, scene: Scene, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for res, label in ((rod, "rod model"), (fem, "fem3d")):
        g = ground_coordinates(mass_centre(res.x), scene) * 1e3
        ax[0].plot(g[:, 1], g[:, 0], label=label)
        ax[1].plot(res.t, np.linalg.norm(g - g[0], axis=1), label=label)
    ax[0].set_xlabel("across / uphill y (mm)")
    ax[0].set_ylabel("along x (mm)")
    ax[0].set_title("centre-of-mass paths")
    ax[1].set_xlabel("time (s)")
    ax[1].set_ylabel("CM distance on the ground (mm)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(scene.name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _stored_3d(scene: Scene, state):
    """The 3D model on a stored state's own mesh and that state (`fem3d.simulate.
    stored_state`): (model, DynState, exact)."""
    from fem3d.simulate import build_model, checkpoint_mesh, stored_state

    model, _ = build_model(scene, checkpoint_mesh(state))  # its own mesh: no interpolation
    st, exact = stored_state(state, scene, model)
    return model, st, exact


def steady_shapes(scene: Scene, state, n_elements: int = 64, points: int = 11) -> dict:
    """The shape of a stored 3D state (a run directory or a state file of
    ``fem3d.simulate.export_state``, e.g. ``validation/states/light-angle-medium.npz``)
    beside the rod model's steady rolling of the same scene (``rodmodel.steady``, at
    ``n_elements``): along the arc length, each section's centre height above the
    ground and the local curvature, plus chord, spin and CM speed. Where two steady
    velocities differ, this says whether the rods lie differently on the ground."""
    from rodmodel.measures import local_curvature
    from rodmodel.scene import ground_frame, with_updates
    from rodmodel.steady import solve_steady

    model, st, _ = _stored_3d(scene, state)
    c3 = model.centreline(st.u)
    v_cm = model.node_mass @ st.v.reshape(-1, 3) / model.node_mass.sum()
    # the shape only: the stability eigenvalues (a second compile) are not needed
    sol = solve_steady(with_updates(scene, {"rod_model.n_elements": n_elements}),
                       check_stability=False)
    cr = sol.state[:, :3]
    n = np.array(ground_frame(scene.ground)[2])
    out = {"3D": {}, "rod": {}}
    for name, c, spin in (("3D", c3, model.spin(st.u, st.v)), ("rod", cr, sol.spin_rate)):
        s = np.linspace(0.0, 1.0, len(c))
        k = local_curvature(c)
        q = np.linspace(0.0, 1.0, points)
        out[name] = {
            "s": q.tolist(),
            "height": np.interp(q, s, c @ n).tolist(),
            "curvature": np.interp(q, s[1:-1], k).tolist(),
            "chord": float(np.linalg.norm(c[-1] - c[0])),
            "spin_rate": float(spin),
        }
    out["rod"]["cm_speed"] = sol.measures["steady_velocity"]
    # the state's instantaneous CM speed (the run's steady velocity is a window's slope)
    out["3D"]["cm_speed"] = float(np.linalg.norm(v_cm - (v_cm @ n) * n))
    out["3D"]["state_time"] = float(st.t)
    return out


def dissipation_profile(scene: Scene, state, n_elements: int = 60, bins: int = 10) -> dict:
    """Where along the rod each model dissipates: the Kelvin-Voigt power (W) in each
    of ``bins`` equal lengths, for a stored 3D state (as in `steady_shapes`; by each
    element's reference axial position) and for the rod model's steady rolling of the
    same scene at ``n_elements`` (by element centre, each interior node's bending
    shared by its two elements), with each model's total and spin; the 3D power also
    split into the part a rod can have (axial stretch and shear rates) and the
    section's in-plane rest (`fem3d.kernels.element_viscous_split`). Where the totals
    differ, this says where."""
    import jax.numpy as jnp

    from rodmodel import rod
    from rodmodel import rotations as rot
    from rodmodel.scene import with_updates
    from rodmodel.steady import solve_steady, steady_time

    edges = np.linspace(0.0, 1.0, bins + 1)

    def binned(s, power):
        k = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, bins - 1)
        return np.bincount(k, weights=power, minlength=bins)

    model, st, _ = _stored_3d(scene, state)
    X = model.mesh.p.T
    s3 = (X[model.mesh.t].mean(axis=0)[:, 0] - X[:, 0].min()) / scene.rod.length
    split = model.viscous_power_split(st)
    p3 = binned(s3, split["total"])

    sc = with_updates(scene, {"rod_model.n_elements": n_elements})
    sol = solve_steady(sc, check_stability=False)
    p = rod.make_params(sc)
    N = p.n
    qn, _, (dsig, dkap) = rod.strain_rates(jnp.asarray(sol.state), p)
    stiff = rod.section_law(steady_time(sc), rot.to_matrix(qn), p)[2]
    stretch, bend = (np.asarray(a) for a in rod.viscous_power(dsig, dkap, stiff, p))
    # each interior node's bending power half to either of its elements
    per_element = stretch + np.concatenate([[0.0], bend / 2]) + np.concatenate([bend / 2, [0.0]])
    pr = binned((np.arange(N) + 0.5) / N, per_element)
    return {"edges": edges.tolist(),
            "3D": {"power": p3.tolist(), "total": float(p3.sum()),
                   "spin_rate": float(model.spin(st.u, st.v)),
                   # the part of it a rod can have (axial stretch and shear rates)
                   "rod_like": binned(s3, split["axial"] + split["axial_shear"]).tolist(),
                   "section": binned(s3, split["section"]).tolist()},
            "rod": {"power": pr.tolist(), "total": float(pr.sum()),
                    "spin_rate": float(sol.spin_rate)}}


def rod_state_of_3d(scene: Scene, model, state):
    """The rod model put into a 3D state's kinematics: ``(scene, params, y)`` with y
    the SI state (N+1, W) of a rod with one element per layer of the mesh (N =
    layers - 1, its nodes on the layers' planes): each node at its layer's mass
    centre with the layer's mean velocity, each element's frame the rotation that
    carries its two layers' nodes best from the reference onto their current places
    (the chordal mean of the layers' least-squares rotations, applied to the rod's
    straight start frame) and its spin the layers' mean angular velocity (their
    angular momentum about their centres over their inertia). Scenes with a response
    time are refused: the rod's lagged eigenstrain is not read off the 3D field."""
    import jax.numpy as jnp

    from rodmodel import rod
    from rodmodel import rotations as rot
    from rodmodel.scene import with_updates

    if scene.rod.response_time > 0:
        raise ValueError("rod_state_of_3d: rod.response_time > 0 (the lagged eigenstrain "
                         "is not carried over); use a scene without a response time")
    nl, ns = model.n_layers, model.n_section_nodes
    m = model.node_mass.reshape(nl, ns)
    X0 = model.mesh.p.T.reshape(nl, ns, 3)
    x = model.positions(state.u).reshape(nl, ns, 3)
    v = np.asarray(state.v).reshape(nl, ns, 3)
    c = model.centreline(state.u)  # the layers' mass centres
    vc = np.einsum("ln,lni->li", m, v) / m.sum(axis=1)[:, None]
    r = x - c[:, None]
    r0 = X0 - model.centreline(np.zeros_like(state.u))[:, None]

    layer_R = np.array([nearest_rotation(np.einsum("n,ni,nj->ij", m[k], r[k], r0[k]))
                        for k in range(nl)])
    inertia = (np.einsum("ln,lnk,lnk->l", m, r, r)[:, None, None] * np.eye(3)
               - np.einsum("ln,lni,lnj->lij", m, r, r))
    momentum = np.einsum("ln,lni->li", m, np.cross(r, v - vc[:, None]))
    omega = np.linalg.solve(inertia, momentum[..., None])[..., 0]

    N = int(nl - 1)
    sc = with_updates(scene, {"rod_model.n_elements": N})
    p = rod.make_params(sc)
    y = np.array(rod.to_si(rod.initial_state(sc, p), p))
    start = np.asarray(rot.to_matrix(jnp.asarray(y[:1, rod.Q])))[0]
    frames = np.array([nearest_rotation(layer_R[i] + layer_R[i + 1]) @ start for i in range(N)])
    y[:, rod.X], y[:, rod.V] = c, vc
    y[:N, rod.Q] = np.array([np.asarray(rot.from_matrix(jnp.asarray(f))) for f in frames])
    y[:N, rod.W] = np.einsum("nji,nj->ni", frames, 0.5 * (omega[:-1] + omega[1:]))
    return sc, p, y


def _rod_in_3d(scene: Scene, state) -> dict:
    """A stored 3D state and the rod model put into its kinematics (`rod_state_of_3d`),
    with what both comparisons of one state read: the rod's section resultants, its
    curvature, spins and node frames, the 3D section moments, and a map of 3D lab
    moments to the rod's node frames (bending part)."""
    import jax.numpy as jnp

    from rodmodel import rod
    from rodmodel import rotations as rot

    model, st, exact = _stored_3d(scene, state)
    sc, p, y = rod_state_of_3d(scene, model, st)
    N = p.n
    ys = rod.to_scaled(jnp.asarray(y), p)
    res = {k: np.asarray(a) for k, a in rod.section_resultants(st.t, ys, p).items()}
    _, (_, kap), _ = rod.strain_rates(jnp.asarray(y), p)
    frames = np.asarray(rot.to_matrix(rot.normalize(jnp.asarray(y[:N, rod.Q]))))
    node_frames = np.array([nearest_rotation(a) for a in frames[:-1] + frames[1:]])
    sm = model.section_moments(st)
    s_node = np.arange(1, N) / N

    def at_nodes(a):  # 3D lab moments -> the rod's node frames, bending part
        lab = np.stack([np.interp(s_node, sm["s"], a[:, k]) for k in range(3)], axis=-1)
        return np.einsum("nji,nj->ni", node_frames, lab)[:, :2]

    return dict(model=model, st=st, exact=exact, sc=sc, p=p, y=y, ys=ys, res=res,
                kappa=np.asarray(kap), frames=frames, node_frames=node_frames, s_node=s_node,
                spin=np.asarray(y[:N, rod.W][:, 2]), at_nodes=at_nodes, sm=sm)


def same_state(scene: Scene, state) -> dict:
    """Both models in one state: the stored 3D state and the rod model put into its
    kinematics (`rod_state_of_3d`, rod model settings from ``scene``). Returns, at the
    rod's interior nodes, the bending moments (the two components across the rod, in
    the rod's node frames, N m) that each model's stresses carry there: the 3D
    elastic, viscous and uniaxial-viscous section couples
    (`fem3d.dynamics.DynamicModel.section_moments`, interpolated from its Gauss
    stations) and the rod's elastic and viscous ones (`rodmodel.rod.section_resultants`);
    their rms over the rod; and both power budgets (W). Where two steady states
    differ, this says whether the section law does at the same kinematics."""
    import jax.numpy as jnp

    from rodmodel import rod

    b = _rod_in_3d(scene, state)
    model, st, sc, p, y, res, at_nodes = (b[k] for k in ("model", "st", "sc", "p", "y", "res",
                                                         "at_nodes"))
    sm = b["sm"]
    moments = {"3D elastic": at_nodes(sm["elastic"]), "3D viscous": at_nodes(sm["viscous"]),
               "3D viscous uniaxial": at_nodes(sm["viscous_uniaxial"]),
               "rod elastic": res["m_elastic"][:, :2], "rod viscous": res["m_viscous"][:, :2]}
    moments["3D total"] = moments["3D elastic"] + moments["3D viscous"]
    moments["rod total"] = moments["rod elastic"] + moments["rod viscous"]
    # the continuum section's split of the same total (validation.section): the rod's
    # eigen-curvature and spin at its interior nodes
    r = sc.rod
    kstar = np.asarray(rod.section_law(st.t, jnp.asarray(b["frames"]), p)[1])[:, :2]
    spin = b["spin"]
    extra = viscous_split_couple(0.5 * (kstar[:-1] + kstar[1:]), 0.5 * (spin[:-1] + spin[1:]),
                                 sc.damping.time, r.youngs_modulus, r.poisson_ratio,
                                 r.stimulus_poisson_ratio, math.pi * r.radius**4 / 4)
    moments["rod + section viscous"] = moments["rod viscous"] + extra
    moments["rod + section elastic"] = moments["rod elastic"] - extra
    rms = {k: float(np.sqrt(np.mean(np.sum(a**2, axis=1)))) for k, a in moments.items()}
    return {"exact": b["exact"], "t": float(st.t), "n_elements": p.n,
            "section_law_fit": section_law_fit(moments, float(np.mean(spin))),
            "s": b["s_node"].tolist(),
            "spin_rate": {"3D": float(model.spin(st.u, st.v)), "rod": float(np.mean(spin))},
            "moments": {k: a.tolist() for k, a in moments.items()}, "rms": rms,
            "power": {"3D": model.power_budget(st),
                      "rod": {k: float(a) for k, a in rod.budget(st.t, b["ys"], p).items()
                              if k in rod.POWER_KEYS}}}


def section_law_fit(moments: dict, spin: float) -> dict:
    """The rod-model section factors that the 3D state's own sections imply, each a
    least-squares fit over the rod's interior nodes (``moments``: `same_state`'s, (N-1,
    2) each): f, the 3D viscous couple over its uniaxial part (what
    ``rod_model.bending_viscosity`` stands for); and the 3D elastic couple as the rod
    law's scaled by g and turned by phi about the axis (complex least squares, m_3D ~
    g e^{i phi} m_rod), with the lag tau_e = tan(phi) / omega at the rod's mean spin
    omega (rad/s) that turns it so (``rod_model.elastic_lag``; negative: the 3D couple
    leads). g and tau_e are relative to the scene's rod law, its own bending_elasticity
    and elastic_lag included."""
    e3, er = (np.asarray(moments[k]) for k in ("3D elastic", "rod elastic"))
    f, z = couple_factors(moments["3D viscous"], moments["3D viscous uniaxial"], e3, er)
    phi = float(np.angle(z))
    turn_along = np.angle((e3[:, 0] + 1j * e3[:, 1]) / (er[:, 0] + 1j * er[:, 1]))
    return {"bending_viscosity": f, "bending_elasticity": abs(z), "turn_rad": phi,
            "elastic_lag": lag_time(phi, spin),
            "turn_along_rad": turn_along.tolist()}


def parse_section_mesh(spec: str) -> tuple[int, int]:
    """"AROUNDxRINGS" -> (n_around, n_radial) of a section mesh, checked as
    fem3d.mesh.MeshResolution checks them (ValueError naming the fix)."""
    from fem3d.mesh import MeshResolution

    try:
        na, nr = (int(v) for v in str(spec).lower().split("x"))
    except ValueError:
        raise ValueError(f"section mesh {spec!r}: expected AROUNDxRINGS, e.g. 24x3 (the "
                         "medium mesh's section) or 48x6") from None
    MeshResolution(na, nr, 1).validate()
    return na, nr


def section_alone(scene: Scene, state, resolutions=("24x3", "48x6"), s: float = 0.5,
                  steps_per_turn: int = 96, turns: float = 1.25) -> dict:
    """The section of a stored 3D state nearest s (fraction of the length), solved alone
    (`fem3d.section.Slice`: a one-layer slice of the 3D model's law in generalized
    plane strain, turning at the state's spin through its light, at its curvature)
    on each section mesh of ``resolutions`` ("AROUNDxRINGS"; thickness 3x the edge
    around), beside the 3D state's own couples there and the rod model's (the
    scene's section law) put into the same kinematics. Couples (m_1, m_2) (N m) in
    the rod's node frame; each slice's the mean of its last quarter turn (the O-grid's
    fourfold ripple). Steady rolling is assumed: the curvature and the light steady
    in the lab while the material turns."""
    meshes = {spec: parse_section_mesh(spec) for spec in resolutions}
    b = _rod_in_3d(scene, state)
    st, sc, res, s_node = (b[k] for k in ("st", "sc", "res", "s_node"))
    load, i = rod_section_load(sc, b["p"], b["y"], float(st.t), s)
    at_node = {k: b["at_nodes"](b["sm"][k])[i] for k in ("elastic", "viscous", "viscous_uniaxial")}
    slices = {spec: {key: a.tolist() for key, a in
                     roll_slice(section_slice(sc, spec), load, steps_per_turn, turns).items()}
              for spec in meshes}
    return {"t": float(st.t), "s": float(s_node[i]), "load": load.__dict__,
            "3D": {k: a.tolist() for k, a in at_node.items()},
            "rod": {"elastic": res["m_elastic"][i, :2].tolist(),
                    "viscous": res["m_viscous"][i, :2].tolist(),
                    "section_law": sc.rod_model.section_law},
            "slices": slices}


def print_section_alone(d: dict) -> None:
    ld = d["load"]
    print(f"the section at s/L = {d['s']:.3f} of the 3D state at t = {d['t']:.4g} s, solved "
          f"alone (fem3d.section): curvature {np.hypot(*ld['kappa']):.1f} 1/m, spin "
          f"{ld['omega']:.3f} rad/s, eps* {ld['amplitude']:.3g}")
    print(f"{'couple |m| (uN m)':26s}{'elastic':>10s}{'viscous':>10s}{'uniaxial':>10s}"
          f"{'total':>10s}{'visc/uni':>10s}")

    def row(name, m):
        e, v = np.asarray(m["elastic"]), np.asarray(m["viscous"])
        u = np.asarray(m["viscous_uniaxial"]) if "viscous_uniaxial" in m else None
        cells = [np.hypot(*e), np.hypot(*v), np.hypot(*u) if u is not None else float("nan"),
                 np.hypot(*(e + v))]
        ratio = cells[1] / cells[2] if u is not None else float("nan")
        print(f"{name:26s}" + "".join(f"{1e6 * c:10.3f}" for c in cells) + f"{ratio:10.4f}")

    row("3D state", d["3D"])
    for spec, m in d["slices"].items():
        row(f"slice {spec}", m)
    row(f"rod model ({d['rod']['section_law']} law)", d["rod"])


def print_same_state(d: dict) -> None:
    print(f"3D state at t = {d['t']:.4g} s ({'its own' if d['exact'] else 're-solved'} "
          f"incompatible modes), rod model at its kinematics ({d['n_elements']} elements); "
          f"spin 3D {d['spin_rate']['3D']:.4f}, rod {d['spin_rate']['rod']:.4f} rad/s")
    keys = ("3D elastic", "rod elastic", "rod + section elastic", "3D viscous",
            "3D viscous uniaxial", "rod viscous", "rod + section viscous")
    print("bending moment |m| (uN m) along the rod:")
    print(f"{'s/L':>6s}" + "".join(f"{k:>21s}" for k in keys))
    s = d["s"]
    for i in range(0, len(s), max(1, len(s) // 12)):
        print(f"{s[i]:6.3f}" + "".join(f"{1e6 * np.hypot(*d['moments'][k][i]):21.3f}" for k in keys))
    r = d["rms"]
    print("rms over the rod (uN m): " + ", ".join(f"{k} {1e6 * v:.3f}" for k, v in r.items()))
    print(f"3D viscous / its uniaxial part {r['3D viscous'] / r['3D viscous uniaxial']:.4f}; "
          f"3D uniaxial viscous / rod viscous {r['3D viscous uniaxial'] / r['rod viscous']:.4f}; "
          f"3D total / rod total {r['3D total'] / r['rod total']:.4f}")
    print(f"the continuum section's split (validation.section, linear theory): viscous / "
          f"the law's {r['rod + section viscous'] / r['rod viscous']:.4f}, elastic / the "
          f"law's {r['rod + section elastic'] / r['rod elastic']:.4f}")
    for name in ("3D", "rod"):
        pw = d["power"][name]
        print(f"power, {name:3s} (uW): " + ", ".join(f"{k} {1e6 * v:.1f}" for k, v in pw.items()))
    fit = d["section_law_fit"]
    turns = np.degrees(fit["turn_along_rad"])
    print(f"the 3D sections as the rod's law (least squares over the rod): bending_viscosity "
          f"{fit['bending_viscosity']:.4f}, bending_elasticity {fit['bending_elasticity']:.4f}, "
          f"elastic couple turned {math.degrees(fit['turn_rad']):+.2f} deg (elastic_lag "
          f"{1e3 * fit['elastic_lag']:.3g} ms; along the rod {turns.min():+.2f} to "
          f"{turns.max():+.2f} deg)")


def print_dissipation(prof: dict) -> None:
    a, b, e = prof["3D"], prof["rod"], prof["edges"]
    print(f"{'s/L':>11s} {'3D (uW)':>9s} {'rod-like':>9s} {'section':>9s} {'rod (uW)':>9s} "
          f"{'3D / rod':>9s}")
    for i in range(len(e) - 1):
        pa, pb = a["power"][i] * 1e6, b["power"][i] * 1e6
        print(f"{e[i]:5.2f}-{e[i + 1]:4.2f} {pa:9.2f} {a['rod_like'][i] * 1e6:9.2f} "
              f"{a['section'][i] * 1e6:9.2f} {pb:9.2f} {pa / pb:9.3f}")
    print(f"total: 3D {a['total'] * 1e6:.1f} uW at {a['spin_rate']:.4f} rad/s, rod "
          f"{b['total'] * 1e6:.1f} uW at {b['spin_rate']:.4f} rad/s")


def print_shapes(shapes: dict) -> None:
    a, b = shapes["3D"], shapes["rod"]
    print(f"{'s/L':>6s} {'height 3D':>10s} {'rod (mm)':>9s} {'curv. 3D':>9s} {'rod (1/mm)':>11s}")
    for i, s in enumerate(a["s"]):
        print(f"{s:6.2f} {a['height'][i] * 1e3:10.4f} {b['height'][i] * 1e3:9.4f} "
              f"{a['curvature'][i] / 1e3:9.4f} {b['curvature'][i] / 1e3:11.4f}")
    print(f"chord: 3D {a['chord'] * 1e3:.4f} mm, rod {b['chord'] * 1e3:.4f} mm; spin: 3D "
          f"{a['spin_rate']:.4f}, rod {b['spin_rate']:.4f} rad/s; CM speed: 3D "
          f"{a['cm_speed'] * 1e3:.4f}, rod {b['cm_speed'] * 1e3:.4f} mm/s")


def print_table(table: dict) -> None:
    units = {"mean_velocity": ("mm/s", 1e3), "steady_velocity": ("mm/s", 1e3),
             "spin_rate": ("rad/s", 1.0), "heading_change": ("deg", 180 / math.pi),
             "radius_of_curvature": ("mm", 1e3), "rolling_per_turn": ("mm/rad", 1e3),
             "feet_distance": ("mm", 1e3), "feet_turn": ("deg", 180 / math.pi),
             **{f"power_{k}": ("uW", 1e6) for k in POWER}}
    print(f"{'':26s}{'rod model':>12s}{'fem3d':>12s}{'difference':>12s}")
    for k, r in table["rows"].items():
        u, f = units[k]
        d = r["relative_difference"]
        print(f"{k + ' (' + u + ')':26s}{r['rod'] * f:12.4g}{r['fem3d'] * f:12.4g}"
              f"{'' if math.isnan(d) else f'{100 * d:+.1f} %':>12s}")
    print(f"run time: rod {table['rod_run_time_s']:.1f} s, fem3d {table['fem3d_run_time_s']:.1f} s")


if __name__ == "__main__":
    import argparse

    from rodmodel.cli import parse_sets
    from rodmodel.scene import load_scene, with_updates

    ap = argparse.ArgumentParser(
        prog="python -m validation.compare",
        description="the shape of a stored 3D state beside the rod model's steady rolling")
    ap.add_argument("state", help="3D run directory or state file (validation/states/*.npz)")
    ap.add_argument("--scene", default=None,
                    help="the scene the 3D state was run with (default: the run directory's "
                         "scene.toml, else light-angle, the stored states' scene)")
    ap.add_argument("--elements", type=int, default=64)
    ap.add_argument("--dissipation", action="store_true",
                    help="also the Kelvin-Voigt power along the rod in both models")
    ap.add_argument("--same-state", action="store_true",
                    help="also the rod model put into the 3D state's kinematics: both "
                         "models' section bending moments and power budgets there")
    ap.add_argument("--section", nargs="+", default=None, metavar="AROUNDxRINGS",
                    help="also the middle section solved alone (fem3d.section) on these "
                         "section meshes, e.g. --section 24x3 48x6 96x12")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene updates, e.g. rod_model.section_law=finite; the 3D state "
                         "was run with its own physics, which the scene must repeat: "
                         "change only the rod model's settings")
    args = ap.parse_args()
    for spec in args.section or ():
        try:
            parse_section_mesh(spec)
        except ValueError as e:
            ap.error(f"--section: {e}")
    own = Path(args.state) / "scene.toml"
    name = args.scene or (str(own) if own.is_file() else "light-angle")
    scene = with_updates(load_scene(name), parse_sets(args.set))
    print_shapes(steady_shapes(scene, args.state, args.elements))
    if args.dissipation:
        print_dissipation(dissipation_profile(scene, args.state, args.elements))
    if args.same_state:
        print_same_state(same_state(scene, args.state))
    if args.section:
        print_section_alone(section_alone(scene, args.state, args.section))
