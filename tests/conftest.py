import os
import shutil
import tempfile

import pytest

import xla_levels

# CPU-only test suite; keep XLA from grabbing every core of a shared 2-core machine twice over.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# One persistent compilation cache for the session, in a fresh folder (a CI run starts from
# nothing and leaves nothing behind): a program that several tests compile (one env's rollout,
# the tiny training chunk of the train.py subprocesses, one actor structure under several seeds
# and checkpoints) is compiled once. Set before jax is imported, which reads these variables, and
# inherited by the train.py / eval.py subprocesses the tests start. A cache folder already set in
# the environment (a developer's own) is used as it is and kept.
_OWN_CACHE = "JAX_COMPILATION_CACHE_DIR" not in os.environ
if _OWN_CACHE:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="mjx_assembly_jax_cache_")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

# XLA's CPU backend at the LLVM optimization level that compiles fastest (xla_levels.py), before
# jax is imported; inherited by the subprocesses.
xla_levels.set_suite_level(os.environ)


@pytest.fixture(scope="session")
def jax_cache() -> str:
    """The session's persistent compilation cache (subprocesses inherit it from the environment)."""
    return os.environ["JAX_COMPILATION_CACHE_DIR"]


def pytest_sessionfinish(session, exitstatus):
    if _OWN_CACHE:
        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)


# The files that take over 15 s, longest first (20 s to 3.5 min each by `--durations=0` on the
# 2-core machine, mostly MJX compiles and train.py runs), the short ones after them: the two
# workers take whole files in this order, and the short ones then fill the gaps instead of one long
# file running alone at the end. Within a file the order stays as written.
_LONG_FILES = ("test_evaluation.py", "test_faults.py", "test_first_hour.py", "test_training.py",
               "test_distributed.py", "test_train_cli.py", "test_uncertainty.py", "test_expert.py",
               "test_curriculum.py", "test_env.py", "test_learning.py", "test_guidance.py",
               "test_algorithms.py", "test_view.py", "test_scene.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(_LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(_LONG_FILES)))
