"""Reward-curve plots on synthetic metrics.jsonl files (train.py's keys, one and several seeds)."""

import gzip
import os
import shutil

import numpy as np
import pytest

from mjx_assembly.viz import plots
from repo_scripts import load_script
from synthetic_runs import pack_metrics, synthetic_run

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return [
        synthetic_run(str(root / "dmddpg_sq"), "dmddpg", "square", num_seeds=3, chunks=12),
        synthetic_run(str(root / "ddpg_sq"), "ddpg", "square", num_seeds=1, chunks=12, seed=1),
        synthetic_run(str(root / "maddpg_rd"), "maddpg", "round", num_seeds=2, chunks=8, seed=2),
    ]


def test_load_run_shapes_and_nulls(run_dirs):
    run = plots.load_run(run_dirs[0])
    assert run.label == "DMDDPG" and run.task == "square" and run.num_seeds == 3
    assert run.metrics["episodes"].shape == (3, 12)
    # train.py writes null losses before the first update: they load as NaN, not as 0.
    assert np.isnan(run.metrics["loss/actor"][:, 0]).all()
    assert np.isfinite(run.metrics["loss/actor"][:, 1:]).all()
    single = plots.load_run(run_dirs[1])
    assert single.num_seeds == 1 and single.metrics["success_rate"].shape == (1, 12)


def test_label_falls_back_to_dir_name(tmp_path):
    path = synthetic_run(str(tmp_path / "my_variant"), chunks=3)
    os.remove(os.path.join(path, "config.json"))
    run = plots.load_run(path)
    assert run.label == "my_variant" and run.task is None


