"""Reproduce the numbers quoted for fem3d: ``python -m fem3d.benchmarks``.

* locking table: tip deflection of the clamped 13 mm x 0.29 mm rod under
  gravity over beam theory (Euler-Bernoulli + Timoshenko shear, with the
  discrete polygonal section's A and I), for the element variants and mesh
  aspect ratios;
* timing: residual + tangent assembly and linear solve on a 4,968-hex mesh.
"""
from __future__ import annotations

import math
import time

import numpy as np

from . import kernels as kn
from .mesh import MeshResolution, cylinder_mesh
from .static import ElasticModel, clamped_dofs, linear_solve

L, R, E, RHO, G = 13e-3, 0.29e-3, 10e6, 1100.0, 9.81


def cantilever_ratio(resolution, nu: float, fbar: bool = True) -> float:
    """FE tip deflection / beam theory for the clamped rod under gravity."""
    mesh = cylinder_mesh(L, R, resolution)
    model = ElasticModel(mesh, kn.material(E, nu), fbar=fbar)
    sol = model.solve(clamped_dofs(mesh, "left"), kn.gravity_load(mesh, RHO, [0, 0, -G]))
    tip = np.unique(mesh.facets[:, mesh.boundaries["right"]])
    w = -sol.u[3 * tip + 2].mean()
    g = model.geometry_np
    A = g.wdet.sum() / L
    I = (g.wdet * g.xq[..., 2] ** 2).sum() / L
    q = RHO * G * A
    kappa = 6 * (1 + nu) / (7 + 6 * nu)
    return w / (q * L**4 / (8 * E * I) + q * L**2 / (2 * kappa * E / (2 * (1 + nu)) * A))


def locking_table(aspects=(8, 4, 2), n_arounds=(16, 24)):
    rows = []
    for fbar in (True, False):
        for nu in (0.3, 0.49):
            for na in n_arounds:
                h = 2 * math.pi * R / na
                ratios = [cantilever_ratio(MeshResolution(na, na // 8, int(round(L / (a * h)))),
                                           nu, fbar) for a in aspects]
                rows.append((fbar, nu, na, ratios))
                print(f"fbar={fbar!s:5} nu={nu:4} n_around={na:3} "
                      + " ".join(f"aspect {a}: {r:.4f}" for a, r in zip(aspects, ratios)),
                      flush=True)
    return rows


def timing(resolution=MeshResolution(24, 3, 46)):
    mesh = cylinder_mesh(L, R, resolution)
    model = ElasticModel(mesh, kn.material(E, 0.3))
    u, st = model.zero_state()
    f = kn.gravity_load(mesh, RHO, [0, 0, -G])
    fixed = clamped_dofs(mesh)
    free = np.setdiff1d(np.arange(model.ndof), fixed)
    times = []
    for i in range(4):
        t0 = time.perf_counter()
        Rv, K, st = model.assemble(u, st)
        times.append(time.perf_counter() - t0)
        if i == 0:
            u = u.copy()
            u[free] -= linear_solve(K[free][:, free], (Rv - f)[free])
    Kff = K[free][:, free]
    t0 = time.perf_counter()
    linear_solve(Kff, np.ones(free.size))
    t_solve = time.perf_counter() - t0
    print(f"{mesh.nelements} hex, {model.ndof} dofs, nnz {model.pattern.nnz}: assembly "
          f"first (compile) {times[0]:.2f} s, then {', '.join(f'{t:.2f}' for t in times[1:])} s;"
          f" linear solve {t_solve:.2f} s")
    return times, t_solve


if __name__ == "__main__":
    timing()
    locking_table()
