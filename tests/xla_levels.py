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


def run_bound_env(env: dict | None = None) -> dict:
    """A copy of ``env`` (default ``os.environ``) for a subprocess that trains for long."""
    env = dict(os.environ if env is None else env)
    env["XLA_FLAGS"] = with_level(env.get("XLA_FLAGS", ""), RUN_BOUND)
    return env
