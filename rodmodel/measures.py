"""The figures everyone reads, computed the same way for both models (numpy only).

Inputs are a time series of centreline points (the rod's nodes, or the 3D mesh's
section centres). Velocities are measured in the ground plane:
- mean rolling velocity: CM displacement on the ground / duration (the paper's measure);
- steady velocity: slope of the ground-projected CM path over the last window, signed
  along the rolling direction (the direction of the total displacement);
- heading change: rotation of the ground-projected chord (end to end) about the normal;
- radius of curvature: circle through the ground-projected centreline (least squares),
  and the 3D radius from the mean bending curvature of the centreline;
- lift: the centreline's highest point above a lying rod's axis (a folded or arched rod);
- feet: where the ground carries a curled rod and how far its tangent there is turned
  from square to the rolling direction (what sets its rolling per turn, v/omega).
"""

from __future__ import annotations

import math

import numpy as np

from .scene import Scene, ground_frame


def ground_coordinates(points: np.ndarray, scene: Scene) -> np.ndarray:
    """(..., 3) lab points -> (..., 2) coordinates in the ground plane (along, across)."""
    ex, ey, _ = (np.array(v) for v in ground_frame(scene.ground))
    return np.stack([points @ ex, points @ ey], axis=-1)


def slope(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares slope dy/dt; t (n,), y (n, ...)."""
    tc = t - t.mean()
    return np.tensordot(tc, y - y.mean(axis=0), axes=(0, 0)) / max(float(tc @ tc), 1e-300)


def circle_radius(xy: np.ndarray) -> float:
    """Radius of the least-squares circle through planar points (n, 2); inf if straight."""
    x, y = xy[:, 0] - xy[:, 0].mean(), xy[:, 1] - xy[:, 1].mean()
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x**2 + y**2
    (a0, b0, c0), *_ = np.linalg.lstsq(A, b, rcond=None)
    r2 = c0 + (a0**2 + b0**2) / 4
    span = float(np.ptp(np.hypot(x, y))) + 1e-300
    r = math.sqrt(max(r2, 0.0))
    return math.inf if r > 1e4 * span else r


def _turning(pts: np.ndarray):
    e = np.diff(pts, axis=0)
    t = e / np.linalg.norm(e, axis=1, keepdims=True)
    ds = 0.5 * (np.linalg.norm(e[1:], axis=1) + np.linalg.norm(e[:-1], axis=1))
    return np.arccos(np.clip(np.sum(t[1:] * t[:-1], axis=1), -1.0, 1.0)), ds


def local_curvature(pts: np.ndarray) -> np.ndarray:
    """Discrete curvature (1/m) at the interior points of a 3D polyline (n, 3): the
    turning angle there over the mean length of its two segments; (n - 2,)."""
    ang, ds = _turning(pts)
    return ang / ds


def curvature_radius_3d(pts: np.ndarray) -> float:
    """1 / mean discrete curvature of a 3D polyline (n, 3); inf if straight."""
    ang, ds = _turning(pts)
    k = float(np.sum(ang) / np.sum(ds))
    return math.inf if k < 1e-12 else 1.0 / k


def lift(points: np.ndarray, scene: Scene) -> float:
    """How far the highest point of a centreline (M, 3) stands above the axis of a rod
    lying on the ground (m): ~0 while it rolls lying down; ends or middle raised (a rod
    folded into a standing U, an arch) show here."""
    _, _, n = (np.array(v) for v in ground_frame(scene.ground))
    return float(np.max(np.asarray(points) @ n) - scene.rod.radius)


def feet(centreline: np.ndarray, ground_load: np.ndarray, direction: np.ndarray,
         scene: Scene) -> dict:
    """Where the ground carries the rod, and how its feet are turned.

    centreline (M, 3): lab points from end to end; ground_load (M,): the ground's
    normal load at each (N, or any weights >= 0); direction (2,): the rolling
    direction in ground coordinates (`ground_coordinates`).

    A section rolls perpendicular to its own tangent, at its surface speed omega R
    (R the section radius, omega its spin about the axis). Where the rod stands with
    its tangent turned by theta from square to the rolling direction, that carries the
    mass centre at ~omega R cos theta, and a curled rod stands on two feet turned so:
    the rolling per turn is v / omega ~ R cos theta (the 0.58 x 13 mm rod at the
    shallow light: theta 65-75 deg, v / omega 0.27-0.45 R; README, "The rod model on
    the paper's Figs. 9-13").

    Returns (SI): feet_distance (m), the load-weighted mean arc length of the
    contact from the middle; feet_turn (rad, in [0, pi/2]), theta from the
    load-weighted mean of |cos theta| along the contact; feet_rolling_per_turn (m),
    R cos(feet_turn). NaN where nothing touches or the direction is undefined.
    """
    x = np.asarray(centreline, float)
    w = np.maximum(np.asarray(ground_load, float), 0.0)
    d = np.asarray(direction, float)
    nan = {"feet_distance": math.nan, "feet_turn": math.nan,
           "feet_rolling_per_turn": math.nan}
    if not (w.sum() > 0 and np.all(np.isfinite(d)) and np.linalg.norm(d) > 0):
        return nan
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s -= 0.5 * s[-1]
    t = np.gradient(ground_coordinates(x, scene), s, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    square = np.array([-d[1], d[0]]) / np.linalg.norm(d)  # the ground's axis of rolling
    # the nodal loads as the line load they lump (each over half of its two segments),
    # linear between the points, integrated on a finer grid with a point at the middle:
    # a uniform load on a straight rod stands at L/4 whatever the points (3 layers of a
    # coarse 3D mesh: 5L/18 as point loads)
    lumped = np.gradient(s)
    lumped[[0, -1]] *= 0.5
    q = w / lumped
    fine = np.union1d(np.linspace(s[0], s[-1], 16 * (len(s) - 1) + 1), [0.0])
    qf = np.interp(fine, s, q)
    cos_f = np.interp(fine, s, np.abs(t @ square))
    total = np.trapezoid(qf, fine)
    cos_turn = float(np.trapezoid(qf * cos_f, fine) / total)
    return {"feet_distance": float(np.trapezoid(qf * np.abs(fine), fine) / total),
            "feet_turn": math.acos(min(cos_turn, 1.0)),
            "feet_rolling_per_turn": scene.rod.radius * cos_turn}


def mass_centre(centreline: np.ndarray) -> np.ndarray:
    """(n, 3) mass centres of (n, M, 3) equally spaced points from end to end (the rod
    model's nodes, fem3d's node layers): trapezoid weights, so a shape change alone (a
    frictionless rod bending) does not move it; the plain mean of the points would."""
    w = np.ones(centreline.shape[1])
    w[[0, -1]] = 0.5
    return np.einsum("m,nmi->ni", w / w.sum(), centreline)


def rolling_measures(t: np.ndarray, centreline: np.ndarray, scene: Scene,
                     window: float | None = None, spin: np.ndarray | None = None,
                     ground_load: np.ndarray | None = None) -> dict:
    """The summary figures of a run.

    t: (n,) s; centreline: (n, M, 3) lab points along the rod (equal arc-length spacing);
    spin: optional (n,) angular velocity about the rod axis (rad/s), which adds the
    spin_rate and the rolling_per_turn (m per rad: |steady velocity| / |spin rate|);
    ground_load: optional (M,) the ground's normal load on the points of the last
    record (N), which adds the `feet`, taken square to the steady velocity.
    Returns SI values (m/s, rad, m) in a flat dict.
    """
    window = scene.run.steady_window if window is None else window
    g = ground_coordinates(mass_centre(centreline), scene)
    disp = g[-1] - g[0]
    duration = float(t[-1] - t[0])
    dist = float(np.linalg.norm(disp))
    direction = disp / dist if dist > 0 else np.array([0.0, 1.0])
    sel = t >= t[-1] - window
    if sel.sum() < 3:
        sel = np.arange(len(t)) >= len(t) - 3
    vel = slope(t[sel], g[sel]) if sel.sum() >= 2 else np.zeros(2)
    heading = float(heading_changes(centreline[[0, -1]], scene)[-1])
    out = {
        "duration": duration,
        "mean_velocity": dist / duration if duration > 0 else 0.0,
        "displacement": disp.tolist(),
        "rolling_direction": direction.tolist(),
        "rolling_direction_angle": math.atan2(direction[1], direction[0]),
        "steady_velocity": float(vel @ direction),
        "steady_velocity_vector": vel.tolist(),
        "heading_change": heading,
        "ground_radius_of_curvature": circle_radius(ground_coordinates(centreline[-1], scene)),
        "radius_of_curvature": curvature_radius_3d(centreline[-1]),
        "lift": lift(centreline[-1], scene),
    }
    if spin is not None:
        out["spin_rate"] = float(np.mean(spin[sel]))
        out["rolling_per_turn"] = rolling_per_turn(out["steady_velocity"], out["spin_rate"])
    if ground_load is not None:
        out.update(feet(centreline[-1], ground_load, vel, scene))
    return out


def rolling_per_turn(velocity: float, spin_rate: float) -> float:
    """How far the mass centre moves per radian of spin (m): |v| / |omega| (R for a
    straight rod rolling without slip); nan without spin."""
    return abs(velocity) / abs(spin_rate) if spin_rate else math.nan


def loading_events(scene: Scene) -> list[float]:
    """Times (s) > 0 where the loading changes slope: schedule points of the sources,
    starts and ends of the pushes."""
    return sorted({t for src in scene.stimulus for t, _ in src.schedule if t > 0}
                  | {t for pu in scene.push for t in (pu.start, pu.start + pu.duration)})


def steady_change(t: np.ndarray, centreline: np.ndarray, scene: Scene) -> float:
    """Relative change of the ground velocity between the last two windows (inf if the
    record is shorter than two windows, or if a change of the loading falls in them or
    is still to come: two windows that straddle a push can have equal mean slopes by
    chance). Used to stop a run once rolling is steady."""
    w = scene.run.steady_window
    if t[-1] - t[0] < 2 * w:
        return math.inf
    if any(e > t[-1] - 2 * w for e in loading_events(scene)):
        return math.inf
    g = ground_coordinates(mass_centre(centreline), scene)
    a = (t >= t[-1] - 2 * w) & (t < t[-1] - w)
    b = t >= t[-1] - w
    va, vb = slope(t[a], g[a]), slope(t[b], g[b])
    scale = max(float(np.linalg.norm(vb)), 1e-3 * scene.rod.radius / w)
    return float(np.linalg.norm(vb - va)) / scale


def window_speeds(t, x, scene, n: int = 4) -> list:
    """Ground speed (m/s) of the CM over each of the last ``n`` half-windows
    (``scene.run.steady_window`` / 2 each, oldest first): shows whether a
    "steady" value is settled or caught mid-oscillation."""
    g = ground_coordinates(mass_centre(np.asarray(x)), scene)
    t = np.asarray(t)
    w = scene.run.steady_window / 2
    speeds = []
    for k in range(n, 0, -1):
        m = (t >= t[-1] - k * w - 1e-9) & (t <= t[-1] - (k - 1) * w + 1e-9)
        speeds.append(float(np.linalg.norm(slope(t[m], g[m]))) if m.sum() >= 2 else math.nan)
    return speeds


def progress_note(t, x, scene: Scene) -> str:
    """What a progress bar shows of a running rolling: the CM ground speed over the
    last half-window and, once two windows are recorded, the steady test's change
    against its tolerance, e.g. "v 1.819 mm/s, change 0.8% (steady < 0.3%)".
    t (n,) s and x (n, M, 3) m (arrays or lists of records), the records so far; only
    the last two windows of x are converted (a long run's records grow)."""
    t = np.asarray(t)
    if len(t) < 2:
        return ""
    start = int(np.searchsorted(t, t[-1] - 2 * scene.run.steady_window - 1e-9))
    t, x = t[start:], np.asarray(x[start:])
    v = window_speeds(t, x, scene, n=1)[0]
    note = "" if not math.isfinite(v) else f"v {1e3 * v:.4g} mm/s"
    change = steady_change(t, x, scene) if scene.run.stop_when_steady else math.inf
    if math.isfinite(change):
        note += f", change {100 * change:.2g}% (steady < {100 * scene.run.steady_tolerance:.2g}%)"
    return note


def energy_scale(scene: Scene, mass: float | None = None) -> float:
    """Largest energy the scene can plausibly hold (J): weight over the length, the
    bending energy of the strongest eigen-curvature, and the pushes' kinetic energy.
    Both models call a kinetic energy of 100x this a blow-up, not physics."""
    r = scene.rod
    m = r.mass if mass is None else mass
    g_eff = max(scene.ground.gravity, 1.0)
    amp = max([abs(s.amplitude) for s in scene.stimulus], default=0.0)
    bend = r.youngs_modulus * r.second_moment * (amp / r.radius) ** 2 * r.length
    push = sum(0.5 * m * float(np.dot(pu.delta_v, pu.delta_v)) for pu in scene.push)
    return m * g_eff * r.length + bend + push


def window_mean(t: np.ndarray, series: dict, window: float) -> dict:
    """Time averages (trapezoid) of each (n,) array in ``series`` over the last
    ``window`` seconds of the records t (n,) (s); the last value if the window
    holds one record.  Both models' summaries average their power budgets so."""
    if len(t) < 2:
        return {}
    last = t >= t[-1] - window
    span = t[last][-1] - t[last][0]
    if span <= 0:
        return {k: float(v[-1]) for k, v in series.items()}
    return {k: float(np.trapezoid(np.asarray(v)[last], t[last]) / span) for k, v in series.items()}


def window_velocity(t: np.ndarray, centreline: np.ndarray, scene: Scene,
                    window: tuple[float, float]) -> float:
    """Mean speed (m/s) of the mass centre over window (t0, t1) (s): its distance
    travelled in the ground plane between the records nearest t0 and t1, over the time
    between them. t (n,), centreline (n, M, 3)."""
    i0, i1 = (int(np.argmin(np.abs(t - w))) for w in window)
    if i1 <= i0:
        raise ValueError(f"window {window}: needs two different records in "
                         f"[{t[0]:.3g}, {t[-1]:.3g}] s")
    xy = ground_coordinates(mass_centre(centreline[[i0, i1]]), scene)
    return float(np.linalg.norm(xy[1] - xy[0]) / (t[i1] - t[i0]))


def heading_changes(centreline: np.ndarray, scene: Scene) -> np.ndarray:
    """(n,) the turn (rad, counter-clockwise seen from above the ground) of the rod's
    end-to-end chord in the ground plane since the first record; centreline (n, M, 3)."""
    chord = ground_coordinates(centreline[:, -1] - centreline[:, 0], scene)
    c0 = chord[0]
    return np.arctan2(c0[0] * chord[:, 1] - c0[1] * chord[:, 0], chord @ c0)


def shape_track(t: np.ndarray, centreline: np.ndarray, scene: Scene, times) -> dict:
    """How a run rolled, curled and turned, sampled at ``times`` (s; the nearest record):
    the mass centre's ground distance from the first record (m), the rod's end-to-end
    chord in the ground plane (m) and that chord's turn since the first record (rad,
    `heading_changes`), each (len(times),). What a run that does not settle is compared
    by (a long rod that keeps curling has no steady speed to compare).
    t (n,), centreline (n, M, 3)."""
    t = np.asarray(t)
    centreline = np.asarray(centreline)
    idx = [int(np.argmin(np.abs(t - ti))) for ti in np.atleast_1d(times)]
    x = centreline[idx]
    g = ground_coordinates(mass_centre(x), scene)
    g0 = ground_coordinates(mass_centre(centreline[:1]), scene)[0]
    chord = ground_coordinates(x[:, -1] - x[:, 0], scene)
    heading = heading_changes(np.concatenate([centreline[:1], x]), scene)[1:]
    return {"time": t[idx], "distance": np.linalg.norm(g - g0, axis=1),
            "chord": np.linalg.norm(chord, axis=1), "heading": heading}


def end_speed(time, distance, window: float = 0.5) -> float:
    """Speed (m/s) over the last ``window`` s of a track (time (k,) s, distance (k,) m:
    shape_track's): the least-squares slope there; nan with fewer than two times in it."""
    time, distance = np.asarray(time), np.asarray(distance)
    last = time >= time[-1] - window - 1e-9
    return float(slope(time[last], distance[last])) if last.sum() >= 2 else math.nan


def richardson(h, v):
    """Observed order p and extrapolated value of a quantity v (3,) computed at
    resolution sizes h (3,) (mesh size, 1 / elements; any decreasing sizes, not
    necessarily a constant ratio),
    assuming v(h) = v0 + C h^p: solves (v0 - v1) / (v1 - v2) = (h0^p - h1^p) /
    (h1^p - h2^p) for p in (0.25, 8) by bisection.  Returns (p, v0), or
    (nan, nan) when the differences change sign or no p fits (the levels are
    not in the asymptotic range: the table then says so)."""
    h, v = np.asarray(h, float), np.asarray(v, float)
    d1, d2 = v[0] - v[1], v[1] - v[2]
    if not (np.all(np.isfinite(v)) and d1 * d2 > 0):
        return math.nan, math.nan
    target = d1 / d2

    def ratio(p):
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p)

    lo, hi = 0.25, 8.0
    if not (min(ratio(lo), ratio(hi)) <= target <= max(ratio(lo), ratio(hi))):
        return math.nan, math.nan
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if (ratio(mid) - target) * (ratio(lo) - target) > 0:
            lo = mid
        else:
            hi = mid
    p = 0.5 * (lo + hi)
    C = d2 / (h[1] ** p - h[2] ** p)
    return p, float(v[2] - C * h[2] ** p)
