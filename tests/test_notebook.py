"""The reward-curve notebook executes top to bottom (nbclient) on synthetic runs and on the
shipped ones."""

import os

import pytest

from mjx_assembly.viz import plots
from synthetic_runs import synthetic_run

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOK = os.path.join(ROOT, "notebooks", "reward_curves.ipynb")


def _execute(tmp_path, env):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits this process's environment
    try:
        client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                         resources={"metadata": {"path": str(tmp_path)}})
        client.execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def test_notebook_runs_on_a_given_run_dir(tmp_path):
    run = synthetic_run(str(tmp_path / "tiny_run"), "dmddpg", "round", num_seeds=2, chunks=5)
    out = tmp_path / "png"
    nb = _execute(tmp_path, {"MJX_ASSEMBLY_RUNS": run, "MJX_ASSEMBLY_PLOTS_OUT": str(out),
                             "MPLBACKEND": "module://matplotlib_inline.backend_inline"})
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(images) >= 5  # reward, rates, length, terms, losses
    assert sorted(os.listdir(out)) == sorted(f"{n}.png" for n in plots.FIGURES)
    text = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "2 seed(s)" in text


def test_notebook_defaults_to_the_shipped_runs(tmp_path):
    nb = _execute(tmp_path, {"MJX_ASSEMBLY_RUNS": "", "MJX_ASSEMBLY_PLOTS_OUT": ""})
    text = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "dmddpg_square_rl_gpu_mjx: DMDDPG, task square, 1 seed(s), 76 chunks" in text
    assert "dmddpg_round_rl_gpu_mjx seed 0: chunk 23," in text  # time to solve, from its metrics


def test_notebook_overlays_algorithms_of_several_seeds(tmp_path):
    runs = [synthetic_run(str(tmp_path / "dmddpg"), "dmddpg", "square", num_seeds=3),
            synthetic_run(str(tmp_path / "ddpg"), "ddpg", "square", num_seeds=3, seed=1, speed=0.5)]
    nb = _execute(tmp_path, {"MJX_ASSEMBLY_RUNS": " ".join(runs), "MJX_ASSEMBLY_PLOTS_OUT": ""})
    text = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "dmddpg: DMDDPG, task square, 3 seed(s)" in text and "ddpg: DDPG, task square" in text
    assert "not reached (or no greedy_success_rate logged)" in text
