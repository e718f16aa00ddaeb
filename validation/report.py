"""Validation report: the rod model on the parameter sets of the paper's Figs. 9-13,
its own discretisation error, and the 3D reference where it was run.

    stimroll validate [--figures fig11 fig12 ...] [--fem-mesh coarse] [--quick] [--out DIR]

For each figure's points the rod model runs twice, batched (jax.vmap): at the scene's
settings and refined (twice the elements, rtol / 10, half the friction regularisation);
their difference is the rod model's numerical error. With ``--fem-mesh`` every point
also runs in fem3d and the report gives the rod model's difference from it against the
5% target (Figs. 11-13). Without it the 3D column holds the points measured by hand
and stored in ``validation/reference_3d.toml`` (:mod:`validation.reference`: a 3D point
of the 13 mm rod costs hours on 2 cores, see the README's performance section), each
with its mesh and whether it settled and is mesh-converged, and says "not run" where
none was; nothing is assumed. Where a point has a 3D value, the report also gives
the rod model with the finite section law and the 3D section's viscous and elastic
bending couples (:func:`validation.section.slice_viscosity`, ``--section-mesh``). Under
each figure every point outside the target gets what the rod model misses there and
what it would take, as measured (:func:`validation.reference.gap_for`), or "not
analysed yet". Writes ``report.md``, ``report.json`` and one PNG per figure.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from rodmodel.measures import rolling_per_turn
from rodmodel.output import jsonable
from rodmodel.scene import builtin_scene, with_updates

from .reference import gap_for, load_gaps

TARGET = 0.05  # rod model against the converged 3D velocity, Figs. 11-13


@dataclass(frozen=True)
class Case:
    figure: str
    scene: str
    vary: str  # a --vary spec (validation.maps.parse_vary)
    quick_vary: str
    paper: str  # what the paper reports for it
    targeted: bool  # held to TARGET against 3D


CASES = (
    Case("fig11", "light-angle", "light.angle=30,45,60,75,90", "light.angle=45,60",
         "FE 1.35 mm/s near 60 deg (fastest), no rolling at 90 deg", True),
    Case("fig12", "light-angle", "rod.diameter=0.58,0.76,1.32", "rod.diameter=0.58,0.76",
         "slower as the rod thickens", True),
    Case("fig13", "light-angle", "rod.length=8,13,19", "rod.length=8,13",
         "weakly faster as the rod lengthens", True),
    Case("fig09", "thermal-curvature", "heat.amplitude=-0.03,-0.05,-0.08",
         "heat.amplitude=-0.03,-0.05", "velocity falls as the radius of curvature grows",
         False),
    Case("fig10", "nylon", "heat.amplitude=-0.005,-0.01,-0.018", "heat.amplitude=-0.005,-0.01",
         "velocity rises with curvature", False),
)

QUICK = {"rod_model.n_elements": 8, "run.duration": "0.2 s", "run.stop_when_steady": False,
         "run.output_interval": "0.02 s"}


def refined(scene):
    m = scene.rod_model
    return with_updates(scene, {"rod_model.n_elements": 2 * m.n_elements,
                                "rod_model.rtol": m.rtol / 10,
                                "rod_model.slip_speed": m.slip_speed / 2})


def run_case(case: Case, quick: bool = False, fem_mesh: str | None = None,
             progress: bool = False, section_mesh: str | None = "24x3",
             solved: dict | None = None) -> dict:
    """The rows of one figure: parameter value, rod velocity (scene settings and
    refined), their relative difference, and the 3D velocity if ``fem_mesh``.
    Where a row has a 3D velocity and ``section_mesh`` is given (not with ``quick``),
    also the rod model with the finite law and the 3D section's viscous and elastic
    couples (validation.section.slice_viscosity with ``elastic`` and ``lag`` at the
    HALF_ROD_STATIONS, on a slice of that mesh, ~7 minutes per point): its factors f,
    g, tau_e and velocity. ``solved``: such results by scene, shared between cases."""
    from validation.maps import map_scenes, parse_vary, run_map

    from .compare import relative_difference

    tracks: dict[int, dict] = {}  # row -> the rod model along the stored 3D track
    scene = builtin_scene(case.scene)
    if quick:
        scene = with_updates(scene, QUICK)
    axis = parse_vary(scene, case.quick_vary if quick else case.vary)
    base = run_map(scene, [axis], progress=progress)
    fine = run_map(refined(scene), [axis], progress=progress)
    scenes = map_scenes(scene, [axis])
    refs = [None] * len(scenes)  # the stored 3D points (none when fem3d runs here)
    # what the rod model misses for each point's physics, where that was measured
    known_gaps = load_gaps()
    gaps = [gap_for(s, known_gaps) for s in scenes]
    if fem_mesh:
        from fem3d.simulate import simulate as simulate_fem

        fem = []
        for s in scenes:
            r = simulate_fem(with_updates(s, {"fem3d.mesh": fem_mesh}), progress=progress)
            fem.append((r.measures.get("steady_velocity", math.nan),
                        f"{fem_mesh}, run here ({r.status})", False,
                        r.measures.get("spin_rate", math.nan),
                        r.measures.get("rolling_per_turn", math.nan)))
    else:
        from .reference import load_points, reference_for

        points = load_points()
        refs = [reference_for(s, points) for s in scenes]
        # the 3D rolling per turn on the run's own mesh, as its spin
        fem = [(ref.velocity, f"{ref.label()}, stored {ref.date}", ref.unstable,
                ref.spin_rate, rolling_per_turn(ref.steady_velocity, ref.spin_rate))
               if ref else (math.nan, "", False, math.nan, math.nan) for ref in refs]
        # a 3D point stored with its track (one that kept changing shape, or took long
        # to settle): the rod model runs the same time from the same start and is
        # compared along it
        for i, ref in enumerate(refs):
            if ref and ref.track is not None:
                tracks[i] = rod_along_track(scenes[i], ref.track, quick, progress)
    solved = {} if solved is None else solved
    rows = []
    for i, value in enumerate(axis.values):
        v, vf = float(base["steady_velocity"][i]), float(fine["steady_velocity"][i])
        v3, source, unstable, spin3, per_turn3 = fem[i]
        spin, per_turn = float(base["spin_rate"][i]), float(base["rolling_per_turn"][i])
        f_sv = g_sv = tau_sv = v_sv = math.nan
        if section_mesh and not quick and math.isfinite(v3):
            from rodmodel.scene import scene_to_toml

            from .section import HALF_ROD_STATIONS, slice_viscosity

            key = (scene_to_toml(scenes[i]), section_mesh)
            if key not in solved:
                if progress:
                    print(f"{case.figure} {axis.key} = {value:g}: the 3D section's couples "
                          f"(slice {section_mesh}) ...", flush=True)
                try:
                    sv = slice_viscosity(scenes[i], section_mesh, elastic=True, lag=True,
                                         stations=HALF_ROD_STATIONS)
                    solved[key] = (sv["factor"], sv["elastic_factor"], sv["elastic_lag"],
                                   sv["iterations"][-1]["velocity"])
                except (ValueError, RuntimeError) as exc:  # the row says "—", the report goes on
                    print(f"warning: {case.figure} {axis.key} = {value:g}: {exc}", flush=True)
                    solved[key] = (math.nan, math.nan, math.nan, math.nan)
            f_sv, g_sv, tau_sv, v_sv = solved[key]
        rows.append({
            axis.key: value, "unit": axis.unit,
            "rod_steady_velocity": v, "rod_refined_steady_velocity": vf,
            "rod_numerical_error": relative_difference(v, vf),
            "rod_radius_of_curvature": float(base["radius_of_curvature"][i]),
            "rod_status": str(base["status"].values[i]),
            # the ground-frame angle of the rolling direction (90: along e_y)
            "rod_rolling_direction_deg": math.degrees(
                float(base["rolling_direction_angle"][i])),
            "fem3d_steady_velocity": v3,
            "fem3d_source": source,
            "fem3d_unstable": unstable,  # the 3D rod ran away: no velocity to compare
            "rod_vs_fem3d": relative_difference(v, v3),
            # the spins (rad/s), the 3D run's on its own mesh: where the speeds differ and
            # the spins agree, the difference is in the rolling per turn, v / omega
            "rod_spin_rate": spin, "fem3d_spin_rate": spin3,
            "rod_vs_fem3d_spin": relative_difference(abs(spin), abs(spin3)),  # < 0: slower
            # and how far each rolls per radian of it (m/rad), and the rod's feet
            # (measures.feet: v / omega ~ R cos of their turn)
            "rod_rolling_per_turn": per_turn, "fem3d_rolling_per_turn": per_turn3,
            "rod_vs_fem3d_rolling_per_turn": relative_difference(per_turn, per_turn3),
            "rod_feet_turn_deg": math.degrees(float(base["feet_turn"][i])),
            # the 3D rod kept changing shape: the rod model along its track instead
            "fem3d_drifting": bool(refs[i] and refs[i].drifting),
            **({f"track_{k}": x for k, x in tracks[i].items()} if i in tracks else {}),
            "section_viscosity": f_sv,
            "section_elasticity": g_sv,
            "section_elastic_lag_s": tau_sv,
            "rod_section_viscosity_steady_velocity": v_sv,
            "rod_section_viscosity_vs_fem3d": relative_difference(v_sv, v3),
            "rod_model_misses": gaps[i].misses if gaps[i] else "",
            "rod_model_would_take": gaps[i].would_take if gaps[i] else "",
            "rod_model_gap_see": gaps[i].see if gaps[i] else "",
        })
    return {"figure": case.figure, "scene": case.scene, "key": axis.key, "paper": case.paper,
            "targeted": case.targeted, "fem3d_mesh": fem_mesh, "section_mesh": section_mesh,
            "rows": rows,
            "rod_run_time_s": float(base.attrs["run_time_s"])}


def rod_run_for_track(scene, track: dict, quick: bool = False, progress: bool = False):
    """The rod model run from the scene's start to the end of a stored 3D track (its
    own duration at quick settings): the rod model's result."""
    from rodmodel.simulation import simulate

    end = scene.run.duration if quick else float(track["time"][-1])
    return simulate(with_updates(scene, {"run.duration": f"{end} s",
                                         "run.stop_when_steady": False}), progress=progress,
                    budget=False)


