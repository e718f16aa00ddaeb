"""The continuum cross-section of a lit rod in linear theory: what a rod's uniaxial
section law leaves out, and what it does not.

A rod's section law (both of the rod model's) assumes a uniaxial stress state: each
fibre carries E (eps_zz - eps*) + beta E d eps_zz/dt and the section contracts freely.
In the continuum (small strain, Kelvin-Voigt stress beta C : d eps/dt on the total
strain, DESIGN.md) a slender rod's section is in generalized plane strain: eps_zz =
a + k.q (plane sections) and the in-plane displacement makes the in-plane stress
vanish where it can.  With W = eps + beta d eps/dt (compatible: the strain of
u + beta du/dt) the stress is sigma = C : (W - eps*), so the section problem for W is
the static one.  Its in-plane strain is -nu W_zz (compatible: linear in q) plus the
response P to the eigenstrain tensor eps* (D D - nu_s (I - D D)), whose in-plane load
(stress -f I before the section relaxes) is

    f = [lam (1 - 2 nu_s) - 2 mu nu_s] eps* = 2 mu (nu - nu_s) / (1 - 2 nu) eps*,

zero when nu_s = nu.  Then

    sigma_zz = E eps_zz + lam tr p - [lam (1 - 2 nu_s) + 2 mu] eps*   (elastic)
             + beta E d eps_zz/dt + beta lam d tr p/dt                  (viscous)

with p + beta dp/dt = P along the material.  **The total couple is the uniaxial law's,
for any nu and nu_s**: sigma_zz = E (W_zz - eps*) + nu (sigma_11 + sigma_22), and
every first moment int sigma_ab q_c dA of the in-plane stress vanishes by equilibrium
on a traction-free section (div(sigma_a. q_b q_c) = sigma_ab q_c + sigma_ac q_b).  So
the Poisson ratio leaves the rod's bending law alone; it moves only the split between
its elastic and viscous couples: in rolling the material turns through the lit pattern
at the spin rate omega, p lags P, and lam (9 mu at nu = 0.45) carries its rate into the
viscous couple and its lag, with the opposite sign, into the elastic one.

Only the first angular harmonic of a field makes a couple, and the disk's plane
problem maps each harmonic to itself, so the lag acts on moment vectors: for a
pattern steady in the lab, the material rate of a moment vector a is
D a = omega (a_2, -a_1) (the material turns at omega about the rod axis), and
m[p] = (1 + beta D)^-1 m[P], m[P] = 2 (nu - nu_s) m[eps*] exactly
(:func:`in_plane_trace_factor`).

Linear theory: at the paper's eigenstrain (|eps*| up to 0.19) the terms of second
order (the eigenstretch's own incompatibility, lambda_t (1 - nu e) not linear over the
section; the natural configuration's rates, scaled by lambda_a^2 / lambda_t^2 = 0.56
on the lit surface) are as large as the first-order mismatch 0.05 eps*, so there this
is an order-of-magnitude guide, not a reference (README, Known discrepancies).

The plane-strain solve (scikit-fem, P2 triangles on the unit disk, rigid motions
pinned) checks the identity and the thick-cylinder closed form (tests/test_section.py).
Units SI; q = (q_1, q_2) section coordinates (m); moment vectors m[g] = int g q dA.

Beyond linear theory, the last part of this module puts the 3D model's own section
(fem3d.section.Slice) into a rod model state: :func:`slice_viscosity` takes the rod
model's ``rod_model.bending_viscosity`` from it at the rod's steady rolling.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from rodmodel.stimulus import point_eigenstrain, steady_source


def lame(E: float, nu: float) -> tuple[float, float]:
    """(lam, mu) (Pa) of Young's modulus E (Pa) and Poisson ratio nu (the 3D model's
    fem3d.kernels.material)."""
    from fem3d.kernels import material

    m = material(E, nu)
    return m.lam, m.mu


def in_plane_load_factor(E: float, nu: float, nu_s: float) -> float:
    """f / eps* (Pa): the in-plane load of a unit eigenstrain (module doc)."""
    lam, mu = lame(E, nu)
    return lam * (1.0 - 2.0 * nu_s) - 2.0 * mu * nu_s


@lru_cache(maxsize=8)
def _unit_disk(nu: float, refine: int):
    """The unit disk's plane-strain stiffness (E = 1), factorised once: (basis, points
    (2, nelem, nqp), weights (nelem, nqp), solve(rhs) -> displacement)."""
    import skfem
    from scipy.sparse.linalg import splu
    from skfem.helpers import ddot, sym_grad, trace

    lam, mu = lame(1.0, nu)
    mesh = skfem.MeshTri.init_circle(refine)
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementTriP2()), intorder=6)

    @skfem.BilinearForm
    def stiffness(u, v, w):
        eu, ev = sym_grad(u), sym_grad(v)
        return lam * trace(eu) * trace(ev) + 2.0 * mu * ddot(eu, ev)

    K = stiffness.assemble(basis)
    # rigid motions pinned: the centre, and the rim point (1, 0)'s q_2 motion (the
    # rotation); a self-equilibrated load does no work on them, so tr e is unaffected
    centre = int(np.argmin(np.linalg.norm(mesh.p, axis=0)))
    rim = int(np.argmax(mesh.p[0]))
    fixed = np.array([basis.nodal_dofs[0, centre], basis.nodal_dofs[1, centre],
                      basis.nodal_dofs[1, rim]])
    free = np.setdiff1d(np.arange(basis.N), fixed)
    lu = splu(K[free][:, free].tocsc())

    def solve(b):
        u = np.zeros(basis.N)
        u[free] = lu.solve(b[free])
        return u

    x = basis.mapping.F(basis.quadrature[0])
    return basis, x, basis.dx, solve


def plane_strain_trace(load, nu: float, refine: int = 5):
    """tr e (nelem, nqp) of a traction-free unit disk (E = 1) under the in-plane load
    f (nelem, nqp) given at its quadrature points (:func:`disk_points`): the solution
    of int lam tr e(u) tr e(v) + 2 mu e(u) : e(v) dA = int f tr e(v) dA (stress
    lam tr e I + 2 mu e - f I, free on the rim).  tr e scales as f / E and does not
    depend on the disk's size."""
    import skfem
    from skfem.helpers import sym_grad, trace

    basis, _, _, solve = _unit_disk(float(nu), int(refine))

    @skfem.LinearForm
    def rhs(v, w):
        return w.f * trace(sym_grad(v))

    u = solve(rhs.assemble(basis, f=np.asarray(load, dtype=float)))
    grad = basis.interpolate(u).grad
    return grad[0, 0] + grad[1, 1]


