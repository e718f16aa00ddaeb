"""stimroll's reduced-order rod model and the shared scene definition.

`rodmodel.scene` and `rodmodel.stimulus` define the physics of a scene for both models;
importing them (or this package) does not import JAX. The rod model itself is
`rodmodel.simulate(scene)`.
"""

__version__ = "0.1.0"

from . import jitcache as _jitcache  # noqa: E402

# before JAX starts: XLA options that shorten the solvers' compile (jitcache.fast_compile)
_jitcache.fast_compile()


def simulate(scene, progress=False, initial=None, budget=True):
    """Run `scene` (a Scene) with the rod model; see rodmodel.simulation.simulate."""
    from .simulation import simulate as _simulate

    return _simulate(scene, progress=progress, initial=initial, budget=budget)


from .scene import Scene, SceneError, builtin_scene, catalogue, load_scene  # noqa: E402

__all__ = ["Scene", "SceneError", "builtin_scene", "catalogue", "load_scene", "simulate"]
