"""stimroll's reduced-order rod model and the shared scene definition.

`rodmodel.scene` and `rodmodel.stimulus` define the physics of a scene for both models;
importing them (or this package) does not import JAX. The rod model itself is
`rodmodel.simulate(scene)`.
"""

__version__ = "0.1.0"

from . import jitcache as _jitcache  # noqa: E402

# before JAX starts: XLA options that shorten the solvers' compile (jitcache.fast_compile)
_jitcache.fast_compile()


# one signature and one set of defaults: the function itself (its module imports no JAX)
from .simulation import simulate  # noqa: E402
from .scene import Scene, SceneError, builtin_scene, catalogue, load_scene  # noqa: E402

__all__ = ["Scene", "SceneError", "builtin_scene", "catalogue", "load_scene", "simulate"]
