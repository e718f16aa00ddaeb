"""Discrete Cosserat rod with eigenstrain, Kelvin–Voigt damping, gravity and ground.

N elements with frames R_i (unit quaternions q_i) and N+1 nodes x_i. Strains in the
material frame, with rest length l0 = L/N:

    shear/stretch  sigma_i = R_i^T (x_{i+1} - x_i) / l0 - e3          (N, 3)
    bend/twist     kappa_j = log(R_j^T R_{j+1}) / l0                  (N-1, 3)

and the linear law around the eigenstrain (paper eq. 2) with Kelvin–Voigt damping on
the rate of the total strain:

    n = S (sigma - sigma*) + beta S dsigma/dt,   m = B (kappa - kappa*) + beta B dkappa/dt

S = diag(k G A, k G A, E A), B = diag(E I, E I, G J); the bending part of the viscous
couple may carry a factor f_b (`rod_model.bending_viscosity`, default 1: the uniaxial
law's), beta B diag(f_b, f_b, 1) dkappa/dt, for the 3D section's non-uniaxial viscous
stress (validation.section.slice_viscosity); the bending part of the elastic couple
likewise a factor g_b (`rod_model.bending_elasticity`), B diag(g_b, g_b, 1)
(kappa - kappa*), which a lag tau_e (`rod_model.elastic_lag`) may turn about the axis
by atan(omega tau_e) at each node's spin (`lagged_couple`). With
`rod_model.section_law = "finite"` the stretch and bending parts of S and B and the
load-free strains (sigma*_3, kappa*) are instead the 3D model's multiplicative law
reduced to each section (`stimulus.finite_section`): stiffer where the material is
contracted, and state dependent as the rod turns under the light; shear and twist
keep the linear law. The internal forces and couples
are the virtual work of these stresses, -(d strain / d config)^T l0 (n, m), with the
strain rates from the same derivative of the strain map, written out (`strain_tangent`,
`strain_cotangent`; tests/test_rod_physics.py holds them to JAX's JVP and VJP of
`strains`); the eigenstrain (sigma*, kappa*) enters as a given field, not through the
variation, which is what lets the lab-fixed stimulus drive the rolling (it is not a potential force).

State (scaled, see `Scales`): an (N+1, W) array, one block row per node i holding
[x_i (3), v_i (3), q_i (4), omega_i (3)] and, with a response time, the lagged
eigenstrain [kappa*_1, kappa*_2, eps*_mean] of element i; row N carries node N and an
inert padding element. Neighbouring rows only couple to neighbours, so the Jacobian is
block tridiagonal (see integrate.BlockTridiagonal).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import rotations as rot
from .contact import ground_contact, penalty_foundation, section_factors
from .scene import Scene, ground_frame
from .stimulus import (DiskRule, SectionTable, SourceArrays, disk_rule, eigenstretch,
                       finite_section, section_eigenstrain, section_table, source_arrays)

jax.config.update("jax_enable_x64", True)

X, V, Q, W, LAG = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 16)


class RodParams(eqx.Module):
    """Everything the vector field needs, as arrays (SI). Static fields fix the structure
    (what physics is compiled in); the arrays may be batched with vmap for maps."""

    n: int = eqx.field(static=True)
    n_sources: int = eqx.field(static=True)
    has_ground: bool = eqx.field(static=True)
    has_friction: bool = eqx.field(static=True)
    has_damping: bool = eqx.field(static=True)
    has_lag: bool = eqx.field(static=True)
    has_elastic_lag: bool = eqx.field(static=True)
    n_push: int = eqx.field(static=True)
    finite_law: bool = eqx.field(static=True)
    swelling: bool = eqx.field(static=True)

    l0: jax.Array
    radius: jax.Array
    S: jax.Array  # (3,) shear/stretch stiffness (N)
    B: jax.Array  # (3,) bend/twist stiffness (N m^2)
    beta: jax.Array  # Kelvin–Voigt time (s)
    beta_kappa: jax.Array  # (3,) of the bend/twist rates: beta (f_b, f_b, 1), f_b rod_model.bending_viscosity
    # (3,) of the elastic bend/twist strains: (g_b, g_b, 1), g_b rod_model.bending_elasticity
    elastic_kappa: jax.Array
    elastic_lag: jax.Array  # tau_e (s), rod_model.elastic_lag
    node_mass: jax.Array  # (N+1,)
    body_inertia: jax.Array  # (3,) per element (kg m^2)
    gravity: jax.Array  # (3,) lab (m/s^2)
    normal: jax.Array  # (3,) ground normal
    mu: jax.Array
    k_contact: jax.Array  # line load per penetration^(3/2) (N m^-5/2), contact.py
    c_contact: jax.Array  # line dashpot per penetration^(1/2) (N s m^-5/2)
    smooth: jax.Array  # a tenth of the static penetration (m): the contact centroid's regulariser
    v_slip: jax.Array  # friction regularisation speed (m/s)
    tau_r: jax.Array
    src_direction: jax.Array
    src_amplitude: jax.Array
    src_depth: jax.Array
    src_lit: jax.Array  # (K, N) lit fraction per element
    src_schedule_t: jax.Array
    src_schedule_f: jax.Array
    table_z: jax.Array
    table_m: jax.Array
    table_c: jax.Array
    youngs: jax.Array  # E (Pa), for the finite section law
    nu_s: jax.Array  # stimulus Poisson ratio
    rule_x: jax.Array  # (J,) disk rule of the finite section law (stimulus.DiskRule)
    rule_y: jax.Array
    rule_w: jax.Array
    push_start: jax.Array  # (P,)
    push_end: jax.Array
    push_accel: jax.Array  # (P, 3) lab
    x_scale: jax.Array  # m
    t_scale: jax.Array  # s

    @property
    def width(self) -> int:
        return 16 if self.has_lag else 13

    def sources(self) -> SourceArrays:
        return SourceArrays(self.src_direction, self.src_amplitude, self.src_depth,
                            jnp.zeros((self.n_sources, 2)), self.src_schedule_t,
                            self.src_schedule_f)

    def table(self) -> SectionTable:
        return SectionTable(self.table_z, self.table_m, self.table_c)

    def rule(self) -> DiskRule:
        return DiskRule(self.rule_x, self.rule_y, self.rule_w)


def reference_time(scene: Scene) -> float:
    """Time scale of the scene: the fall time sqrt(R/g) over one radius if there is
    gravity (rolling speeds scale as sqrt(g R)), else the bending time of the free rod.
    It scales the state and the friction regularisation speed."""
    r = scene.rod
    t_bend = r.length**2 * math.sqrt(r.density * r.area / (r.youngs_modulus * r.second_moment))
    if scene.ground.gravity > 0:
        return math.sqrt(r.radius / scene.ground.gravity)
    return t_bend


def make_params(scene: Scene) -> RodParams:
    r, m = scene.rod, scene.rod_model
    N = m.n_elements
    l0 = r.length / N
    A, I = r.area, r.second_moment
    G, E, nu = r.shear_modulus, r.youngs_modulus, r.poisson_ratio
    k_shear = 6 * (1 + nu) / (7 + 6 * nu)  # Cowper, solid circle
    node_mass = np.full(N + 1, r.density * A * l0)
    node_mass[[0, -1]] *= 0.5
    ex, ey, n = (np.array(v) for v in ground_frame(scene.ground))
    g_vec = np.array([0.0, 0.0, -scene.ground.gravity])
    # the ground: the 3D model's Winkler foundation integrated across the section
    found = penalty_foundation(r, scene.ground, m.contact_penetration, m.contact_damping)
    load, dashpot = section_factors(r.radius)
    k_c, c_c = found.k_n * load, found.c_n * dashpot
    t_ref = reference_time(scene)
    src = source_arrays(scene)
    s_edges = np.linspace(0.0, 1.0, N + 1)
    from .stimulus import mask_fraction

    lit = mask_fraction(s_edges[:-1], s_edges[1:], src.mask) if src.count else np.zeros((0, N))
    z_max = max([d / r.radius for d in src.depth], default=1.0)
    table = section_table(z_max)
    rule = disk_rule()
    push_acc = []
    for p in scene.push:
        dv = p.delta_v[0] * ex + p.delta_v[1] * ey + p.delta_v[2] * n
        push_acc.append(dv / p.duration)
    f = lambda a: jnp.asarray(a, dtype=jnp.float64)  # noqa: E731
    return RodParams(
        n=N, n_sources=src.count, has_ground=scene.ground.enabled,
        has_friction=scene.ground.enabled and scene.ground.friction > 0,
        has_damping=scene.damping.time > 0, has_lag=r.response_time > 0,
        has_elastic_lag=m.elastic_lag > 0,
        n_push=len(scene.push), finite_law=m.section_law == "finite" and src.count > 0,
        swelling=bool(m.section_swelling) and src.count > 0,
        l0=f(l0), radius=f(r.radius),
        S=f([k_shear * G * A, k_shear * G * A, E * A]),
        B=f([E * I, E * I, G * 2 * I]),
        beta=f(scene.damping.time),
        beta_kappa=f(scene.damping.time * np.array([m.bending_viscosity, m.bending_viscosity, 1.0])),
        elastic_kappa=f([m.bending_elasticity, m.bending_elasticity, 1.0]),
        elastic_lag=f(m.elastic_lag),
        node_mass=f(node_mass),
        body_inertia=f(r.density * l0 * np.array([I, I, 2 * I])),
        gravity=f(g_vec), normal=f(n), mu=f(scene.ground.friction),
        k_contact=f(k_c), c_contact=f(c_c), smooth=f(0.1 * found.delta),
        v_slip=f(m.slip_speed * r.radius / t_ref), tau_r=f(r.response_time),
        src_direction=f(src.direction), src_amplitude=f(src.amplitude),
        src_depth=f(src.depth), src_lit=f(lit), src_schedule_t=f(src.schedule_t),
        src_schedule_f=f(src.schedule_f), table_z=f(table.z), table_m=f(table.mean),
        table_c=f(table.curvature), youngs=f(E), nu_s=f(r.stimulus_poisson_ratio),
        rule_x=f(rule.x), rule_y=f(rule.y), rule_w=f(rule.w),
        push_start=f([p.start for p in scene.push]),
        push_end=f([p.start + p.duration for p in scene.push]),
        push_accel=f(np.array(push_acc).reshape(-1, 3)),
        x_scale=f(r.radius), t_scale=f(t_ref),
    )


# --------------------------------------------------------------------------- state
def initial_state(scene: Scene, p: RodParams) -> jax.Array:
    """Straight rod along x on the ground (or at the origin without ground), at rest."""
    N = p.n
    ex, ey, n = (np.array(v) for v in ground_frame(scene.ground))
    s = np.linspace(-0.5, 0.5, N + 1) * scene.rod.length
    # start resting at the static penetration under the rod's own weight (no drop)
    sink = scene.rod_model.contact_penetration * scene.rod.radius if scene.ground.gravity else 0.0
    lift = (scene.rod.radius - sink) * n if scene.ground.enabled else 0.0
    x = s[:, None] * ex[None, :] + lift
    frame = np.stack([ey, n, ex], axis=1)  # columns d1 (across), d2 (normal), d3 (axis)
    q = rot.from_matrix(frame)
    y = np.zeros((N + 1, p.width))
    y[:, X] = x
    y[:, Q] = q
    return to_scaled(jnp.asarray(y), p)


def _unit_scales(p: RodParams) -> jax.Array:
    """Per-column factor: SI value = scaled value * factor."""
    L, T = p.x_scale, p.t_scale
    cols = [L] * 3 + [L / T] * 3 + [1.0] * 4 + [1.0 / T] * 3
    if p.has_lag:
        cols += [1.0 / L, 1.0 / L, 1.0]
    return jnp.stack([jnp.asarray(c, dtype=jnp.float64) for c in cols])


def to_scaled(y, p):
    return y / _unit_scales(p)


def to_si(y, p):
    return y * _unit_scales(p)


# --------------------------------------------------------------------------- mechanics
def eigenstrain_field(t, R, p: RodParams):
    """Stimulus field per element: (mean axial eps* (N,), kappa* body (N,3))."""
    if p.n_sources == 0:
        return jnp.zeros(p.n), jnp.zeros((p.n, 3))
    mean, a = section_eigenstrain(R, t, p.sources(), p.src_lit, p.table(), p.radius, jnp)
    # angular eigen-strain e3 x a turns the axis toward a (the centre of curvature)
    kstar = jnp.stack([-a[:, 1], a[:, 0], jnp.zeros(p.n)], axis=-1)
    return mean, kstar


def section_law(t, R, p: RodParams):
    """The stimulus's action on each element: (mean axial eps* (N,), kappa* body (N,3),
    stiff), stiff None for the linear law (S, B fixed) or, for the finite law, the
    stretch stiffness (N,) (N) and bending stiffness (N, 2, 2) (N m^2) of each element
    under the current field."""
    if not p.finite_law:
        mean, kstar = eigenstrain_field(t, R, p)
        return mean, kstar, None
    mean, kstar, axial, bending = finite_section(R, t, p.sources(), p.src_lit, p.radius,
                                                 p.nu_s, p.rule(), jnp)
    return mean, kstar, (p.youngs * axial, p.youngs * bending)


def contact_radius(mean_eps, p: RodParams):
    """Each element's radius (N,) (m) for the ground contact: R, or with section
    swelling R (1 - nu_s <eps*>), the section's mean transverse eigenstretch (the
    transverse part -nu_s eps* of the eigenstrain tensor, averaged over the disk)."""
    if not p.swelling:
        return None
    return p.radius * eigenstretch(mean_eps, p.nu_s)[1]  # lambda_t of <eps*>


def section_stresses(sig, kap, stiff, p: RodParams):
    """The stress resultants (n (N,3), m (N-1,3), body) of strain measures (sig, kap) of
    the shapes of `strains`: S sig and B kap, or with the finite law's stiff the
    element's stretch and bending stiffness (the bending averaged to the interior
    nodes where kappa lives); shear and twist are linear in both."""
    if stiff is None:
        return p.S * sig, p.B * kap
    axial, bending = stiff
    n = jnp.concatenate([p.S[:2] * sig[:, :2], (axial * sig[:, 2])[:, None]], axis=-1)
    b_node = 0.5 * (bending[:-1] + bending[1:])
    m = jnp.concatenate([jnp.einsum("nab,nb->na", b_node, kap[:, :2]),
                         p.B[2] * kap[:, 2:]], axis=-1)
    return n, m


def lagged_eigenstrain(y, p: RodParams):
    """The material's own eigenstrain (response time tau_r), from the SI state y:
    (mean axial eps* (N,), kappa* body (N,3))."""
    lag = y[:p.n, LAG]
    return lag[:, 2], jnp.stack([lag[:, 0], lag[:, 1], jnp.zeros(p.n)], axis=-1)


def elastic_strains(sig, kap, mean_eps, kstar):
    """The strains measured from the eigenstrain, (sigma - sigma*, kappa - kappa*): the
    mean axial eps* acts on the stretch, the element eigen-curvatures (N,3) are averaged
    to the interior nodes where kappa lives (N-1,3)."""
    return sig.at[:, 2].add(-mean_eps), kap - 0.5 * (kstar[:-1] + kstar[1:])


def lagged_couple(m, w, p: RodParams):
    """The elastic couples m (N-1,3) at the interior nodes turned about the rod's axis
    by atan(omega tau_e), omega each node's spin (the mean of its elements' body
    omega_3, w (N,3)): the couple of a section whose stress pattern trails the material
    turning through the lit pattern by the time tau_e (`rod_model.elastic_lag`); m
    itself where tau_e = 0."""
    if not p.has_elastic_lag:
        return m
    phi = jnp.arctan(0.5 * (w[:-1, 2] + w[1:, 2]) * p.elastic_lag)
    c, s = jnp.cos(phi), jnp.sin(phi)
    return jnp.stack([c * m[:, 0] - s * m[:, 1], s * m[:, 0] + c * m[:, 1], m[:, 2]], axis=-1)


def elastic_resultants(sig_e, kap_e, w, stiff, p: RodParams):
    """The elastic stress resultants (n (N,3), m (N-1,3), body) of the strains measured
    from the eigenstrain: the section law's, with the factor g_b on the bending couple
    and its lag (`lagged_couple`; w (N,3) body angular velocities)."""
    n, m = section_stresses(sig_e, p.elastic_kappa * kap_e, stiff, p)
    return n, lagged_couple(m, w, p)


class StrainMap(NamedTuple):
    """The strains of a configuration and what their variation needs (`strain_map`):
    frames R (N,3,3), body edge vectors eps = R^T e (N,3), the frames' relative
    rotations R_j^T R_{j+1} (N-1,3,3) and their rotation vectors theta (N-1,3), with
    the strains sigma (N,3) and kappa (N-1,3) of `strains`."""

    R: jax.Array
    eps: jax.Array
    R_rel: jax.Array
    theta: jax.Array
    sigma: jax.Array
    kappa: jax.Array


def strain_map(x, q, p: RodParams) -> StrainMap:
    """The strains of nodes x (N+1,3) and unit quaternions q (N,4), sigma = R^T e - e3
    and kappa = log(q_j* q_j+1) / l0 (the module doc), with the parts of their
    derivative (`strain_tangent`, `strain_cotangent`)."""
    R = rot.to_matrix(q)
    eps = jnp.einsum("nij,ni->nj", R, (x[1:] - x[:-1]) / p.l0)
    theta = rot.log(rot.multiply(rot.conjugate(q[:-1]), q[1:]))
    R_rel = jnp.einsum("nki,nkj->nij", R[:-1], R[1:])
    return StrainMap(R, eps, R_rel, theta, eps - jnp.array([0.0, 0.0, 1.0]), theta / p.l0)


def strains(x, q, phi, p: RodParams):
    """(sigma (N,3), kappa (N-1,3)) of nodes x (N+1,3) and frames q (N,4) varied by the
    body rotation vectors phi (N,3) (phi = 0: the configuration itself), the strains of
    `strain_map`: the variational form whose JAX derivatives the written-out ones are
    held to."""
    g = strain_map(x, rot.multiply(q, rot.small_rotation(phi)), p)
    return g.sigma, g.kappa


def _inverse_right_jacobian(theta, u, transpose: bool = False):
    """J_r(theta)^-1 u (or its transpose), the map from a body rotation increment delta
    of exp(theta) to the increment of log(exp(theta) exp(delta)): u + 1/2 theta x u +
    c (theta x (theta x u)), c = 1/|theta|^2 - cot(|theta|/2) / (2 |theta|) (the
    transpose flips the middle term's sign); theta, u (n,3)."""
    t2 = jnp.sum(theta**2, axis=-1, keepdims=True)
    small = t2 < 1e-6
    tt = jnp.sqrt(jnp.where(small, 1.0, t2))  # the unselected branch stays finite
    # series of c below |theta| = 1e-3 (its next term is theta^4 / 30240)
    c = jnp.where(small, 1.0 / 12.0 + t2 / 720.0,
                  1.0 / jnp.where(small, 1.0, t2) - 0.5 / (tt * jnp.tan(0.5 * tt)))
    half = -0.5 if transpose else 0.5
    tu = jnp.cross(theta, u)
    return u + half * tu + c * jnp.cross(theta, tu)


def strain_tangent(g: StrainMap, dx, dphi, p: RodParams):
    """The strains' variation (dsigma (N,3), dkappa (N-1,3)) under node displacements
    dx (N+1,3) and body rotations dphi (N,3) of the frames (R -> R exp([dphi]x)):
    dsigma_i = R_i^T (dx_{i+1} - dx_i) / l0 + eps_i x dphi_i and
    dkappa_j = J_r(theta_j)^-1 (dphi_{j+1} - R_rel,j^T dphi_j) / l0. With (dx, dphi) =
    (v, omega) it is the strain rate."""
    dsig = jnp.einsum("nij,ni->nj", g.R, (dx[1:] - dx[:-1]) / p.l0) + jnp.cross(g.eps, dphi)
    turned = jnp.einsum("nij,ni->nj", g.R_rel, dphi[:-1])  # R_rel^T dphi_j
    return dsig, _inverse_right_jacobian(g.theta, dphi[1:] - turned) / p.l0


def strain_cotangent(g: StrainMap, n, m, p: RodParams):
    """The transpose of `strain_tangent`: the generalized forces (on dx (N+1,3), on
    dphi (N,3)) of stress-like weights n (N,3) on dsigma and m (N-1,3) on dkappa, so
    that n . dsigma + m . dkappa = gx . dx + gphi . dphi."""
    Rn = jnp.einsum("nij,nj->ni", g.R, n) / p.l0
    zero = jnp.zeros((1, 3))
    gx = jnp.concatenate([zero, Rn]) - jnp.concatenate([Rn, zero])
    mu = _inverse_right_jacobian(g.theta, m, transpose=True) / p.l0
    gphi = jnp.cross(n, g.eps) + jnp.concatenate([zero, mu]) \
        - jnp.concatenate([jnp.einsum("nij,nj->ni", g.R_rel, mu), zero])
    return gx, gphi


def internal_loads(x, v, q, w, mean_eps, kstar, p: RodParams, stiff=None):
    """Elastic + viscous nodal forces (N+1,3) lab and element couples (N,3) body
    (stiff: see `section_law`): the virtual work -(d strain / d config)^T l0 (n, m) of
    the stresses, with the strain rates from the same map (`strain_tangent`,
    `strain_cotangent`, written out: 2.7x fewer floating-point operations than a JVP
    and a VJP of `strains`, 67 against 182 kflop at 50 elements, and their products,
    which the implicit integrators' Jacobians are made of, 1.6 against 3.3 Mflop)."""
    g = strain_map(x, q, p)
    if p.has_damping:
        dsig, dkap = strain_tangent(g, v, w, p)
    else:
        dsig, dkap = jnp.zeros_like(g.sigma), jnp.zeros_like(g.kappa)
    sig_e, kap_e = elastic_strains(g.sigma, g.kappa, mean_eps, kstar)
    if p.has_elastic_lag:  # the lag turns the elastic couple alone
        n_el, m_el = elastic_resultants(sig_e, kap_e, w, stiff, p)
        n_v, m_v = section_stresses(p.beta * dsig, p.beta_kappa * dkap, stiff, p)
        n_stress, m_stress = n_el + n_v, m_el + m_v
    else:  # one call: the section law is linear in the strains at given stiffness
        n_stress, m_stress = section_stresses(
            sig_e + p.beta * dsig, p.elastic_kappa * kap_e + p.beta_kappa * dkap, stiff, p)
    gx, gphi = strain_cotangent(g, p.l0 * n_stress, p.l0 * m_stress, p)
    return -gx, -gphi


def push_acceleration(t, p: RodParams):
    if p.n_push == 0:
        return jnp.zeros(3)
    on = (t >= p.push_start) & (t < p.push_end)
    return jnp.sum(jnp.where(on[:, None], p.push_accel, 0.0), axis=0)


def quaternion_rate(q, w, restore_rate):
    """dq/dt = q (x) (0, omega) / 2 for body angular velocities w (n, 3), with a term
    that restores |q| = 1 at ``restore_rate`` (1/s, or 1 per unit of scaled time)."""
    dq = 0.5 * rot.multiply(q, jnp.concatenate([jnp.zeros(q.shape[:-1] + (1,)), w], axis=-1))
    return dq + (1.0 - jnp.sum(q**2, axis=-1, keepdims=True)) * q * restore_rate


# the state's kinematic columns (positions and quaternions), whose rates depend only on
# their own row: what the integrator's reduced Newton solve eliminates
KINEMATIC_COLUMNS = tuple(range(X.start, X.stop)) + tuple(range(Q.start, Q.stop))


def kinematic_rates(y_s):
    """The rates of `KINEMATIC_COLUMNS` in scaled units, (N+1, 7) from the scaled state
    (N+1, W): dx/dt = v and the elements' quaternion rates (the last row has no element,
    so its quaternion rate is 0). The same as those rows of `vector_field`."""
    dq = quaternion_rate(y_s[:-1, Q], y_s[:-1, W], 1.0)
    return jnp.concatenate([y_s[:, V], jnp.concatenate([dq, jnp.zeros((1, 4))])], axis=-1)


def spin_generator(y_s, p: RodParams):
    """The tangent (N+1, W), scaled units, at the scaled state y_s of the rod model's
    symmetry of the spin phase: every section turned by the same angle delta about its
    own axis, q -> q (x) (cos delta/2, 0, 0, sin delta/2), and the body-frame vectors
    with it, w -> Rz(-delta) w (and the lagged eigen-curvature). Linear in y_s.

    Why it is a symmetry: the sections are disks of an isotropic material, and the
    stimulus, the contact and the loads are all functions of the current configuration,
    so the strains (relative rotations, conjugated by Rz(delta)) and the stresses turn
    together and every lab-frame rate is unchanged (tests/test_rod_physics.py checks
    Df(y) g(y) = g(f(y))). So an error along it moves the spin phase alone, which no
    output depends on; `rodmodel.integrate` leaves it out of the step error. Physics
    that broke it (a section that is not a disk, a pattern fixed in the material) would
    have to drop it."""
    N = p.n
    g = jnp.zeros_like(y_s)
    e3 = jnp.array([0.0, 0.0, 0.0, 0.5])
    g = g.at[:N, Q].set(rot.multiply(y_s[:N, Q], jnp.broadcast_to(e3, (N, 4))))
    turn = lambda a: jnp.stack([a[:, 1], -a[:, 0], jnp.zeros_like(a[:, 0])], axis=-1)  # noqa: E731
    g = g.at[:N, W].set(turn(y_s[:N, W]))
    if p.has_lag:
        g = g.at[:N, LAG].set(turn(y_s[:N, LAG]))
    return g


def vector_field(t_s, y_s, p: RodParams):
    """d(state)/dt in scaled units (diffrax signature f(t, y, args))."""
    t = t_s * p.t_scale
    y = to_si(y_s, p)
    N = p.n
    x, v = y[:, X], y[:, V]
    q_raw, w = y[:N, Q], y[:N, W]
    qn = rot.normalize(q_raw)
    R = rot.to_matrix(qn)

    mean_f, kstar_f, stiff = section_law(t, R, p)
    mean, kstar = lagged_eigenstrain(y, p) if p.has_lag else (mean_f, kstar_f)

    force, couple = internal_loads(x, v, qn, w, mean, kstar, p, stiff)
    force = force + p.node_mass[:, None] * (p.gravity + push_acceleration(t, p))
    if p.has_ground:
        fc, cc = ground_contact(x, v, R, w, p, contact_radius(mean, p))
        force = force + fc
        couple = couple + cc
    J = p.body_inertia
    dv = force / p.node_mass[:, None]
    dw = (couple - jnp.cross(w, J * w)) / J
    dq = quaternion_rate(q_raw, w, 1.0 / p.t_scale)

    dy = jnp.zeros_like(y)
    dy = dy.at[:, X].set(v).at[:, V].set(dv).at[:N, Q].set(dq).at[:N, W].set(dw)
    if p.has_lag:
        target = jnp.stack([kstar_f[:, 0], kstar_f[:, 1], mean_f], axis=-1)
        dy = dy.at[:N, LAG].set((target - y[:N, LAG]) / p.tau_r)
    return to_scaled(dy, p) * p.t_scale


# --------------------------------------------------------------------------- diagnostics
def _elastic_energy(sig_e, kap_e, stiff, p: RodParams):
    n, m = section_stresses(sig_e, p.elastic_kappa * kap_e, stiff, p)
    return 0.5 * p.l0 * (jnp.sum(n * sig_e) + jnp.sum(m * kap_e))


def strain_rates(y, p: RodParams):
    """Unit quaternions (N, 4), strains (sigma (N,3), kappa (N-1,3)) and their rates
    (1/s, 1/(m s)) of an SI state y (N+1, W): `strain_map` and its tangent along
    (v, omega)."""
    qn = rot.normalize(y[:p.n, Q])
    g = strain_map(y[:, X], qn, p)
    return qn, (g.sigma, g.kappa), strain_tangent(g, y[:, V], y[:p.n, W], p)


def viscous_power(dsig, dkap, stiff, p: RodParams):
    """Kelvin-Voigt dissipation (W) of the strain rates (dsig (N,3), dkap (N-1,3), the
    shapes of `strains`): its stretch and shear part per element (N,) and its bending
    and twist part per interior node (N-1,), (n . dsigma + m . dkappa) l0 with the
    section's viscous resultants n of beta dsigma and m of beta diag(f_b, f_b, 1) dkappa
    (each >= 0)."""
    n, m = section_stresses(p.beta * dsig, p.beta_kappa * dkap, stiff, p)
    return p.l0 * jnp.sum(n * dsig, axis=-1), p.l0 * jnp.sum(m * dkap, axis=-1)


def section_resultants(t, y_s, p: RodParams):
    """The stress resultants of the section law at one state, in the material frames:
    elastic n (N,3) (N) and m (N-1,3) (N m), S (sigma - sigma*) and B (kappa - kappa*),
    and viscous, beta S dsigma/dt and beta B diag(f_b, f_b, 1) dkappa/dt (with the
    finite law its stiffness); m at the interior nodes where kappa lives."""
    y = to_si(y_s, p)
    qn, (sig, kap), (dsig, dkap) = strain_rates(y, p)
    mean, kstar, stiff = section_law(t, rot.to_matrix(qn), p)
    if p.has_lag:
        mean, kstar = lagged_eigenstrain(y, p)
    n_el, m_el = elastic_resultants(*elastic_strains(sig, kap, mean, kstar), y[:p.n, W],
                                    stiff, p)
    n_v, m_v = section_stresses(p.beta * dsig, p.beta_kappa * dkap, stiff, p)
    return dict(n_elastic=n_el, m_elastic=m_el, n_viscous=n_v, m_viscous=m_v)


def budget(t, y_s, p: RodParams):
    """Where the mechanical energy comes from and goes, at one state: the powers (W)

    stimulus  power of the elastic stresses on the rate of the eigenstrain field,
              -(n_el . d sigma*/dt + m_el . d kappa*/dt) l0 summed: the drive (the field
              moves through the material as the rod turns, or changes on its schedule),
              with an elastic lag also the turned couple's, -(m_lagged - m_el) . dkappa/dt l0;
    viscous   Kelvin–Voigt dissipation, beta (dsigma S dsigma + dkappa B F_b dkappa) l0 >= 0;
    contact   power of the ground's forces and couples (penalty, contact damping and
              friction; negative: friction and impact losses);
    push      power of the pushes;
    and the energies (J) they change:
    kinetic   of the nodes' velocities and the elements' spins;
    elastic   w.r.t. the material's (acting; with a lag, the lagged) eigenstrain at t;
    gravitational.
    d/dt (kinetic + elastic + gravitational) = stimulus - viscous + contact + push.
    The elastic energy is the one the stimulus power differentiates (one section law
    evaluation for both).
    """
    y = to_si(y_s, p)
    N = p.n
    x, v, w = y[:, X], y[:, V], y[:N, W]
    zero = jnp.zeros((N, 3))
    qn, (sig, kap), (dsig, dkap) = strain_rates(y, p)

    if p.has_lag:  # the material's lagged eigenstrain is a state with its own rate
        mean, kstar = lagged_eigenstrain(y, p)
        mean_f, kstar_f, stiff = section_law(t, rot.to_matrix(qn), p)  # linear: stiff None
        dmean = (mean_f - mean) / p.tau_r
        dkstar = (kstar_f - kstar).at[:, 2].set(0.0) / p.tau_r
        # the elastic stresses against the rate of the eigenstrain, in the same layout
        sig_e, kap_e = elastic_strains(sig, kap, mean, kstar)
        rate_sig, rate_kap = elastic_strains(jnp.zeros_like(sig), jnp.zeros_like(kap),
                                             dmean, dkstar)
        stimulus = p.l0 * (jnp.sum(p.S * sig_e * rate_sig)
                           + jnp.sum(p.B * p.elastic_kappa * kap_e * rate_kap))
        elastic = _elastic_energy(sig_e, kap_e, stiff, p)
    else:
        # the field moves with time (schedule) and through the turning material: its
        # power is the elastic energy's rate at fixed strains (with the finite law the
        # stiffness it changes is part of it)
        def field_energy(tt, phi):
            mean, kstar, stiff = section_law(
                tt, rot.to_matrix(rot.multiply(qn, rot.small_rotation(phi))), p)
            return _elastic_energy(*elastic_strains(sig, kap, mean, kstar), stiff, p), (
                stiff, mean, kstar)

        elastic, stimulus, (stiff, mean, kstar) = jax.jvp(
            field_energy, (t, zero), (jnp.ones_like(t), w), has_aux=True)
    if p.has_elastic_lag:
        # the lag's turn of the elastic couple is not from the elastic energy: its power
        # on the motion, -(m_lagged - m) . dkappa/dt l0, is drive like the field's
        sig_e, kap_e = elastic_strains(sig, kap, mean, kstar)
        m_el = section_stresses(sig_e, p.elastic_kappa * kap_e, stiff, p)[1]
        stimulus = stimulus - p.l0 * jnp.sum((lagged_couple(m_el, w, p) - m_el) * dkap)
    viscous = sum(jnp.sum(part) for part in viscous_power(dsig, dkap, stiff, p)) \
        if p.has_damping else jnp.zeros(())
    contact = jnp.zeros(())
    if p.has_ground:
        # with section swelling the radius follows the acting mean eigenstrain; the work
        # of its rate (zero in steady rolling, where the field is steady under each
        # section) is not in this budget
        fc, cc = ground_contact(x, v, rot.to_matrix(qn), w, p, contact_radius(mean, p))
        contact = jnp.sum(fc * v) + jnp.sum(cc * w)
    push = jnp.sum(p.node_mass * (v @ push_acceleration(t, p)))
    kinetic = 0.5 * (jnp.sum(p.node_mass * jnp.sum(v**2, -1))
                     + jnp.sum(p.body_inertia * w**2))
    gravitational = -jnp.sum(p.node_mass * (x @ p.gravity))
    return dict(stimulus=stimulus, viscous=viscous, contact=contact, push=push,
                kinetic=kinetic, elastic=elastic, gravitational=gravitational)


POWER_KEYS = ("stimulus", "viscous", "contact", "push")
ENERGY_KEYS = ("kinetic", "elastic", "gravitational")


def ground_load(t, y, p: RodParams):
    """(N+1,) the ground's normal load on each node's patch (N) of an SI state y
    (N+1, W) at time t (s); zeros where the scene has no ground. Where the rod stands
    (`measures.feet`)."""
    if not p.has_ground:
        return jnp.zeros(p.n + 1)
    qn = rot.normalize(y[:p.n, Q])
    R = rot.to_matrix(qn)
    radius = None  # the section law only where the sections swell: a shorter compile
    if p.swelling:
        mean = lagged_eigenstrain(y, p)[0] if p.has_lag else section_law(t, R, p)[0]
        radius = contact_radius(mean, p)
    fc, _ = ground_contact(y[:, X], y[:, V], R, y[:p.n, W], p, radius)
    return fc @ p.normal


def budget_record(t_s, y_s, p: RodParams):
    """`budget` of one state as a (7,) vector in the order POWER_KEYS + ENERGY_KEYS
    (W, J), at scaled time t_s (the integrator's step records)."""
    b = budget(t_s * p.t_scale, y_s, p)
    return jnp.stack([b[k] for k in POWER_KEYS + ENERGY_KEYS])


def budget_of_records(t, values) -> dict:
    """The dict of `budget_record` rows: "t" (m,) and one (m,) array per key of
    POWER_KEYS + ENERGY_KEYS from values (m, 7)."""
    return dict(t=t, **{k: values[:, i] for i, k in enumerate(POWER_KEYS + ENERGY_KEYS)})
