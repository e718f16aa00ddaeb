import os
import tempfile
from pathlib import Path

# keep the 2-core CI machine responsive: XLA may otherwise spawn many threads per test
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
# one BLAS/MKL thread per xdist worker (the two workers already fill both cores): MKL's
# OpenMP threads (pypardiso, in the 3D tests) otherwise spin-wait between solves and take
# the other worker's core (two files run side by side: 311 -> 286 s of CPU, 177 -> 166 s)
for _var in ("MKL_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# One compilation cache for the test run, shared by both xdist workers (xdist gives them
# the same PYTEST_XDIST_TESTRUNUID) and by nothing else: a solver structure that
# several test files compile (the catalogue's 20-element rod, the 3D kernels) is compiled
# once per run instead of once per worker and per cold path. The user's cache
# (~/.cache/stimroll, which the CLI commands would switch to) is neither read nor
# written, so a run does not depend on what this machine ran before.
os.environ["STIMROLL_NO_CACHE"] = "1"
_run_id = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"solo-{os.getpid()}"
_cache = Path(tempfile.gettempdir()) / "stimroll-test-jax-cache" / _run_id
import jax  # noqa: E402

jax.config.update("jax_compilation_cache_dir", str(_cache))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

# Seconds each test file took on the 2-core machine (2026-12-13, `--durations=0`, both
# workers busy), so that `-n 2 --dist loadfile` can hand out the long files first
# (longest first keeps one worker from finishing a long file alone at the end).
# xdist would otherwise order the files by their number of tests, which put the long
# files with few tests (3D comparisons, Pareto, figures) last. A file missing here
# just goes after these; the numbers need only be roughly right.
FILE_SECONDS = {
    "test_rod_physics.py": 300, "test_figures.py": 170, "test_compare.py": 163,
    "test_pareto.py": 143, "test_fem3d_simulate.py": 145, "test_catalogue.py": 100,
    "test_integrate.py": 97, "test_cli.py": 95, "test_compare_heat.py": 92,
    "test_steady.py": 77, "test_fem3d_dynamics.py": 76, "test_stress.py": 85,
    "test_fem3d_contact.py": 53, "test_fem3d_static.py": 48, "test_contact.py": 25,
    "test_fem3d_kernels.py": 22, "test_reference.py": 45,
}


def pytest_sessionstart(session):
    # the run dirs of earlier runs (older than a day) go; a run's own dir is kept
    import shutil
    import time

    if hasattr(session.config, "workerinput"):
        return
    for old in _cache.parent.glob("*"):
        if old != _cache and time.time() - old.stat().st_mtime > 86400:
            shutil.rmtree(old, ignore_errors=True)


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: -FILE_SECONDS.get(item.path.name, 0))