def rod_along_track(scene, track: dict, quick: bool = False, progress: bool = False) -> dict:
    """`rod_run_for_track` compared with the track (validation.compare.
    track_difference): until (s), distance and curl (relative), speed and reference_speed
    (m/s, over the last 0.5 s)."""
    from .compare import track_difference

    r = rod_run_for_track(scene, track, quick, progress)
    return track_difference(r.t, r.x, r.scene, track)


def _pct(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{100 * x:+.2f}%"


def _s(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.3g} s"


def _mm(x: float) -> str:
    return "not run" if not math.isfinite(x) else f"{1e3 * x:.4g}"


def markdown(cases: list[dict], quick: bool) -> str:
    lines = ["# stimroll validation report", ""]
    if quick:
        lines += ["**Quick settings (8 elements, 0.2 s runs): shapes only, not values.**", ""]
    lines += [f"Target: the rod model within {TARGET:.0%} of the converged 3D velocity on "
              "every case of Figs. 11-13. *Numerical error* is the rod model against itself "
              "refined (2x elements, rtol / 10, half the friction regularisation). "
              "*rod + 3D section*: where there is a 3D value, the rod model with the finite "
              "section law and the 3D section's viscous and elastic bending couples "
              "(`rod_model.bending_viscosity` = f, `rod_model.bending_elasticity` = g and "
              "the elastic couple's lag `rod_model.elastic_lag` = τ_e, fitted over six "
              "sections along half the rod put on a slice of the 3D section at the rod's "
              "own steady rolling, validation.section.slice_viscosity); the verdict is the "
              "default rod model's, then this one's. *Spin*: the rod model's steady spin "
              "about its axis against the 3D run's, on that run's mesh (not extrapolated): "
              "where the speeds differ and the spins agree, the difference is in how far "
              "the rod rolls per turn (v / ω), not in the section's couples. *Per turn*: "
              "v / ω of each (the 3D run's on its own mesh too). *Feet turn*: θ, how far "
              "the rod model's tangent where it stands on the ground is turned from square "
              "to the rolling direction (rodmodel.measures.feet): a curled rod rolls "
              "v / ω ≈ R cos θ per turn.", ""]
    for c in cases:
        key = c["key"]
        lines += [f"## {c['figure']} ({c['scene']}, varying {key})", "",
                  f"Paper: {c['paper']}.", ""]
        lines += [f"| {key} ({c['rows'][0]['unit']}) | rod v (mm/s) | refined (mm/s) | "
                  "numerical error | 3D v (mm/s) | rod vs 3D | spin rod / 3D (rad/s) | "
                  "per turn rod / 3D (µm/rad) | rod feet turn (deg) | "
                  "rod + 3D section v (mm/s) [f, g, τ_e ms] | "
                  "its vs 3D | verdict | 3D source |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        outside = []  # the targeted rows outside the target: what the rod model misses
        for r in c["rows"]:
            d = r["rod_vs_fem3d"]
            steady = r["rod_status"] in ("steady", "steady-state")
            along = "" if "track_until" not in r else (
                f"along the 3D track to {r['track_until']:.3g} s the rod model's distance is "
                f"within {_pct(r['track_distance']).lstrip('+')} and its curl within "
                f"{_pct(r['track_curl']).lstrip('+')}, its chord half-way at "
                f"{_s(r.get('track_half_time', math.nan))} against "
                f"{_s(r.get('track_reference_half_time', math.nan))}, speed over the last "
                f"0.5 s {_mm(r['track_speed'])} against {_mm(r['track_reference_speed'])} mm/s")
            if r.get("fem3d_drifting"):
                verdict = (f"3D drifts (no steady speed); {along}; the rod v column is the "
                           "state the rod model settles in")
            elif r.get("fem3d_unstable"):
                verdict = "3D unstable (runs away); " + (
                    "rod steady: the models disagree" if steady else "the rod too: agree")
            elif not math.isfinite(d):
                verdict = "3D not run" if c["targeted"] else "trend only"
            elif not c["targeted"]:
                verdict = "trend only"
            else:
                within = abs(d) <= TARGET
                verdict = "within target" if within else "OUTSIDE target"
                if not within:
                    outside.append(r)
                dsv = r.get("rod_section_viscosity_vs_fem3d", math.nan)
                if math.isfinite(dsv):
                    verdict += "; with the 3D section " + (
                        "within target" if abs(dsv) <= TARGET else "OUTSIDE target")
                if "not mesh-converged" in r["fem3d_source"]:
                    verdict += " (3D not mesh-converged)"
            if along and not r.get("fem3d_drifting"):
                verdict += f"; {along}"
            # a simulated point that is not steady reports its last window's velocity
            # (a solved steady state, "steady-state", is steady by construction)
            if not steady:
                verdict += f"; rod {r['rod_status']}, not steady"
            f_sv = r.get("section_viscosity", math.nan)
            sv = "—" if not math.isfinite(f_sv) else (
                f"{_mm(r['rod_section_viscosity_steady_velocity'])} [{f_sv:.3f}, "
                f"{r.get('section_elasticity', math.nan):.3f}, "
                f"{1e3 * r.get('section_elastic_lag_s', math.nan):.2f}]")
            spin3 = r.get("fem3d_spin_rate", math.nan)
            spins = "—" if not math.isfinite(spin3) else (
                f"{r['rod_spin_rate']:.4g} / {spin3:.4g} ({_pct(r['rod_vs_fem3d_spin'])})")
            turn3 = r.get("fem3d_rolling_per_turn", math.nan)
            per_turn = "—" if not math.isfinite(turn3) else (
                f"{1e6 * r['rod_rolling_per_turn']:.4g} / {1e6 * turn3:.4g} "
                f"({_pct(r['rod_vs_fem3d_rolling_per_turn'])})")
            feet = r.get("rod_feet_turn_deg", math.nan)
            feet = "—" if not math.isfinite(feet) else f"{feet:.1f}"
            lines.append(f"| {r[key]:.4g} | {_mm(r['rod_steady_velocity'])} | "
                         f"{_mm(r['rod_refined_steady_velocity'])} | "
                         f"{_pct(r['rod_numerical_error'])} | "
                         f"{'runs away' if r.get('fem3d_unstable') else 'drifts' if r.get('fem3d_drifting') else _mm(r['fem3d_steady_velocity'])}"
                         f" | {_pct(d)} | {spins} | {per_turn} | {feet} | {sv} | "
                         f"{_pct(r.get('rod_section_viscosity_vs_fem3d', math.nan))} | {verdict} | "
                         f"{r['fem3d_source'] or '—'} |")
        lines += [""]
        if outside and not quick:  # quick values are shapes only: nothing to explain
            lines += ["Where the rod model is outside the target, what it misses and what it "
                      "would take (as measured; `validation/reference_3d.toml`, `[[gap]]`):", ""]
            for r in outside:
                head = f"- **{key} = {r[key]:.4g} {r['unit']}** ({_pct(r['rod_vs_fem3d'])}):"
                if r.get("rod_model_misses"):
                    lines.append(f"{head} *Misses:* {r['rod_model_misses']} *What it would "
                                 f"take:* {r['rod_model_would_take']} (See "
                                 f"{r['rod_model_gap_see']}.)")
                else:
                    lines.append(f"{head} not analysed yet (no `[[gap]]` for this physics).")
            lines += [""]
        lines += [f"![{c['figure']}]({c['figure']}.png)", ""]
        if any("track_until" in r for r in c["rows"]):
            lines += ["Along the stored 3D tracks (distance rolled and end-to-end chord "
                      "against time, both models from the scene's start):", "",
                      f"![{c['figure']} tracks]({c['figure']}_tracks.png)", ""]
    if not any(c["fem3d_mesh"] for c in cases):
        lines += ["3D values: the runs stored in `validation/reference_3d.toml` (its `command`"
                  " and `note` per point say how each was measured); rerun them here with "
                  "`--fem-mesh coarse|medium|fine` (hours per point on 2 cores).", ""]
    return "\n".join(lines)


def plot_case(c: dict, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = c["key"]
    x = [r[key] for r in c["rows"]]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(x, [1e3 * r["rod_steady_velocity"] for r in c["rows"]], "o-", label="rod model")
    ax.plot(x, [1e3 * r["rod_refined_steady_velocity"] for r in c["rows"]], "x--",
            label="rod model, refined")
    v3 = [1e3 * r["fem3d_steady_velocity"] for r in c["rows"]]
    if any(math.isfinite(v) for v in v3):
        ax.plot(x, v3, "s", label=f"fem3d ({c['fem3d_mesh'] or 'stored runs, finest mesh'})")
    drift = [(xi, 1e3 * r["track_reference_speed"]) for xi, r in zip(x, c["rows"])
             if r.get("fem3d_drifting")]  # (a settled point with a track has its speed)
    if drift:
        ax.plot(*zip(*drift), "s", mfc="none", color="C2",
                label="fem3d drifting: its speed over its run's last 0.5 s")
        ax.plot([d[0] for d in drift], [1e3 * r["track_speed"] for r in c["rows"]
                                        if r.get("fem3d_drifting")], "o", mfc="none",
                color="C0", label="rod model over the same 0.5 s, from rest")
    vs = [1e3 * r.get("rod_section_viscosity_steady_velocity", math.nan) for r in c["rows"]]
    if any(math.isfinite(v) for v in vs):
        ax.plot(x, vs, "D", mfc="none", label="rod, finite law + 3D section couples")
    ax.set_xlabel(f"{key} ({c['rows'][0]['unit']})")
    ax.set_ylabel("steady velocity (mm/s)")
    ax.set_title(f"{c['figure']} (paper: {c['paper']})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / f"{c['figure']}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    tracked = [(xi, r["track_series"]) for xi, r in zip(x, c["rows"]) if "track_series" in r]
    if tracked:
        plot_tracks(c["figure"], key, c["rows"][0]["unit"], tracked, out)
    return path


def plot_tracks(figure: str, key: str, unit: str, tracked, out: Path) -> Path:
    """Distance rolled and end-to-end chord against time, rod model and the stored 3D
    track, for each row with one (value, series of track_difference)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for k, (xi, sr) in enumerate(tracked):
        t = sr["time"]
        for a, name in zip(ax, ("distance", "chord")):
            a.plot(t, [1e3 * v for v in sr[name]], "-", color=f"C{k}",
                   label=f"rod model, {key} = {xi:g} {unit}")
            a.plot(t, [1e3 * v for v in sr[f"reference_{name}"]], "s", ms=3, mfc="none",
                   color=f"C{k}", label=f"3D track, {key} = {xi:g} {unit}")
    ax[0].set_ylabel("distance rolled (mm)")
    ax[1].set_ylabel("end-to-end chord on the ground (mm)")
    for a in ax:
        a.set_xlabel("time (s)")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"{figure}: the rod model along the stored 3D tracks", fontsize=9)
    fig.tight_layout()
    path = out / f"{figure}_tracks.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def validate(figures: list[str] | None = None, quick: bool = False,
             fem_mesh: str | None = None, out: Path = Path("runs/validate"),
             progress: bool = False, section_mesh: str | None = "24x3") -> Path:
    """Run the cases (all, or those of ``figures``) and write the report; returns
    the path of report.md. ``section_mesh``: the slice of the 3D section for the
    rod + 3D section column (None: left out)."""
    from rodmodel.scene import SceneError

    known = {c.figure: c for c in CASES}
    chosen = figures or list(known)
    unknown = [f for f in chosen if f not in known]
    if unknown:
        raise SceneError(f"validate: unknown figure(s) {unknown}; choose from {list(known)}")
    if fem_mesh:  # every 3D point is checked before anything runs
        from fem3d.mesh import PRESETS
        from fem3d.simulate import check_supported
        from validation.maps import map_scenes, parse_vary

        if fem_mesh not in PRESETS:
            raise SceneError(f"validate --fem-mesh: unknown preset {fem_mesh!r}; use one of "
                             f"{sorted(PRESETS)}")
        for name in chosen:
            case = known[name]
            scene = builtin_scene(case.scene)
            for s in map_scenes(scene, [parse_vary(scene, case.quick_vary if quick
                                                   else case.vary)]):
                check_supported(s)
    if section_mesh:
        from validation.compare import parse_section_mesh

        try:
            parse_section_mesh(section_mesh)
        except ValueError as exc:
            raise SceneError(f"validate --section-mesh: {exc}") from None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases, solved = [], {}
    for name in chosen:
        c = run_case(known[name], quick=quick, fem_mesh=fem_mesh, progress=progress,
                     section_mesh=section_mesh, solved=solved)
        plot_case(c, out)
        cases.append(c)
        (out / "report.json").write_text(json.dumps(jsonable(cases), indent=2))  # as it goes
    path = out / "report.md"
    path.write_text(markdown(cases, quick))
    return path

