"""The LLVM optimization levels of XLA's CPU backend in the test suite (XLA's default is 3).

Most tests compile a program and run it for a few steps, so the suite runs at level 0, which
compiles fastest (the MJX train.py smoke run: 15 s to compile against 34 s at the default, on the
2-core CPU) and runs slowest (MJX env steps 3-6 times slower; benchmarks/cpu_emitters.py). A test
that trains for many chunks runs at level 1, which compiles a little faster than the default and
runs about as fast (level 0 made the default ``python train.py`` run take 192 s instead of 132 s).
The level moves results by float32 rounding only (30 MJX steps: joint angles within 3e-8 rad,
rewards identical), and every test passes at 0, 1 and the default, the byte-identical and bit-exact
comparisons included.

Each of the suite's two workers (and each subprocess a test starts) also runs XLA's CPU ops on one
thread (``--xla_cpu_multi_thread_eigen=false``): on 2 cores shared by two workers a second thread
per process only contends, and the suite's programs are too small to split. Alone on the 2 cores
the default ``python train.py`` run trained its 52 chunks in 87 s that way against 127 s with
Eigen's thread pool (benchmarks/RESULTS.md, session 25).
"""

from __future__ import annotations

import os
import re

_FLAG = "--xla_backend_optimization_level"
COMPILE_BOUND = 0
RUN_BOUND = 1
_THREADS_FLAG = "--xla_cpu_multi_thread_eigen"


def with_level(xla_flags: str, level: int) -> str:
    """``xla_flags`` with the backend optimization level set to ``level``."""
    rest = re.sub(rf"{_FLAG}=\S*", "", xla_flags).split()
    return " ".join([*rest, f"{_FLAG}={level}"])


def set_suite_level(environ: dict) -> None:
    """Put the suite's level and one-thread ops into ``environ["XLA_FLAGS"]``, each unless the
    flags name it already (a developer's own, which is kept)."""
    flags = environ.get("XLA_FLAGS", "")
    if _FLAG not in flags:
        flags = with_level(flags, COMPILE_BOUND)
    if _THREADS_FLAG not in flags:
        flags = f"{flags} {_THREADS_FLAG}=false"
    environ["XLA_FLAGS"] = flags


def run_bound_env() -> dict:
    """A copy of ``os.environ`` for a subprocess that trains for long: the suite's level raised to
    ``RUN_BOUND``, a developer's own level kept."""
    env = dict(os.environ)
    flags = env.get("XLA_FLAGS", "")
    if f"{_FLAG}={COMPILE_BOUND}" in flags.split():
        env["XLA_FLAGS"] = with_level(flags, RUN_BOUND)
    return env
