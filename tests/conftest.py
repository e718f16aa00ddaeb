import os
from pathlib import Path

# keep the 2-core CI machine responsive: XLA may otherwise spawn many threads per test
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
# the CLI under test leaves the user's compilation cache alone (see pytest_configure)
os.environ.setdefault("STIMROLL_NO_CACHE", "1")


def pytest_configure(config):
    # one on-disk cache of compiled solvers for the session, shared by the xdist workers:
    # the many files that run the same scene structures (light-angle with 20 elements:
    # its rod chunk and steady-state Newton) compile each once, not once per process
    import jax

    cache = Path(config.rootpath) / ".pytest_cache" / "jax"
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
