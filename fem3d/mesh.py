"""Structured O-grid ("butterfly") hexahedral mesh of a straight cylinder.

Geometry (SI units, metres): the rod axis is the lab x axis, x in [-L/2, L/2];
the cross-section is a disk of radius R in the y-z plane centred on the axis.

Section topology: a square core of m x m quadrilaterals (m = n_around / 4),
slightly rounded, surrounded by ``n_radial`` rings of 4m quadrilaterals that
blend from the core boundary to the circle.  The outer nodes sit exactly on the
circle at equally spaced angles, so the lateral surface is a regular polygon of
``n_around`` sides (see :func:`polygon_bump`).  The section is extruded in
``n_along`` uniform layers along x.

Element orientation matches :meth:`skfem.MeshHex.init_tensor`: local vertex k
has corner bits (bx, by, bz) in ``_CORNER_BITS[k]`` in the element's
(axial, first-section, second-section) directions, right-handed.  With
scikit-fem's ElementHex1 (reference vertex 0 at (1, 1, 1)) the mapping's detDF
is therefore negative for every element, exactly as on ``init_tensor`` meshes;
scikit-fem integrates with |detDF|.

Named boundaries on the returned mesh: ``"lateral"`` (the curved surface, for
contact), ``"left"`` (x = -L/2) and ``"right"`` (x = +L/2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np
import skfem

__all__ = [
    "MeshResolution",
    "PRESETS",
    "resolve_mesh",
    "parse_resolution",
    "cylinder_mesh",
    "polygon_bump",
    "polygon_section",
    "element_quality",
    "lateral_facets",
    "reference_normals",
    "section_element_size",
    "resolution_string",
    "interpolation_matrix",
]

# corner bits (axial, s, t) of the local vertices, the order of MeshHex.init_tensor
_CORNER_BITS = np.array(
    [[0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0],
     [0, 1, 1], [1, 0, 1], [1, 1, 0], [1, 1, 1]], dtype=int)


@dataclass(frozen=True)
class MeshResolution:
    """Resolution of the O-grid cylinder mesh.

    Attributes
    ----------
    n_around : int
        Element edges around the circumference; a multiple of 8, >= 8 (so the
        core has an even number of elements per side and a node on the axis).
    n_radial : int
        Element rings between the core and the lateral surface, >= 1.
    n_along : int
        Element layers along the rod axis, >= 1.
    """

    n_around: int
    n_radial: int
    n_along: int

    def validate(self) -> "MeshResolution":
        """Return self, or raise ValueError naming the offending field."""
        for name in ("n_around", "n_radial", "n_along"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise ValueError(f"MeshResolution.{name} must be an int, got {v!r}")
        if self.n_around < 8 or self.n_around % 8:
            raise ValueError(
                f"MeshResolution.n_around must be a multiple of 8 and >= 8, got {self.n_around}")
        if self.n_radial < 1:
            raise ValueError(f"MeshResolution.n_radial must be >= 1, got {self.n_radial}")
        if self.n_along < 1:
            raise ValueError(f"MeshResolution.n_along must be >= 1, got {self.n_along}")
        return self

    @property
    def n_elements(self) -> int:
        m = self.n_around // 4
        return (m * m + self.n_around * self.n_radial) * self.n_along


#: named presets: (n_around, n_radial, target axial aspect = element length along x
#: divided by the element edge along the circumference, 2 pi R / n_around)
PRESETS = {
    "coarse": (16, 2, 4.0),
    "medium": (24, 3, 3.0),
    "fine": (32, 4, 2.0),
}


def section_element_size(radius: float, n_around: int) -> float:
    """Element edge along the circumference, 2 pi R / n_around (m)."""
    return 2.0 * math.pi * radius / n_around


def parse_resolution(spec) -> Optional[MeshResolution]:
    """``"16x1x14"`` (segments around x rings across x layers along) as a
    MeshResolution (not yet validated); None for anything else (a preset name)."""
    if not isinstance(spec, str) or spec.count("x") != 2:
        return None
    parts = spec.split("x")
    if not all(p.strip().isdigit() for p in parts):
        return None
    return MeshResolution(*(int(p) for p in parts))


def resolve_mesh(preset_or_resolution: Union[str, MeshResolution], length: float,
                 radius: float) -> MeshResolution:
    """Turn a preset name (``"coarse"``, ``"medium"``, ``"fine"``) or a
    :class:`MeshResolution` into a validated resolution for a rod of the given
    length and radius (m).  Presets fix ``n_around`` and ``n_radial`` and pick
    ``n_along`` so the axial element length is about ``aspect`` times the
    circumferential edge 2 pi R / n_around."""
    if isinstance(preset_or_resolution, MeshResolution):
        return preset_or_resolution.validate()
    explicit = parse_resolution(preset_or_resolution)
    if explicit is not None:
        return explicit.validate()
    if not (length > 0 and radius > 0):
        raise ValueError(f"length and radius must be > 0, got {length}, {radius}")
    try:
        n_around, n_radial, aspect = PRESETS[preset_or_resolution]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown mesh preset {preset_or_resolution!r}; use one of {sorted(PRESETS)} "
            "or AROUNDxRINGSxLAYERS, e.g. '16x1x14'") from None
    h = section_element_size(radius, n_around)
    n_along = max(1, int(math.ceil(length / (aspect * h) - 1e-9)))
    return MeshResolution(n_around, n_radial, n_along).validate()


def polygon_bump(radius: float, n_around: int) -> float:
    """Height (m) by which the centroid of a regular n_around-gon inscribed in
    the circle of radius R rises when it rolls over a vertex:
    R * (1 - cos(pi / n_around))."""
    return radius * (1.0 - math.cos(math.pi / n_around))


def polygon_section(n_around: int) -> tuple[float, float]:
    """Area and second moment of the O-grid's section, a regular n_around-gon
    inscribed in the circle, over those of the disk: (n / 2 pi) sin(2 pi / n) and
    (n / 6 pi) sin(2 pi / n) (2 + cos(2 pi / n)) (sum of the n triangles from the
    centre; the bilinear quads tile the polygon exactly).  What it does to a result:
    the rod's bending stiffness per weight, E I / (rho g A), is short by the ratio of
    the two, 2.5% / 1.1% / 0.6% at 16 / 24 / 32 around; the light-angle velocity goes
    as (E / rho g)^2.3 (README, "fem3d"), so that alone would put the coarse / medium /
    fine meshes ~6 / 2.6 / 1.5% slow (the hexes' own bending error offsets part of it
    on the coarsest meshes: benchmarks.cantilever_ratio)."""
    a = 2.0 * math.pi / n_around
    area = n_around * math.sin(a) / (2.0 * math.pi)
    inertia = n_around * math.sin(a) * (2.0 + math.cos(a)) / (6.0 * math.pi)
    return area, inertia


def _section(radius: float, n_around: int, n_radial: int, core_fraction: float,
             core_rounding: float):
    """2D quadrilateral O-grid of the disk.

    Returns (p2 (N, 2) node coordinates (y, z) in m, q (nq, 4) quads with
    local order (s0t0, s1t0, s0t1, s1t1) and s x t = +e_x)."""
    m = n_around // 4
    a = core_fraction * radius
    s = np.linspace(-1.0, 1.0, m + 1)
    S, T = np.meshgrid(s, s, indexing="ij")  # S along y (index i), T along z (index j)
    circ_y = S * np.sqrt(1.0 - T**2 / 2.0)
    circ_z = T * np.sqrt(1.0 - S**2 / 2.0)
    cy = a * ((1.0 - core_rounding) * S + core_rounding * circ_y)
    cz = a * ((1.0 - core_rounding) * T + core_rounding * circ_z)
    core_id = np.arange((m + 1) ** 2).reshape(m + 1, m + 1)
    pts = [np.stack([cy.ravel(), cz.ravel()], axis=1)]
    quads = []
    for i in range(m):
        for j in range(m):
            quads.append([core_id[i, j], core_id[i + 1, j], core_id[i, j + 1], core_id[i + 1, j + 1]])
    # counter-clockwise loop of the core boundary, starting at corner (s=1, t=-1)
    loop = ([(m, j) for j in range(m)] + [(m - i, m) for i in range(m)]
            + [(0, m - j) for j in range(m)] + [(i, 0) for i in range(m)])
    loop_ids = np.array([core_id[i, j] for i, j in loop])
    inner = pts[0][loop_ids]
    theta = -math.pi / 4 + 2.0 * math.pi * np.arange(n_around) / n_around
    outer = radius * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    ring_ids = [loop_ids]
    nxt = (m + 1) ** 2
    for r in range(1, n_radial + 1):
        f = r / n_radial
        pts.append((1.0 - f) * inner + f * outer)
        ring_ids.append(np.arange(nxt, nxt + n_around))
        nxt += n_around
    for r in range(n_radial):
        a0, a1 = ring_ids[r], ring_ids[r + 1]
        for k in range(n_around):
            k1 = (k + 1) % n_around
            # s = radial (outward), t = counter-clockwise tangent
            quads.append([a0[k], a1[k], a0[k1], a1[k1]])
    return np.concatenate(pts, axis=0), np.array(quads, dtype=np.int64)


def cylinder_mesh(length: float, radius: float,
                  resolution: Union[str, MeshResolution] = "medium",
                  core_fraction: float = 0.5, core_rounding: float = 0.4) -> skfem.MeshHex:
    """Hexahedral O-grid mesh of the cylinder x in [-L/2, L/2], y^2 + z^2 <= R^2.

    Parameters
    ----------
    length, radius : float
        L and R in metres.
    resolution : str or MeshResolution
        Preset name or explicit resolution (see :func:`resolve_mesh`).
    core_fraction : float
        Half-width of the core block as a fraction of R (0 < . < 1).
    core_rounding : float
        0 = square core, 1 = circular core boundary (degenerate corners);
        0.4 balances the core-corner and first-ring angles.

    Returns
    -------
    skfem.MeshHex
        ``p`` (3, n_nodes), ``t`` (8, n_elements); boundaries ``"lateral"``,
        ``"left"``, ``"right"``.  Nodes are numbered section-fastest:
        node = layer * n_section_nodes + section_node.
    """
    res = resolve_mesh(resolution, length, radius)
    if not 0.0 < core_fraction < 1.0:
        raise ValueError(f"core_fraction must be in (0, 1), got {core_fraction}")
    if not 0.0 <= core_rounding < 1.0:
        raise ValueError(f"core_rounding must be in [0, 1), got {core_rounding}")
    p2, q = _section(radius, res.n_around, res.n_radial, core_fraction, core_rounding)
    ns = p2.shape[0]
    xs = np.linspace(-0.5 * length, 0.5 * length, res.n_along + 1)
    p = np.empty((3, ns * (res.n_along + 1)))
    p[0] = np.repeat(xs, ns)
    p[1] = np.tile(p2[:, 0], res.n_along + 1)
    p[2] = np.tile(p2[:, 1], res.n_along + 1)
    layer = np.arange(res.n_along)[:, None] * ns  # (n_along, 1)
    t = np.empty((8, res.n_along, q.shape[0]), dtype=np.int64)
    for k, (bx, bs, bt) in enumerate(_CORNER_BITS):
        t[k] = layer + bx * ns + q[:, bs + 2 * bt][None, :]
    t = t.reshape(8, -1)
    mesh = skfem.MeshHex(p, t.astype(np.int32), sort_t=False)
    rtol = 1e-9 * radius
    r_facet = radius * math.cos(math.pi / res.n_around)
    return mesh.with_boundaries({
        "lateral": lambda x: np.hypot(x[1], x[2]) > r_facet - 1e-6 * radius,
        "left": lambda x: np.abs(x[0] + 0.5 * length) < rtol + 1e-12 * length,
        "right": lambda x: np.abs(x[0] - 0.5 * length) < rtol + 1e-12 * length,
    })


def element_quality(mesh: skfem.MeshHex):
    """Per-element quality of a hexahedral mesh.

    Returns
    -------
    scaled_jacobian : (n_elements,) ndarray
        Minimum over the 8 corners of det[e1, e2, e3] / (|e1| |e2| |e3|), e_d the
        edge from the corner along local direction d (1 = cube, <= 0 = invalid).
    aspect : (n_elements,) ndarray
        Longest over shortest of the 12 edges.
    """
    X = mesh.p.T[mesh.t.T]  # (ne, 8, 3)
    bits = _CORNER_BITS
    index = {tuple(b): k for k, b in enumerate(bits)}
    sj = np.full(X.shape[0], np.inf)
    lengths = []
    for k, b in enumerate(bits):
        cols = []
        for d in range(3):
            b1 = b.copy()
            b1[d] = 1
            b0 = b.copy()
            b0[d] = 0
            e = X[:, index[tuple(b1)]] - X[:, index[tuple(b0)]]
            cols.append(e)
            if b[d] == 0:
                lengths.append(np.linalg.norm(e, axis=1))
        Jm = np.stack(cols, axis=2)
        nrm = np.prod(np.linalg.norm(Jm, axis=1), axis=1)
        sj = np.minimum(sj, np.linalg.det(Jm) / nrm)
    lengths = np.stack(lengths, axis=1)
    return sj, lengths.max(axis=1) / lengths.min(axis=1)


def lateral_facets(mesh: skfem.MeshHex) -> np.ndarray:
    """Indices (n_facets,) of the facets on the lateral (curved) surface."""
    return mesh.boundaries["lateral"]


def section_rim(points: np.ndarray) -> np.ndarray:
    """Indices of a section's lateral (outermost) nodes in order around the axis x,
    from their positions (n, 3) (the first node layer of a cylinder_mesh, or any layer
    in the reference configuration): the section's boundary polygon."""
    off = points - points.mean(axis=0)
    r = np.hypot(off[:, 1], off[:, 2])
    rim = np.where(r > r.max() * (1.0 - 1e-6))[0]
    return rim[np.argsort(np.arctan2(off[rim, 2], off[rim, 1]))]