def disk_points(nu: float, refine: int = 5):
    """Quadrature points (2, nelem, nqp) and weights (nelem, nqp) of the unit disk."""
    _, x, dx, _ = _unit_disk(float(nu), int(refine))
    return x, dx


def unit_pattern(q1, q2, z: float):
    """exp(-xi / d) on the unit disk lit along +q_2 across the axis, z = d / R the
    dimensionless penetration: rodmodel.stimulus.point_eigenstrain of a unit source
    (section plane (y, z) = (q_1, q_2), axis x)."""
    shape = np.shape(q1)
    pts = np.stack([np.zeros(q1.size), np.ravel(q1), np.ravel(q2)], axis=-1)
    n = pts.shape[0]
    src = steady_source([0.0, 0.0, 1.0], 1.0, z)
    eps = point_eigenstrain(pts, np.zeros((n, 3)), np.broadcast_to([1.0, 0.0, 0.0], (n, 3)),
                            np.full(n, 0.5), 0.0, src, 1.0)
    return eps.reshape(shape)


def moment_factors(z, nu: float, nu_s: float, refine: int = 5):
    """Moments of a unit eigenstrain pattern lit along +q_2 (penetration z (n,)) over
    R^3, along q_2 (the q_1 parts vanish by symmetry): (eigen (n,), trace (n,)),

    eigen   int eps* q_2 dA / R^3 (= (pi/4) c(z) of rodmodel.stimulus.section_factors)
    trace   int tr P q_2 dA / R^3: the volumetric moment of the in-plane strain P.
    """
    z = np.atleast_1d(np.asarray(z, dtype=float))
    x, dx = disk_points(nu, refine)
    fac = in_plane_load_factor(1.0, nu, nu_s)
    eigen, trace = [], []
    for zz in z:
        eps = unit_pattern(x[0], x[1], zz)
        eigen.append(np.sum(eps * x[1] * dx))
        trace.append(np.sum(plane_strain_trace(fac * eps, nu, refine) * x[1] * dx))
    return np.array(eigen), np.array(trace)


