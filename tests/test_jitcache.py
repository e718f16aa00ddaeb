"""rodmodel.jitcache: the compiler option for a shorter compile, and where it is left off."""

import os
import subprocess
import sys

from rodmodel import jitcache


def test_fast_compile_adds_its_flag_only_where_it_is_known_and_not_chosen(monkeypatch):
    monkeypatch.setattr(jitcache, "_jaxlib_version", lambda: jitcache.FAST_COMPILE_JAXLIB[0])
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    assert jitcache.fast_compile()
    assert os.environ["XLA_FLAGS"] == ("--xla_cpu_multi_thread_eigen=false "
                                       + jitcache.FAST_COMPILE_FLAG)
    monkeypatch.delenv("XLA_FLAGS")
    assert jitcache.fast_compile() and os.environ["XLA_FLAGS"] == jitcache.FAST_COMPILE_FLAG
    # the user's own choice of the option is kept as it is
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert not jitcache.fast_compile()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    # a jaxlib it was not measured on (or none) gets nothing: an unknown flag aborts XLA
    for version in (jitcache.FAST_COMPILE_JAXLIB[1], (0, 4), None):
        monkeypatch.setattr(jitcache, "_jaxlib_version", lambda v=version: v)
        monkeypatch.setenv("XLA_FLAGS", "")
        assert not jitcache.fast_compile() and os.environ["XLA_FLAGS"] == ""


def test_the_installed_jax_runs_with_what_importing_rodmodel_sets():
    """A fresh process: importing rodmodel sets XLA_FLAGS before JAX starts, and JAX
    starts with them (an XLA flag this jaxlib did not know would abort the process)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    code = ("import os, rodmodel, jax.numpy as jnp; "
            "print(os.environ.get('XLA_FLAGS', '')); print(float(jnp.sum(jnp.arange(4.0))))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    flags, total = out.stdout.split("\n")[:2]
    version = jitcache._jaxlib_version()
    known = version is not None and (
        jitcache.FAST_COMPILE_JAXLIB[0] <= version < jitcache.FAST_COMPILE_JAXLIB[1])
    assert (jitcache.FAST_COMPILE_FLAG in flags) == known
    assert float(total) == 6.0