def reference_normals(mesh: skfem.MeshHex, facets=None) -> np.ndarray:
    """Outward unit normals (3, n_facets) of the lateral facets in the reference
    configuration: the radial direction (0, y, z) / r at the facet centroid
    (equal to the flat facet's normal for the regular polygon section)."""
    facets = lateral_facets(mesh) if facets is None else facets
    c = mesh.p[:, mesh.facets[:, facets]].mean(axis=1)
    n = np.zeros_like(c)
    n[1:] = c[1:] / np.hypot(c[1], c[2])
    return n


def resolution_string(res: MeshResolution) -> str:
    """``"AROUNDxRINGSxLAYERS"``, which :func:`resolve_mesh` reads back."""
    return f"{res.n_around}x{res.n_radial}x{res.n_along}"


def _trilinear_inverse(X_nodes: np.ndarray, x: np.ndarray, iterations: int = 20):
    """Local coordinates xi (3, n) in [0, 1]^3 (not clipped: a point outside its
    element gets the trilinear map's extension) with x = sum_i N_i(xi) X_i,
    by Newton.  X_nodes (n, 8, 3) the elements' vertices, x (3, n) the points."""
    elem = skfem.ElementHex1()
    xi = np.full(x.shape, 0.5)
    for _ in range(iterations):
        N = np.array([elem.lbasis(xi, i)[0] for i in range(8)])       # (8, n)
        dN = np.array([elem.lbasis(xi, i)[1] for i in range(8)])      # (8, 3, n)
        r = x - np.einsum("in,nid->dn", N, X_nodes)
        J = np.einsum("nid,ijn->ndj", X_nodes, dN)                    # (n, 3, 3)
        step = np.linalg.solve(J, r.T[:, :, None])[:, :, 0].T
        xi = xi + step
        if np.max(np.abs(step)) < 1e-13:
            break
    return xi


