"""Compiling the solvers once and quickly: JAX's persistent compilation cache (`enable`)
and an XLA option for a shorter compile (`fast_compile`).

JAX writes a compiled function to its on-disk cache only if it does not call back into
Python, and under equinox's default ``EQX_ON_ERROR=raise`` diffrax's checks of its
arguments (save times increasing and inside [t0, t1], the sign of dt0) compile to such
callbacks when the times are traced, as the rod model's integrator chunk's are: every
process compiled the chunk afresh (15–18 s), whatever the cache held. The chunk builds
its save times increasing from its own t0, so those checks cannot fire; with
``EQX_ON_ERROR=nan`` they compile to no callback (a check that did fire would make the
state NaN, which a run reports as a numerical blow-up) and the chunk is cached.

Compiling it at all is the other half (`fast_compile`): XLA:CPU's newer MLIR fusion
emitters spend 12.3 s on the light-angle chunk where its LLVM emitters take 7.3 s, and
the code runs as fast. Importing this module does not import JAX.
"""

from __future__ import annotations

import os
import sys
from importlib import metadata
from pathlib import Path

# XLA:CPU option for a shorter compile (see `fast_compile`)
FAST_COMPILE_FLAG = "--xla_cpu_use_fusion_emitters=false"
# jaxlib versions it was measured on: an XLA flag that a jaxlib does not know aborts the
# process ("Unknown flag in XLA_FLAGS"), so it is not passed to any other
FAST_COMPILE_JAXLIB = ((0, 10), (0, 11))


def default_directory() -> Path:
    """``$XDG_CACHE_HOME/stimroll/jax`` (``~/.cache/stimroll/jax`` by default)."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "stimroll" / "jax"


def enable(directory: str | os.PathLike | None = None,
           min_compile_seconds: float = 0.5) -> Path:
    """Cache every compilation that took over ``min_compile_seconds`` in ``directory``
    (default: `default_directory()`), for this and later processes (0.5 s, not JAX's
    1 s: the ground loads of a run's last state, `rodmodel.rod.ground_load`, compile in
    0.7 s, which a warm light-angle run paid every time, 1.0-1.5 s of its 11-13 s wall,
    2026-12-24). Call it before the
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


def _jaxlib_version() -> tuple[int, ...] | None:
    try:
        return tuple(int(x) for x in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return None


def fast_compile() -> bool:
    """Add `FAST_COMPILE_FLAG` to ``XLA_FLAGS`` (read when JAX starts its CPU backend,
    so it acts only if no JAX computation ran before) unless ``XLA_FLAGS`` already set
    ``xla_cpu_use_fusion_emitters`` (a user's own choice is kept) or jaxlib is not a
    version it was measured on. Returns whether it was added.

    Why: the rod model's integrator chunk is compiled once per structure (element
    count, sources, ground, ...) and that compile dominated first runs and the test
    suite (955 s of XLA compiles in 1,683 s of tests, 616 s of them the chunk). Light-angle,
    20 elements, 2-core machine: 12.3 s -> 7.3 s to compile the chunk alone, 0.172 ->
    0.146 s to run it; `validation.bench_rod` (20 and 50 elements, both integrators,
    both densities): compile and first chunk 18.4-19.8 s -> 13.7-14.4 s, the runs
    within 7% either way and the same velocities and step counts to a few steps. The
    flag selects XLA's older LLVM code emitters for fused loops, a supported path."""
    flags = os.environ.get("XLA_FLAGS", "")
    version = _jaxlib_version()
    if "xla_cpu_use_fusion_emitters" in flags or version is None or not (
            FAST_COMPILE_JAXLIB[0] <= version < FAST_COMPILE_JAXLIB[1]):
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {FAST_COMPILE_FLAG}".strip()
    return True
