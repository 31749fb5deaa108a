"""The LLVM optimization levels of XLA's CPU backend in the test suite (XLA's default is 3).

Most tests compile a program and run it for a few steps, so the suite runs at level 0, which
compiles fastest (the MJX train.py smoke run: 15 s to compile against 34 s at the default, on the
2-core CPU) and runs slowest (MJX env steps 3-6 times slower; benchmarks/cpu_emitters.py). A test
that trains for many chunks runs at level 1, which compiles a little faster than the default and
runs about as fast (level 0 made the default ``python train.py`` run take 192 s instead of 132 s).
The level moves results by float32 rounding only (30 MJX steps: joint angles within 3e-8 rad,
rewards identical), and every test passes at 0, 1 and the default, the byte-identical and bit-exact
comparisons included.
"""

from __future__ import annotations

import os
import re

_FLAG = "--xla_backend_optimization_level"
COMPILE_BOUND = 0
RUN_BOUND = 1


def with_level(xla_flags: str, level: int) -> str:
    """``xla_flags`` with the backend optimization level set to ``level``."""
    rest = re.sub(rf"{_FLAG}=\S*", "", xla_flags).split()
    return " ".join([*rest, f"{_FLAG}={level}"])


def set_suite_level(environ: dict) -> None:
    """Put the suite's level into ``environ["XLA_FLAGS"]`` unless it names a level already (a
    developer's own, which is kept)."""
    flags = environ.get("XLA_FLAGS", "")
    if _FLAG not in flags:
        environ["XLA_FLAGS"] = with_level(flags, COMPILE_BOUND)


def run_bound_env() -> dict:
    """A copy of ``os.environ`` for a subprocess that trains for long: the suite's level raised to
    ``RUN_BOUND``, a developer's own level kept."""
    env = dict(os.environ)
    flags = env.get("XLA_FLAGS", "")
    if f"{_FLAG}={COMPILE_BOUND}" in flags.split():
        env["XLA_FLAGS"] = with_level(flags, RUN_BOUND)
    return env