def interpolation_matrix(source: skfem.MeshHex, points: np.ndarray,
                         candidates: int = 8):
    """Sparse (n_points, n_source_nodes) matrix of trilinear interpolation from the
    nodes of the hex mesh ``source`` to ``points`` (3, n_points), both in the same
    (reference) coordinates, m.

    Each point takes the element it lies in; a point outside the mesh takes the
    element, among the ``candidates`` nearest by centroid, that it is least outside
    of, and that element's trilinear map extended (not clipped).  The extension
    matters for transfers to a finer O-grid, whose boundary nodes lie on the
    circle between the coarser polygon's vertices, outside its facets: fields
    affine in the reference coordinates (a rigid motion, a uniform strain) are
    transferred exactly, inside or out.
    """
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    pts = np.asarray(points, float)
    X = source.p.T[source.t.T]                                        # (ne, 8, 3)
    k = min(candidates, X.shape[0])
    _, near = cKDTree(X.mean(axis=1)).query(pts.T, k=k)
    near = near.reshape(pts.shape[1], k)
    best_e = near[:, 0].copy()
    best_xi = np.zeros_like(pts)
    best_out = np.full(pts.shape[1], np.inf)
    for j in range(k):
        e = near[:, j]
        xi = _trilinear_inverse(X[e], pts)
        outside = np.max(np.maximum(np.maximum(-xi, xi - 1.0), 0.0), axis=0)
        better = outside < best_out - 1e-12
        best_e[better], best_xi[:, better], best_out[better] = e[better], xi[:, better], \
            outside[better]
    elem = skfem.ElementHex1()
    N = np.array([elem.lbasis(best_xi, i)[0] for i in range(8)])      # (8, n)
    rows = np.repeat(np.arange(pts.shape[1]), 8)
    cols = source.t[:, best_e].T.ravel()
    return sp.csr_matrix((N.T.ravel(), (rows, cols)), shape=(pts.shape[1], source.nvertices))
