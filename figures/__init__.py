"""Scripts that regenerate the paper's figures from our models (one module per figure).

    stimroll figures [NAME ...] [--quick] [--out DIR] [--fem3d MESH]
    python -m figures.fig11 [--quick]

Figs. 3-8 are snapshots of a scene (the rod model; with --fem3d MESH the 3D model on
the same scene beside it), Figs. 9-13 velocity curves of the rod model with the stored
3D reference points (validation/reference_3d.toml) marked.
"""

FIGURES = {f"fig{n:02d}": f"figures.fig{n:02d}" for n in range(3, 14)}
#: the snapshot figures, the ones that can run the 3D model (``fem3d=MESH``)
SNAPSHOTS = tuple(f"fig{n:02d}" for n in range(3, 9))


def make(name: str, out, quick: bool = False, fem3d: str | None = None):
    import importlib

    if name not in FIGURES:
        raise KeyError(f"no figure {name!r}; figures: {sorted(FIGURES)}")
    check_fem3d(name, fem3d)
    kw = {"fem3d": fem3d} if name in SNAPSHOTS else {}
    return importlib.import_module(FIGURES[name]).make(out, quick=quick, **kw)


def check_fem3d(name: str, fem3d: str | None) -> None:
    """Refuse a 3D mesh for a figure that takes none, or one the 3D model cannot run on
    that figure's scene (fem3d.simulate.check_supported), before any compute
    (ValueError naming it)."""
    if fem3d is None:
        return
    if name not in SNAPSHOTS:
        raise ValueError(f"--fem3d: {name} is a velocity curve; its 3D points are the stored "
                         "ones (validation/reference_3d.toml). --fem3d runs the 3D model "
                         f"for the snapshot figures {SNAPSHOTS[0]}-{SNAPSHOTS[-1]}")
    import importlib
    import warnings

    from fem3d.mesh import resolve_mesh
    from fem3d.simulate import check_supported
    from rodmodel.scene import SceneError, builtin_scene, with_updates

    scene = builtin_scene(importlib.import_module(FIGURES[name]).SCENE)
    try:
        resolve_mesh(fem3d, scene.rod.length, scene.rod.radius)
        with warnings.catch_warnings():  # the run itself warns of a coarse mesh once
            warnings.simplefilter("ignore")
            check_supported(with_updates(scene, {"fem3d.mesh": fem3d}))
    except (ValueError, SceneError) as err:
        raise ValueError(f"--fem3d: {err}") from None
