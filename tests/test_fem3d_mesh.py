"""O-grid cylinder mesh: geometry, quality, presets, boundaries."""
import math

import numpy as np
import pytest
import skfem

from fem3d.mesh import (MeshResolution, cylinder_mesh, element_quality, lateral_facets,
                        polygon_bump, polygon_section, reference_normals, resolve_mesh)

L, R = 13e-3, 0.29e-3


def _volume(mesh):
    return skfem.Basis(mesh, skfem.ElementHex1(), intorder=2).dx.sum()


@pytest.mark.parametrize("n", [8, 16, 32, 64])
def test_volume_is_polygon_prism_and_converges(n):
    mesh = cylinder_mesh(L, R, MeshResolution(n, max(1, n // 8), 4))
    polygon = 0.5 * n * R * R * math.sin(2 * math.pi / n) * L
    assert _volume(mesh) == pytest.approx(polygon, rel=1e-12)
    # O(1/n^2) convergence to pi R^2 L
    assert abs(_volume(mesh) / (math.pi * R * R * L) - 1) < 7.0 / n**2


def test_counts_boundaries_and_orientation():
    res = MeshResolution(24, 3, 10)
    mesh = cylinder_mesh(L, R, res)
    per_layer = 6 * 6 + 24 * 3
    assert mesh.nelements == res.n_elements == per_layer * 10
    assert len(lateral_facets(mesh)) == 24 * 10
    assert len(mesh.boundaries["left"]) == len(mesh.boundaries["right"]) == per_layer
    b = skfem.Basis(mesh, skfem.ElementHex1(), intorder=2)
    det = b.mapping.detDF(b.X)
    assert np.all(det < 0)  # same orientation as MeshHex.init_tensor (FINDINGS)
    ref = skfem.Basis(skfem.MeshHex.init_tensor(*(np.linspace(0, 1, 3),) * 3),
                      skfem.ElementHex1(), intorder=2)
    assert np.all(ref.mapping.detDF(ref.X) < 0)
    assert mesh.p[0].min() == pytest.approx(-L / 2) and mesh.p[0].max() == pytest.approx(L / 2)
    assert np.hypot(mesh.p[1], mesh.p[2]).max() == pytest.approx(R, rel=1e-12)
    # a node on the axis in every section (n_around multiple of 8)
    assert np.sum(np.hypot(mesh.p[1], mesh.p[2]) < 1e-12 * R) == 11


@pytest.mark.parametrize("preset", ["coarse", "medium", "fine"])
def test_quality_bounds(preset):
    res = resolve_mesh(preset, L, R)
    mesh = cylinder_mesh(L, R, res)
    sj, aspect = element_quality(mesh)
    assert sj.min() > 0.8
    h = 2 * math.pi * R / res.n_around
    target = {"coarse": 4.0, "medium": 3.0, "fine": 2.0}[preset]
    assert L / res.n_along / h == pytest.approx(target, rel=0.1)
    # longest (axial) over shortest (radial) edge: about 2 x the nominal aspect
    assert aspect.max() < 2.2 * target


def test_scaled_jacobian_of_a_cube_is_one():
    cube = skfem.MeshHex.init_tensor(np.linspace(0, 1, 2), np.linspace(0, 2, 2),
                                     np.linspace(0, 1, 2))
    sj, aspect = element_quality(cube)
    assert sj[0] == pytest.approx(1.0) and aspect[0] == pytest.approx(2.0)


def test_resolution_errors_name_the_field():
    for bad, field in [(MeshResolution(12, 2, 5), "n_around"), (MeshResolution(0, 2, 5), "n_around"),
                       (MeshResolution(16, 0, 5), "n_radial"), (MeshResolution(16, 2, 0), "n_along")]:
        with pytest.raises(ValueError, match=field):
            bad.validate()
        with pytest.raises(ValueError, match=field):
            cylinder_mesh(L, R, bad)
    with pytest.raises(ValueError, match="preset"):
        resolve_mesh("huge", L, R)


def test_explicit_resolution_string():
    """`--mesh 16x1x14` / fem3d.mesh = "16x1x14": around x rings x layers, checked the
    same way as a MeshResolution."""
    assert resolve_mesh("16x1x14", L, R) == MeshResolution(16, 1, 14)
    assert cylinder_mesh(L, R, "8x1x3").nelements == MeshResolution(8, 1, 3).n_elements
    with pytest.raises(ValueError, match="n_around"):
        resolve_mesh("12x1x14", L, R)
    with pytest.raises(ValueError, match="AROUNDxRINGSxLAYERS"):
        resolve_mesh("16x1", L, R)


def test_polygon_bump():
    assert polygon_bump(R, 24) == pytest.approx(2.47e-6, rel=1e-2)  # FINDINGS: 2.5 um
    assert polygon_bump(R, 48) == pytest.approx(0.62e-6, rel=1e-2)


def test_reference_normals_are_radial_and_outward():
    mesh = cylinder_mesh(L, R, MeshResolution(16, 2, 6))
    f = lateral_facets(mesh)
    n = reference_normals(mesh, f)
    assert np.allclose(np.linalg.norm(n, axis=0), 1.0) and np.allclose(n[0], 0.0)
    c = mesh.p[:, mesh.facets[:, f]].mean(axis=1)
    assert np.allclose(np.hypot(c[1], c[2]), R * math.cos(math.pi / 16), rtol=1e-12)
    assert np.all(np.sum(n[1:] * c[1:], axis=0) > 0)
    # the flat facet's own normal equals the radial direction
    p = mesh.p[:, mesh.facets[:, f]]  # (3, 4, nf)
    fn = np.cross((p[:, 1] - p[:, 0]).T, (p[:, 2] - p[:, 0]).T).T
    fn /= np.linalg.norm(fn, axis=0)
    assert np.allclose(np.abs(np.sum(fn * n, axis=0)), 1.0, atol=1e-12)


def test_interpolation_matrix_is_exact_for_affine_fields_and_converges():
    """Coarse -> medium transfer (fem3d.simulate.transfer_state's interpolation):
    an affine field (a rigid motion, a uniform strain) arrives exactly, also at the
    medium boundary nodes that lie outside the coarse polygon; a smooth field's
    error falls as the source mesh is refined."""
    from fem3d.mesh import cylinder_mesh, interpolation_matrix

    L, R = 13e-3, 0.29e-3
    coarse, medium, fine = (cylinder_mesh(L, R, m) for m in ("coarse", "medium", "fine"))
    r_facet = R * np.cos(np.pi / 16)
    r = np.hypot(medium.p[1], medium.p[2])
    outside = r > r_facet * (1 + 1e-6)  # between the coarse 16-gon's vertices
    assert outside.sum() > 100
    P = interpolation_matrix(coarse, medium.p)
    assert np.allclose(P.sum(axis=1), 1.0, atol=1e-12)
    rng = np.random.default_rng(3)
    A, c = rng.normal(size=(3, 3)), rng.normal(size=3) * R
    exact = (A @ medium.p).T + c
    got = P @ ((A @ coarse.p).T + c)
    assert np.abs(got - exact).max() < 1e-12 * np.abs(exact).max()

    def smooth(p):  # a bend and a section warp, of unit size
        return np.stack([np.sin(3 * p[0] / L), p[1] * p[0] / (R * L), np.cos(2 * p[2] / R)], 1)

    err = [np.abs(interpolation_matrix(src, fine.p) @ smooth(src.p) - smooth(fine.p)).max()
           for src in (coarse, medium)]
    assert err[1] < 0.6 * err[0]


@pytest.mark.parametrize("n_around, n_radial", [(16, 1), (24, 3)])
def test_polygon_section_is_the_meshes_section(n_around, n_radial):
    """The closed form against the mesh itself: its volume and its second moment
    about the axis (y^2 + z^2 over the hexes, 2x2x2 Gauss: exact for trilinear
    maps of straight-edged prisms), over those of the cylinder."""
    from skfem import Basis, ElementHex1, Functional

    L = 4 * R
    mesh = cylinder_mesh(L, R, MeshResolution(n_around, n_radial, 2))
    basis = Basis(mesh, ElementHex1(), intorder=3)
    vol = Functional(lambda w: 1.0 + 0.0 * w.x[0]).assemble(basis)
    polar = Functional(lambda w: w.x[1] ** 2 + w.x[2] ** 2).assemble(basis)
    area, inertia = polygon_section(n_around)
    assert vol / (math.pi * R**2 * L) == pytest.approx(area, rel=1e-12)
    assert polar / (0.5 * math.pi * R**4 * L) == pytest.approx(inertia, rel=1e-12)
    assert polygon_section(4096) == pytest.approx((1.0, 1.0), rel=1e-5)
