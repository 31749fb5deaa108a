"""The package's architecture as a test: every import of every module (function-level and
TYPE_CHECKING ones included) runs down the layers, never up, and no set of modules imports itself
in a circle; importing the package or its names loads neither MuJoCo nor JAX."""

from __future__ import annotations

import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = "mjx_assembly"

# What each part may import besides itself. The top-level modules ("base": names, configs,
# cli_fields, console, inference, _quiet) import nothing of the package; "entry" is the lazy package
# ``__init__``, the ``mjx_assembly.view`` command and ``commands/`` (train.py, eval.py), which
# may use any part and which no part imports.
ALLOWED = {
    "base": set(),
    "env": {"base"},
    "agents": {"base"},
    "train": {"base", "env", "agents"},
    "eval": {"base", "env", "agents", "train"},
    "viz": {"base", "env", "agents", "train", "eval"},
}
ENTRY_MODULES = {PACKAGE, f"{PACKAGE}.view"}


def _modules() -> dict[str, str]:
    """Dotted module name → file path, for every module of the package."""
    found = {}
    for folder, _, files in os.walk(os.path.join(ROOT, PACKAGE)):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                dotted = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                found[dotted.removesuffix(".__init__")] = path
    return found


MODULES = _modules()


def _imports(path: str) -> set[str]:
    """The package modules a file imports anywhere in it: ``from a.b import c`` names module
    ``a.b.c`` where that is a module, else ``a.b``."""
    tree = ast.parse(open(path).read(), path)
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import"
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module
                     for a in node.names]
        else:
            continue
        out |= {n for n in names if n == PACKAGE or n.startswith(PACKAGE + ".")}
    return out


GRAPH = {m: _imports(p) for m, p in MODULES.items()}


def _part(module: str) -> str:
    if module in ENTRY_MODULES or module.startswith(f"{PACKAGE}.commands"):
        return "entry"
    parts = module.split(".")
    return "base" if len(parts) == 2 else parts[1]


def test_every_import_names_a_module_of_this_tree():
    """An editable install can answer a name this tree no longer has from another checkout's
    files: only the walk of the sources sees such a stale import."""
    files = {**MODULES, "train.py": os.path.join(ROOT, "train.py"), "eval.py": os.path.join(ROOT, "eval.py")}
    for folder in ("tests", "benchmarks"):
        for name in os.listdir(os.path.join(ROOT, folder)):
            if name.endswith(".py"):
                files[f"{folder}/{name}"] = os.path.join(ROOT, folder, name)
    missing = sorted(f"{where} -> {target}" for where, path in files.items()
                     for target in _imports(path) if target not in MODULES)
    assert not missing, "imports of modules that do not exist:\n" + "\n".join(missing)


def test_every_module_is_in_a_known_part():
    assert {_part(m) for m in MODULES} <= set(ALLOWED) | {"entry"}
    # The parts' own __init__ files are docstrings: importing one submodule loads nothing else.
    for part in ALLOWED:
        if part != "base":
            assert GRAPH[f"{PACKAGE}.{part}"] == set(), part


def test_imports_run_down_the_layers():
    wrong = []
    for module, imported in GRAPH.items():
        part = _part(module)
        if part == "entry":
            continue
        for target in imported:
            other = _part(target)
            if other == "entry" or (other != part or part == "base") and other not in ALLOWED[part]:
                wrong.append(f"{module} -> {target}")
    assert not wrong, "imports against the layers:\n" + "\n".join(sorted(wrong))


def test_no_import_cycle():
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for n in sorted(GRAPH.get(m, ())):
            if state.get(n) == 1:
                cycle = path[path.index(n):] + [n]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        path.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_the_walker_sees_type_checking_and_function_imports(tmp_path):
    source = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from mjx_assembly.train import config\n"
              "def f():\n    from mjx_assembly.eval.rollout import rollout\n")
    path = tmp_path / "probe.py"
    path.write_text(source)
    assert _imports(str(path)) == {"mjx_assembly.train.config", "mjx_assembly.eval.rollout"}


@pytest.mark.parametrize("modules", ["mjx_assembly", "mjx_assembly.names", "mjx_assembly.env.config",
                                     "mjx_assembly.cli_fields"])
def test_importing_the_package_loads_no_mujoco_or_jax(modules):
    code = (f"import sys, {modules}; from mjx_assembly import __version__; "
            "heavy = sorted(m for m in ('mujoco', 'mujoco.mjx', 'jax', 'flax', 'orbax') if m in sys.modules); "
            "print(heavy); sys.exit(1 if heavy else 0)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": ROOT})
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_package_names_resolve_on_first_use():
    import mjx_assembly

    assert mjx_assembly.EnvConfig().task == "square"
    assert set(mjx_assembly.__all__) <= set(dir(mjx_assembly))
    with pytest.raises(AttributeError):
        mjx_assembly.no_such_name
