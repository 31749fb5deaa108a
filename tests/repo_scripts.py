"""The repository's scripts (eval.py, benchmarks/*.py) as modules for the tests: they are files
beside the package, not parts of it, so they are loaded by path, each call a fresh module."""

from __future__ import annotations

import importlib.util
import os
import types

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_script(relative_path: str, name: str | None = None) -> types.ModuleType:
    """ROOT/relative_path executed as a new module called ``name`` (the file's stem if None)."""
    path = os.path.join(ROOT, relative_path)
    name = name or os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