def test_aggregate_mean_and_std_over_seeds():
    x = np.array([0.0, 10.0, 20.0])
    curves = [(x, np.array([0.0, 1.0, 2.0])), (x, np.array([2.0, 3.0, 4.0]))]
    grid, mean, std = plots.aggregate(curves, points=3)
    np.testing.assert_allclose(grid, x)
    np.testing.assert_allclose(mean, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(std, [1.0, 1.0, 1.0])
    # A seed that stopped early only counts where it has data.
    short = (np.array([0.0, 10.0]), np.array([0.0, 0.0]))
    grid, mean, _ = plots.aggregate([curves[1], short], points=3)
    np.testing.assert_allclose(mean, [1.0, 1.5, 4.0])


def test_seeds_from_separate_dirs_pool(run_dirs, tmp_path):
    extra = synthetic_run(str(tmp_path / "dmddpg_seed9"), "dmddpg", "square", chunks=12, seed=9)
    runs = plots.load_runs([run_dirs[0], extra])
    groups = plots.group_runs(runs)
    assert list(groups) == [("square", "DMDDPG")]
    assert len(plots.seed_curves(groups[("square", "DMDDPG")], "cumulative_average_return")) == 4


def test_figures_have_paper_layout(run_dirs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = plots.load_runs(run_dirs)
    fig = plots.fig_cumulative_reward(runs)
    axes = fig.axes
    # One panel per task, circular first (A) and square (B), x = episodes, one line per algorithm.
    assert [a.get_title() for a in axes] == ["(A) Circular shaft-hole", "(B) Square shaft-hole"]
    assert all(a.get_xlabel() == "Episodes" for a in axes)
    legend = [t.get_text() for t in axes[1].get_legend().get_texts()]
    assert legend == ["DMDDPG (3 seeds)", "DDPG"]
    # Spread across seeds is shaded (fill_between -> a PolyCollection) for the 3-seed run only.
    assert len(axes[1].collections) == 1
    terms = plots.fig_reward_terms(runs)
    titles = {a.get_title() for a in terms.axes}
    assert {"R_g", "R_F", "R_theta", "R_1", "R_2"} <= titles
    rates = plots.fig_success_collision(runs)
    # Rows: success rate then collision rate; columns: the two tasks (axes are row-major).
    assert [a.get_ylabel() for a in rates.axes] == ["Success rate"] * 2 + ["Collision rate"] * 2
    plt.close("all")


def test_cli_writes_pngs(run_dirs, tmp_path, capsys):
    out = tmp_path / "png"
    assert plots.main([*run_dirs, "--out", str(out), "--smooth", "2"]) == 0
    names = sorted(os.listdir(out))
    assert names == sorted(f"{n}.png" for n in plots.FIGURES)
    for n in names:
        with open(out / n, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_cli_bad_dir_is_one_line_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        plots.main([str(tmp_path / "missing")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("plots: error:") and "\n" not in err


def test_gzipped_metrics_load_as_the_plain_file(tmp_path):
    """The run folders kept under benchmarks/ hold metrics.jsonl.gz; they load as the original."""
    path = synthetic_run(str(tmp_path / "plain"), num_seeds=2, chunks=5)
    packed = tmp_path / "packed"
    pack_metrics(path, str(packed))
    shutil.copy(os.path.join(path, "config.json"), packed / "config.json")
    want, got = plots.load_run(path), plots.load_run(str(packed))
    assert (got.label, got.task) == (want.label, want.task)
    assert want.metrics.keys() == got.metrics.keys()
    for key in want.metrics:
        np.testing.assert_array_equal(got.metrics[key], want.metrics[key])


def test_learn_summary_of_a_kept_run_matches_its_committed_summary():
    """benchmarks/learn_summary.py on a gzipped run folder gives the lines it gave on the live run
    (session 31, key set 2 of the cpu_rl preset)."""
    learn_summary = load_script("benchmarks/learn_summary.py")
    folder = os.path.join(ROOT, "benchmarks", "cpu_2026-12-23_s31")
    lines = learn_summary.summary(os.path.join(folder, "runs", "preset_b2"))
    kept = [line for line in open(os.path.join(folder, "learn_summary.txt")).read().splitlines()
            if line.startswith("runs/s31/preset_b2 ")]
    assert len(lines) == len(kept) == 3
    def tail(line):
        return line[line.index(" (seed index"):]
    assert [tail(line) for line in lines] == [tail(line) for line in kept]


def test_keep_run_keeps_what_the_summaries_read(tmp_path):
    """keep_run.py's slim copy of a real run (session 31, key set 2) gives learn_summary.py the
    same lines as the run with every key, at a fraction of the bytes."""
    learn_summary = load_script("benchmarks/learn_summary.py")
    keep_run = load_script("benchmarks/keep_run.py")
    kept = os.path.join(ROOT, "benchmarks", "cpu_2026-12-23_s31", "runs", "preset_b2")
    live = tmp_path / "live"
    live.mkdir()
    shutil.copy(os.path.join(kept, "config.json"), live / "config.json")
    with gzip.open(os.path.join(kept, "metrics.jsonl.gz"), "rb") as f, open(live / "metrics.jsonl", "wb") as g:
        g.write(f.read())
    slim = keep_run.keep_run(str(live), str(tmp_path / "slim"))
    assert os.path.getsize(slim) < os.path.getsize(os.path.join(kept, "metrics.jsonl.gz")) / 4

    def tails(path):
        return [line[line.index(" (seed index"):] for line in learn_summary.summary(path)]
    assert tails(str(tmp_path / "slim")) == tails(str(live))
    keep_run.keep_run(str(tmp_path / "slim"), str(tmp_path / "again"))  # a kept folder keeps again
    assert tails(str(tmp_path / "again")) == tails(str(live))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no metrics.jsonl"):
        keep_run.keep_run(str(tmp_path / "empty"), str(tmp_path / "none"))


def test_bad_json_line(tmp_path):
    path = synthetic_run(str(tmp_path / "r"), chunks=2)
    with open(os.path.join(path, "metrics.jsonl"), "a") as f:
        f.write("{not json\n")
    with pytest.raises(plots.PlotError, match="line 3"):
        plots.load_run(path)


def test_noise_free_success_overlay_and_time_to_solve():
    """A real run with --greedy-fraction (the H100 run shipped in checkpoints/): its noise-free
    success rate is drawn beside the all-env one, and solved_at finds the first chunk >= 90%."""
    import matplotlib
    matplotlib.use("Agg")

    run = plots.load_run(os.path.join(ROOT, "checkpoints", "dmddpg_square_gpu_mjx"))
    fig = plots.fig_success_collision([run])
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["DMDDPG", "DMDDPG noise-free actor", "DMDDPG noisy learner"]
    [hit] = plots.solved_at(run, threshold=0.9)
    rates = run.metrics["greedy_success_rate"][0]
    j = int(hit["chunk"]) - 1  # chunks count from 1, one row each
    assert rates[j] >= 0.9 and not (np.nan_to_num(rates[:j], nan=0.0) >= 0.9).any()
    assert hit["env_steps"] == run.metrics["env_steps"][0, j]
    # Never reached, and a run that did not log the key at all.
    assert plots.solved_at(run, threshold=1.0 + 1e-6) == [None]
    assert plots.solved_at(run, key="no_such_key") == [None]


def test_plots_cli_prints_time_to_solve(capsys, tmp_path):
    path = os.path.join(ROOT, "checkpoints", "dmddpg_square_gpu_mjx")
    assert plots.main([path, "--out", str(tmp_path), "--solved", "0.9"]) == 0
    out = capsys.readouterr().out
    assert "noise-free success rate >= 0.9 first in chunk 4," in out
    assert "819,200 env steps" in out
    with pytest.raises(SystemExit) as e:
        plots.main([path, "--out", str(tmp_path), "--solved", "1.5"])
    assert e.value.code == 2
