import os

# keep the 2-core CI machine responsive: XLA may otherwise spawn many threads per test
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
# one BLAS/MKL thread per xdist worker (the two workers already fill both cores): MKL's
# OpenMP threads (pypardiso, in the 3D tests) otherwise spin-wait between solves and take
# the other worker's core (two files run side by side: 311 -> 286 s of CPU, 177 -> 166 s)
for _var in ("MKL_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# Seconds each test file took on the 2-core machine (2026-12-23, a fresh compile cache,
# `--durations=0` summed per file, both workers busy), so that `-n 2 --dist loadfile`
# can hand out the long files first (longest first keeps one worker from finishing a
# long file alone at the end). xdist would otherwise order the files by their number of
# tests, which put the long files with few tests (3D comparisons, Pareto, figures)
# last. A file missing here just goes after these; the numbers need only be roughly
# right.
FILE_SECONDS = {
    "test_rod_physics.py": 218, "test_compare_heat.py": 158, "test_compare.py": 140,
    "test_cli.py": 147, "test_figures.py": 135, "test_integrate.py": 133,
    "test_fem3d_simulate.py": 108, "test_pareto.py": 108, "test_compare_tracks.py": 90,
    "test_fem3d_section.py": 80, "test_fem3d_dynamics.py": 73, "test_steady.py": 63,
    "test_fem3d_static.py": 58, "test_stress.py": 53, "test_catalogue.py": 50,
    "test_contact.py": 34, "test_fem3d_kernels.py": 25, "test_reference.py": 22,
    "test_fem3d_contact.py": 15,
}


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: -FILE_SECONDS.get(item.path.name, 0))
