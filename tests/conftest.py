import os

# keep the 2-core CI machine responsive: XLA may otherwise spawn many threads per test
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
