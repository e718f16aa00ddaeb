"""Keeping compiled solvers between runs: JAX's persistent compilation cache.

JAX writes a compiled function to its on-disk cache only if it does not call back into
Python, and under equinox's default ``EQX_ON_ERROR=raise`` diffrax's checks of its
arguments (save times increasing and inside [t0, t1], the sign of dt0) compile to such
callbacks when the times are traced, as the rod model's integrator chunk's are: every
process compiled the chunk afresh (15–18 s), whatever the cache held. The chunk builds
its save times increasing from its own t0, so those checks cannot fire; with
``EQX_ON_ERROR=nan`` they compile to no callback (a check that did fire would make the
state NaN, which a run reports as a numerical blow-up) and the chunk is cached.
Importing this module does not import JAX.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def default_directory() -> Path:
    """``$XDG_CACHE_HOME/stimroll/jax`` (``~/.cache/stimroll/jax`` by default)."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "stimroll" / "jax"


def enable(directory: str | os.PathLike | None = None,
           min_compile_seconds: float = 1.0) -> Path:
    """Cache every compilation that took over ``min_compile_seconds`` in ``directory``
    (default: `default_directory()`), for this and later processes. Call it before the
    first run: ``EQX_ON_ERROR`` is read when equinox is imported, so if it already is
    (with its default), the rod model's chunks stay uncached. A value of
    ``EQX_ON_ERROR`` set by the user is kept."""
    if "equinox" not in sys.modules:
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    path = Path(directory) if directory is not None else default_directory()
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_seconds))
    return path