def couple_of_moment(M):
    """A rod's section couple (m_1, m_2) = int sigma_zz (q_2, -q_1) dA of the moment
    vector M = int sigma_zz q dA (..., 2): the fibre strain of the (Darboux) curvature
    kappa is kappa_1 q_2 - kappa_2 q_1 (rodmodel.stimulus.finite_section)."""
    M = np.asarray(M)
    return np.stack([M[..., 1], -M[..., 0]], axis=-1)


def in_plane_trace_factor(nu: float, nu_s: float) -> float:
    """m[tr P] / m[eps*] = 2 (nu - nu_s): the volumetric moment of the section's in-plane
    strain per moment of the eigenstrain (f / eps* / (lam + mu)), exactly, for any
    pattern: with the test field v of strain q_2 I / (2 (lam + mu))
    (compatible, as q_2 is harmonic; its stress is q_2 I) the weak form of
    :func:`plane_strain_trace` gives int tr e q_2 dA = int f q_2 dA / (lam + mu)."""
    lam, mu = lame(1.0, nu)
    return in_plane_load_factor(1.0, nu, nu_s) / (lam + mu)


def viscous_split_couple(kstar, omega, beta: float, E: float, nu: float, nu_s: float,
                         inertia: float):
    """The viscous couple (N, 2) (N m) the continuum section has beyond the linear
    section law's beta B dkappa/dt in steady rolling; its elastic couple has as much
    less, so the total is the law's (module doc).

    kstar: (N, 2) the eigen-curvature (Darboux, body components d1, d2, 1/m), so that
    m[eps*] = -I (centre of curvature) = I (-kstar_2, kstar_1); omega: (N,) spin about
    the rod axis (rad/s); beta (s), E (Pa), nu, nu_s; inertia I (m^4).  The couple of
    lam beta D m[p], m[p] = (1 + beta D)^-1 m[P], m[P] = in_plane_trace_factor m[eps*]:
    2 lam (nu - nu_s) beta D (1 + beta D)^-1 m[eps*] (-0.31 E beta ... at nu = 0.45,
    nu_s = 0.5; zero at nu_s = nu or nu = 0)."""
    lam, _ = lame(E, nu)
    kstar = np.asarray(kstar, float)
    omega = np.asarray(omega, float)
    meps = inertia * np.stack([-kstar[:, 1], kstar[:, 0]], axis=-1)
    mP = in_plane_trace_factor(nu, nu_s) * meps
    bw = beta * omega
    # (1 + beta D)^-1 with D a = omega (a_2, -a_1)
    mp = np.stack([mP[:, 0] - bw * mP[:, 1], bw * mP[:, 0] + mP[:, 1]], axis=-1) \
        / (1.0 + bw**2)[:, None]
    Dmp = omega[:, None] * np.stack([mp[:, 1], -mp[:, 0]], axis=-1)
    return couple_of_moment(beta * lam * Dmp)


# ------------------------------------------------------------------------------------
# The 3D law's own section in a rod model state (fem3d.section.Slice, nonlinear).
# At the paper's eigenstrain the linear theory above is only a guide; the slice solves
# the 3D model's section at the rolling kinematics, and its viscous couple over the
# uniaxial one is what rod_model.bending_viscosity stands for.

def nearest_rotation(A):
    """The rotation nearest to A (3, 3): its polar factor with det +1."""
    U, _, Vt = np.linalg.svd(A)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def rod_section_load(scene, p, y, t: float, s: float = 0.5):
    """The steady rolling kinematics that the rod's interior node nearest s (fraction
    of the length) sees in the SI state y (N+1, W) of params p at time t (s), as a
    fem3d.section.SectionLoad (its curvature and the light in the node's frame, the
    spin, the lit amplitude with schedule and mask): ``(load, node index)``. One
    stimulus source only (the slice turns one light)."""
    import jax.numpy as jnp

    from fem3d.section import SectionLoad
    from rodmodel import rod
    from rodmodel import rotations as rot
    from rodmodel.stimulus import mask_fraction, schedule_factor, source_arrays

    src = source_arrays(scene)
    if src.count != 1:
        raise ValueError("the section slice needs exactly one stimulus source (it turns "
                         f"one light); the scene has {src.count}")
    N = p.n
    y = jnp.asarray(y)
    _, (_, kap), _ = rod.strain_rates(y, p)
    frames = np.asarray(rot.to_matrix(rot.normalize(y[:N, rod.Q])))
    s_node = np.arange(1, N) / N
    i = int(np.argmin(np.abs(s_node - s)))
    frame = nearest_rotation(frames[i] + frames[i + 1])
    ub = frame.T @ np.asarray(src.direction[0])
    ob = float(np.hypot(ub[0], ub[1]))
    s_i = np.array([s_node[i]])
    amp = float(src.amplitude[0] * schedule_factor(src, t)[0]
                * mask_fraction(s_i, s_i, src.mask)[0, 0])
    spin = np.asarray(y[:N, rod.W][:, 2])
    load = SectionLoad(tuple(np.asarray(kap)[i, :2].tolist()),
                       float(0.5 * (spin[i] + spin[i + 1])),
                       tuple((ub[:2] / ob).tolist()), ob, amp, float(src.depth[0]))
    return load, i


def section_slice(scene, mesh: str = "24x3"):
    """The 3D model's section as a fem3d.section.Slice: ``mesh`` "AROUNDxRINGS",
    thickness 3x its edge around, the scene's material and fem3d law."""
    from fem3d import kernels as kn
    from fem3d.section import Slice
    from validation.compare import parse_section_mesh

    na, nr = parse_section_mesh(mesh)
    r = scene.rod
    mat = kn.material(r.youngs_modulus, r.poisson_ratio, r.stimulus_poisson_ratio,
                      scene.damping.time)
    return Slice(r.radius, 3.0 * 2.0 * math.pi * r.radius / na, na, nr, mat,
                 bool(scene.fem3d.viscous_bbar), bool(scene.fem3d.surface_depth))


def roll_slice(slice_, load, steps_per_turn: int = 96, turns: float = 1.25) -> dict:
    """A `section_slice` rolled under ``load`` from rest: its elastic, viscous and
    uniaxial-viscous couples (2,) (N m, the node frame), each the mean of the last
    quarter turn (the O-grid's fourfold ripple)."""
    out = slice_.roll(load, steps_per_turn=steps_per_turn, turns=turns)
    k = max(1, steps_per_turn // 4)
    return {key: out[key][-k:].mean(axis=0) for key in ("elastic", "viscous", "viscous_uniaxial")}


def couple_factors(viscous, viscous_uniaxial, elastic, rod_elastic) -> tuple[float, complex]:
    """How a 3D section law's bending couples stand to the rod's, least squares over
    stations (each argument (S, 2), N m, the same frames): f, the viscous couple over
    its uniaxial part (sum m_v . m_u / sum |m_u|^2, what rod_model.bending_viscosity
    stands for), and z, the elastic couple as the rod law's scaled and turned about the
    axis, m_e ~ z m_r in complex form (|z| the scale, arg z the turn, rad)."""
    viscous, uniaxial = np.asarray(viscous), np.asarray(viscous_uniaxial)
    e3, er = (np.asarray(a)[:, 0] + 1j * np.asarray(a)[:, 1] for a in (elastic, rod_elastic))
    return (float(np.sum(viscous * uniaxial) / np.sum(uniaxial * uniaxial)),
            complex(np.sum(np.conj(er) * e3) / np.sum(np.abs(er) ** 2)))


def lag_time(turn: float, omega: float) -> float:
    """The ``rod_model.elastic_lag`` tau_e (s) whose turn atan(omega tau_e)
    (rodmodel.rod.lagged_couple) is ``turn`` (rad) at the spin omega (rad/s); nan
    without spin."""
    return math.tan(turn) / omega if omega else math.nan


#: sections (fractions of the length) along half a mirror-symmetric rolling rod for
#: `slice_viscosity`'s ``stations``: the middle, where the rod is most bent, to near the
#: end, where the couples vanish (the 3D state's elastic couple turns from -5.3 deg in
#: the middle to -0.2 deg at s = 0.8 against the finite law's: README)
HALF_ROD_STATIONS = (0.5, 0.58, 0.66, 0.74, 0.82, 0.9)


def slice_viscosity(scene, mesh: str = "24x3", tol: float = 2e-3, max_iterations: int = 6,
                    steps_per_turn: int = 96, turns: float = 1.25, progress=None,
                    elastic: bool = False, lag: bool = False,
                    stations: tuple = (0.5,)) -> dict:
    """``rod_model.bending_viscosity`` (and with ``elastic`` also
    ``rod_model.bending_elasticity``) from the 3D law's own section at the rod model's
    steady rolling, solved to a fixed point.

    The rod's finite section law is uniaxial: each fibre's viscous stress is beta E times
    its axial strain rate. The 3D section (the same neo-Hookean law with the eigen-
    stretch, Kelvin-Voigt on the full rate) carries more viscous couple at the same
    curvature rate: the in-plane strains that the lit pattern forces on the section
    turn with the material, and their rate adds to the axial viscous stress. At the rod
    model's steady rolling (rodmodel.steady, the finite law, the current factors),
    the middle section's kinematics (`rod_section_load`) are put on a slice of the 3D
    section (`section_slice`, `roll_slice`); its viscous couple is parallel to its
    uniaxial part (to 1e-3 in angle on light-angle), and their ratio
    m_v . m_u / |m_u|^2 is the new f. The elastic couple differs too (its sign and size
    on a thick rod: README, Known discrepancies, "The thick rod's elastic couple"); with
    ``elastic`` the new g is g m_e . m_r / |m_r|^2, m_e the slice's elastic couple and
    m_r the rod law's at g (the two are parallel to 3 deg on light-angle). With ``lag``
    (and ``elastic``) the slice's elastic couple is matched in direction too: g becomes
    g |m_e| / |m_r| and ``rod_model.elastic_lag`` tau_e the lag whose turn
    atan(omega tau_e) at the node's spin omega takes m_r onto m_e (the slice's couple
    trails the rod law's: 6 deg at 0.58 mm, 2 deg at 1.32 mm). The
    rolling slows as f grows, which changes the spin the slice sees, so this repeats
    until each factor changes by less than ``tol``. ``stations``: the sections
    (fractions of the length, at the nearest interior nodes) put on the slice; with
    several, each factor is the least-squares fit over them, as
    validation.compare.section_law_fit fits a whole 3D state (the default, the middle
    alone, stands for the whole rod; half the rod is enough for a mirror-symmetric
    rolling such as light-angle's). Each station costs a slice roll per iteration.

    Returns {"factor": f, "elastic_factor": g (the scene's when not ``elastic``),
    "elastic_lag": tau_e (s; the scene's when not ``lag``), "iterations": [{"factor",
    "elastic_factor", "elastic_lag", "velocity" (m/s), "spin" (rad/s), "ratio",
    "elastic_ratio": the slice's elastic couple over the rod law's at g, in magnitude
    (rms over the stations)}], "steady": the last SteadyRolling (at the returned
    factors), "mesh"}.
    Raises ValueError for a scene the slice cannot take (not one source, a response
    time) and RuntimeError if the steady rolling or the fixed point is not found."""
    import jax.numpy as jnp

    from rodmodel import rod
    from rodmodel.scene import with_updates
    from rodmodel.steady import solve_steady, steady_time
    from rodmodel.stimulus import source_arrays

    # what the slice cannot take fails before any compute
    if scene.rod.response_time > 0:
        raise ValueError("slice_viscosity: rod.response_time > 0 (the finite section law "
                         "needs the instantaneous field); use a scene without it")
    if source_arrays(scene).count != 1:
        raise ValueError("slice_viscosity: the section slice needs exactly one stimulus "
                         f"source (it turns one light); the scene has "
                         f"{source_arrays(scene).count}")
    if lag and not elastic:
        raise ValueError("slice_viscosity: lag=True needs elastic=True (the lag turns the "
                         "elastic couple that bending_elasticity scales)")
    if not stations or not all(0.0 < float(x) < 1.0 for x in stations):
        raise ValueError(f"slice_viscosity: stations {tuple(stations)!r} must be fractions "
                         "of the rod's length strictly between 0 and 1, e.g. (0.5,)")
    slice_ = section_slice(scene, mesh)  # a bad mesh fails here, before any compute
    base = with_updates(scene, {"rod_model.section_law": "finite"})
    f, g = float(scene.rod_model.bending_viscosity), float(scene.rod_model.bending_elasticity)
    tau = float(scene.rod_model.elastic_lag)
    history = []
    for _ in range(max_iterations):
        sc = with_updates(base, {"rod_model.bending_viscosity": f,
                                 "rod_model.bending_elasticity": g,
                                 "rod_model.elastic_lag": tau})
        # from rest each time: Newton from the previous factor's state stalled at a
        # residual of 2e-8 (light-angle, 1.0 -> 1.206)
        st = solve_steady(sc, check_stability=False)  # a lag by continuation
        if st.status == "not converged":
            raise RuntimeError(f"slice_viscosity: no steady rolling at bending_viscosity = "
                               f"{f:.4g}, bending_elasticity = {g:.4g}, elastic_lag = "
                               f"{tau:.4g} s (residual {st.residual:.3g})")
        p = rod.make_params(sc)
        t = steady_time(sc)
        m_el = np.asarray(rod.section_resultants(
            t, rod.to_scaled(jnp.asarray(st.state), p), p)["m_elastic"])[:, :2]
        loads = [rod_section_load(sc, p, st.state, t, s) for s in stations]
        rolled = [roll_slice(slice_, load, steps_per_turn, turns) for load, _ in loads]
        mv, mu, me = (np.array([m[k] for m in rolled])
                      for k in ("viscous", "viscous_uniaxial", "elastic"))  # (S, 2) each
        mr = m_el[[i for _, i in loads]]
        ratio, z = couple_factors(mv, mu, me, mr)
        # with the lag the direction is fitted too, so g takes the whole scale
        g_new = g * (abs(z) if lag else z.real) if elastic else g
        tau_new, turn = tau, 0.0
        omega = float(np.mean([load.omega for load, _ in loads]))
        if lag and omega != 0.0:  # (a section that does not spin has no lag)
            turn = float(np.angle(z))
            # the turn at the stations' spin added to the current one; a lag, tau_e >= 0
            tau_new = max(lag_time(math.atan(omega * tau) + turn, omega), 0.0)
        history.append({"factor": f, "elastic_factor": g, "elastic_lag": tau, "velocity":
                        float(np.linalg.norm(st.velocity)), "spin": float(st.spin_rate),
                        "ratio": ratio, "elastic_ratio": float(
                            np.sqrt(np.sum(me**2) / np.sum(mr**2)))})
        if progress:
            progress(history[-1])
        if abs(ratio - f) < tol and abs(g_new - g) < tol and abs(turn) < tol:
            return {"factor": f, "elastic_factor": g, "elastic_lag": tau,
                    "iterations": history, "steady": st, "mesh": mesh}
        f, g, tau = ratio, g_new, tau_new
    settled = [(round(h["ratio"], 4), round(h["elastic_factor"], 4)) for h in history]
    raise RuntimeError(f"slice_viscosity: the factors did not settle in {max_iterations} "
                       f"solves: {settled}")
