"""Fault injection: what a user's run survives, on purpose.

Damaged checkpoints (random bytes, flipped bytes, truncated files, deleted metadata or manifest,
NaN weights), kill -9 during saves, two writers on one run directory, SIGTERM, a fresh run over an
old one, NaN / inf / non-number config values, a learner that diverges, and evaluations that must
not overwrite earlier ones. Every case ends in one clear line (exit 2 for bad input), or recovers by
itself with a line saying so, and a recovered run equals a clean one bit for bit.

All train.py subprocesses run one tiny kinematic config (one compiled program, shared through a
persistent compilation cache); the in-process checks reuse one abstract learner state.
"""

from __future__ import annotations

import glob
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from mjx_assembly import make_env  # noqa: E402
from mjx_assembly.commands import train  # noqa: E402
from mjx_assembly.train.checkpoint import CheckpointError, Checkpointer  # noqa: E402
from mjx_assembly.eval.config import EvalError  # noqa: E402
from mjx_assembly.eval.policies import load_run  # noqa: E402
from mjx_assembly.train.rundir import TermSignal  # noqa: E402
from mjx_assembly.train.config import TrainConfig  # noqa: E402
from mjx_assembly.train.trainer import make_train, seed_key  # noqa: E402
from synthetic_runs import pack_metrics  # noqa: E402

# In-process restores of damaged steps leave orbax read coroutines behind; pytest reports them
# (its own hook replaces the one checkpointing installs for the CLI, whose stderr is checked here).
pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")

TINY = ["--backend", "kinematic", "--num-envs", "2", "--steps-per-chunk", "8", "--warmup-steps", "8",
        "--replay-capacity", "200", "--hidden-width", "16", "--batch-size", "8",
        "--updates-per-step", "1", "--total-episodes", "100000", "--checkpoint-every", "2",
        "--seed", "5", "--no-progress", "--no-tensorboard"]
RESUME = ["--resume", "--no-progress", "--no-tensorboard"]


# --------------------------------------------------------------------------------------- helpers

def _env(cache: str) -> dict:
    return {**os.environ, "JAX_COMPILATION_CACHE_DIR": cache,
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
            "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}


def _train(args: list[str], cache: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, os.path.join(ROOT, "train.py"), *args], cwd=ROOT,
                          env=_env(cache), capture_output=True, text=True, timeout=timeout)


def _start(args: list[str], cache: str, log_dir: str) -> subprocess.Popen:
    """train.py in the background, stdout/stderr to files (a pipe nobody reads could block it)."""
    os.makedirs(log_dir, exist_ok=True)
    out = open(os.path.join(log_dir, "stdout"), "w")
    err = open(os.path.join(log_dir, "stderr"), "w")
    proc = subprocess.Popen([sys.executable, os.path.join(ROOT, "train.py"), *args], cwd=ROOT,
                            env=_env(cache), stdout=out, stderr=err, text=True)
    proc.logs = log_dir
    return proc


def _logs(proc: subprocess.Popen) -> tuple[str, str]:
    return tuple(open(os.path.join(proc.logs, n)).read() for n in ("stdout", "stderr"))


def _eval(args: list[str], cache: str, cwd: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, os.path.join(ROOT, "eval.py"), *args], cwd=cwd,
                          env=_env(cache), capture_output=True, text=True, timeout=300)


def _lines(stderr: str, word: str = "") -> list[str]:
    # mujoco prints optional-backend notices ("Failed to import warp") on import; not ours.
    return [l for l in stderr.splitlines() if l.strip() and "warp" not in l and word in l]


def _rows(run_dir: str) -> list[dict]:
    """metrics.jsonl without the timing columns (which differ between two identical runs)."""
    path = os.path.join(run_dir, "metrics.jsonl")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        lines = [l for l in f.readlines() if l.endswith("\n")]  # a half-written last row: not yet
    return [{k: v for k, v in json.loads(l).items() if k not in ("wall_time", "env_steps_per_sec")}
            for l in lines]


def _wait_rows(run_dir: str, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    end = time.time() + timeout
    while len(_rows(run_dir)) < n:
        assert proc.poll() is None, _logs(proc)
        assert time.time() < end, f"no {n} rows in {timeout} s"
        time.sleep(0.05)


def _steps(run_dir: str) -> list[int]:
    return sorted(int(d) for d in os.listdir(os.path.join(run_dir, "checkpoints")) if d.isdigit())


def _copy(base: str, to) -> str:
    to = str(to)
    shutil.copytree(base, to, ignore=shutil.ignore_patterns(".lock"))
    return to


def _assert_trees_equal(a, b) -> None:
    jax.tree.map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), np.asarray(y)), a, b)


@pytest.fixture(scope="module")
def base(tmp_path_factory, jax_cache) -> str:
    """A clean run of 6 chunks with checkpoints at 2, 4 and 6: the reference of every recovery."""
    out = str(tmp_path_factory.mktemp("runs") / "base")
    proc = _train(TINY + ["--out", out, "--max-chunks", "6"], jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _steps(out) == [2, 4, 6]
    return out


@pytest.fixture(scope="module")
def learner(base):
    """(abstract learner state, {step: the intact state}) of the base run, restored in-process."""
    with open(os.path.join(base, "config.json")) as f:
        config = TrainConfig.from_dict(json.load(f)["config"])
    init, _ = make_train(config, make_env(config.env))
    abstract = jax.eval_shape(init, seed_key(config))
    ckpt = Checkpointer(os.path.join(base, "checkpoints"), 1, 10)
    intact = {s: ckpt.restore(abstract, s)[0] for s in (4, 6)}
    ckpt.close()
    return abstract, intact


def _save_modified(run_dir: str, abstract, step_from: int, step_to: int, change) -> None:
    """Save ``change(state)`` of step ``step_from`` as a new step ``step_to`` (with its own valid
    checksums: what a run that saved such a state would have written)."""
    ckpt = Checkpointer(os.path.join(run_dir, "checkpoints"), 1, 10)
    state, config, meta = ckpt.restore(abstract, step_from)
    ckpt.save(step_to, change(state), config, {"chunk": step_to, "wall_time": meta["wall_time"]},
              force=True)
    ckpt.close()


def _nan_actor(state):
    return state._replace(actor=state.actor._replace(
        params=jax.tree.map(lambda x: jnp.full_like(x, jnp.nan), state.actor.params)))


def _data_files(step_dir: str) -> list[str]:
    return sorted(glob.glob(os.path.join(step_dir, "state", "**", "d", "*"), recursive=True))


def _damage(step_dir: str, how: str) -> None:
    if how == "random_bytes":  # the case: every data file overwritten, same size
        for f in _data_files(step_dir):
            with open(f, "r+b") as fh:
                fh.write(os.urandom(os.path.getsize(f)))
    elif how == "truncated":
        for f in _data_files(step_dir):
            os.truncate(f, os.path.getsize(f) // 2)
    elif how == "no_array_metadata":
        os.remove(os.path.join(step_dir, "state", "_METADATA"))
    elif how == "no_manifest":
        for f in glob.glob(os.path.join(step_dir, "state", "**", "manifest.ocdbt"), recursive=True):
            os.remove(f)
    elif how == "no_meta":
        os.remove(os.path.join(step_dir, "meta", "metadata"))
    else:
        raise ValueError(how)


# ----------------------------------------------------------------------------- config values

@pytest.mark.parametrize("args, flag, says", [
    (["--critic-lr", "inf"], "--critic-lr", "finite"),
    (["--actor-lr", "nan"], "--actor-lr", "finite"),
    (["--target-noise", "nan"], "--target-noise", "finite"),
    (["--bc-weight", "nan"], "--bc-weight", "finite"),
    (["--gamma", "nan"], "--gamma", "finite"),
    (["--exploration-noise", "nan"], "--exploration-noise:", "exploration_noise must"),
    (["--env", "hole_tilt=NaN"], "--env", "hole_tilt must be a finite number"),
    (["--env", "clearance=Infinity"], "--env", "clearance must be a finite number"),
    (["--env", "hole_pos_range=[NaN,0]"], "--env", "hole_pos_range must hold finite numbers"),
    (["--env", "start_qpos=[0,0,0,0,0,-Infinity]"], "--env", "start_qpos must hold finite"),
    (["--env", "clearance=abc"], "--env", "clearance needs a number, got 'abc'"),
    (["--env", "clearance=true"], "--env", "clearance needs a number"),
    (["--env", "solver_iterations=2.5"], "--env", "solver_iterations needs an integer"),
])
def test_nan_inf_and_non_numbers_exit_2_naming_the_field(args, flag, says, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.resolve(args + ["--preset", "cpu", "--out", "/tmp/unused"])
    assert exit_info.value.code == 2
    lines = _lines(capsys.readouterr().err)
    assert len(lines) == 1 and flag in lines[0] and says in lines[0], lines


# ----------------------------------------------------------------------------- checkpoints

@pytest.mark.parametrize("how", ["random_bytes", "truncated", "no_array_metadata", "no_manifest",
                                 "no_meta"])
def test_damaged_latest_step_falls_back_to_the_intact_one(how, base, learner, tmp_path):
    abstract, intact = learner
    run = _copy(base, tmp_path / "run")
    _damage(os.path.join(run, "checkpoints", "6"), how)
    warnings = []
    ckpt = Checkpointer(os.path.join(run, "checkpoints"), 2, 3)
    state, _, meta = ckpt.restore_latest_intact(abstract, warnings.append,
                                                set_aside=os.path.join(run, "checkpoints.damaged"))
    ckpt.close()
    assert meta["chunk"] == 4
    _assert_trees_equal(state, intact[4])
    assert len(warnings) == 1 and "step 6" in warnings[0] and "using step 4" in warnings[0], warnings
    assert _steps(run) == [2, 4]  # set aside, not deleted: the damaged files are still there
    assert [d.split("_")[0] for d in os.listdir(os.path.join(run, "checkpoints.damaged"))] == ["6"]


def test_deleted_checkpoint_metadata_recovers_by_itself(base, learner, tmp_path):
    abstract, intact = learner
    run = _copy(base, tmp_path / "run")
    os.remove(os.path.join(run, "checkpoints", "6", "_CHECKPOINT_METADATA"))
    warnings = []
    ckpt = Checkpointer(os.path.join(run, "checkpoints"), 2, 3)
    state, _, meta = ckpt.restore_latest_intact(abstract, warnings.append)
    ckpt.close()
    assert meta["chunk"] == 6 and not warnings
    _assert_trees_equal(state, intact[6])


def test_eval_load_run_checks_the_actor_and_falls_back(base, learner, tmp_path):
    """eval's partial restore (the actor alone) is checked too: a damaged latest step is reported
    and the previous one used; asked for by --step, the damaged step is one EvalError line."""
    _, intact = learner
    run = _copy(base, tmp_path / "run")
    _damage(os.path.join(run, "checkpoints", "6"), "random_bytes")
    warnings = []
    loaded = load_run(run, warn=warnings.append)
    assert loaded.step == 4
    _assert_trees_equal(loaded.actor_params, intact[4].actor.params)
    assert len(warnings) == 1 and "step 6" in warnings[0] and "using step 4" in warnings[0], warnings
    with pytest.raises(EvalError) as error:
        load_run(run, step=6)
    assert "step 6" in str(error.value) and "\n" not in str(error.value)


def test_nan_weights_in_the_latest_step_fall_back(base, learner, tmp_path):
    abstract, intact = learner
    run = _copy(base, tmp_path / "run")
    _save_modified(run, abstract, 6, 7, _nan_actor)
    warnings = []
    ckpt = Checkpointer(os.path.join(run, "checkpoints"), 2, 3)
    state, _, meta = ckpt.restore_latest_intact(abstract, warnings.append)
    ckpt.close()
    assert meta["chunk"] == 6
    _assert_trees_equal(state, intact[6])
    assert len(warnings) == 1 and "step 7 holds non-finite parameters (actor/params" in warnings[0]


def test_checksum_catches_bytes_that_orbax_reads_back(base, learner, tmp_path):
    """Bytes changed inside an array's data: orbax restores them without complaint (the issue's
    1.6e38 actor weight), the checksum does not. No corruption restores as a different state."""
    abstract, intact = learner
    caught = []
    for i, fraction in enumerate((0.5, 0.3, 0.7, 0.9)):
        run = _copy(base, tmp_path / f"run{i}")
        step_dir = os.path.join(run, "checkpoints", "6")
        big = max(_data_files(step_dir), key=os.path.getsize)
        offset = int(os.path.getsize(big) * fraction)
        with open(big, "r+b") as fh:
            fh.seek(offset)
            flipped = bytes(b ^ 0xFF for b in fh.read(8))
            fh.seek(offset)
            fh.write(flipped)
        ckpt = Checkpointer(os.path.join(run, "checkpoints"), 2, 3)
        try:
            state, _, _ = ckpt.restore(abstract, 6)
        except CheckpointError as e:
            if "does not match its checksum" in str(e):
                caught.append(run)
        else:  # bytes no array uses (orbax keeps superseded b-tree nodes): the state is intact
            _assert_trees_equal(state, intact[6])
        finally:
            ckpt.close()
    assert caught
    # The same damage is invisible to orbax alone.
    raw = ocp.CheckpointManager(os.path.join(caught[0], "checkpoints"))
    out = raw.restore(6, args=ocp.args.Composite(state=ocp.args.StandardRestore(
        jax.tree.map(lambda x: None if x.size == 0 else x,
                     jax.tree.map(ocp.utils.to_shape_dtype_struct, abstract)))))
    raw.close()
    assert not all(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True) for a, b in
                   zip(jax.tree.leaves(out["state"]), jax.tree.leaves(intact[6])))


def test_resume_past_a_damaged_step_equals_the_clean_run(base, learner, jax_cache, tmp_path):
    """The CLI: one warning line naming the damaged step, then the run continues from step 4 and
    ends bit-for-bit where the clean run did."""
    run = _copy(base, tmp_path / "run")
    _damage(os.path.join(run, "checkpoints", "6"), "random_bytes")
    proc = _train(["--out", run, "--max-chunks", "6", *RESUME], jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    warnings = _lines(proc.stderr)  # all of stderr: no traceback of the reads the failure left behind
    assert len(warnings) == 1 and "step 6" in warnings[0] and "using step 4" in warnings[0], proc.stderr
    assert "resuming" in proc.stdout and "from chunk 4" in proc.stdout
    assert _rows(run) == _rows(base)
    abstract, intact = learner
    ckpt = Checkpointer(os.path.join(run, "checkpoints"), 1, 10)
    _assert_trees_equal(ckpt.restore(abstract, 6)[0], intact[6])
    ckpt.close()


def test_abandoned_tensorstore_reads_log_nothing_and_other_futures_still_do(caplog):
    """A failed restore leaves TensorStore reads whose futures nobody awaits; when the collector
    reaches them asyncio logs each with a traceback, which buried the one warning line on CI.
    Those reports are dropped; a future that failed for another reason is still reported."""
    import asyncio
    import gc
    from mjx_assembly.train.checkpoint import quiet_closed_loop_callbacks
    quiet_closed_loop_callbacks()
    loop = asyncio.new_event_loop()

    def abandon(message: str, as_task: bool) -> None:
        if as_task:  # orbax's read coroutines: a finished Task whose exception nobody retrieved
            async def read():
                raise ValueError(message)
            job = loop.create_task(read())
            loop.run_until_complete(asyncio.sleep(0.01))
        else:
            job = loop.create_future()
            job.set_exception(ValueError(message))
        del job
        gc.collect()

    damaged = 'DATA_LOSS: Error reading "x/.zarray" [tensorstore_spec=\'{"driver":"zarr"}\']'
    try:
        with caplog.at_level("ERROR", logger="asyncio"):
            for as_task in (False, True):
                abandon(damaged, as_task)
                assert not [r for r in caplog.records if r.name == "asyncio"], as_task
            for as_task in (False, True):
                abandon("a bug of ours", as_task)
            reports = [r.getMessage() for r in caplog.records if r.name == "asyncio"]
            assert len(reports) == 2, reports
            assert reports[0].startswith("Future exception was never retrieved"), reports
            assert reports[1].startswith("Task exception was never retrieved"), reports
    finally:
        loop.close()


# ---------------------------------------------------------------------- run directories

def test_fresh_run_over_a_run_refused_and_overwrite_starts_over(base, jax_cache, tmp_path, capsys):
    run = _copy(base, tmp_path / "run")
    before = {n: open(os.path.join(run, n)).read() for n in ("config.json", "metrics.jsonl")}
    with pytest.raises(SystemExit) as exit_info:
        train.main(TINY + ["--out", run, "--max-chunks", "2"])
    assert exit_info.value.code == 2
    lines = _lines(capsys.readouterr().err)
    assert len(lines) == 1 and "already holds a run" in lines[0] and "--resume" in lines[0], lines
    assert before == {n: open(os.path.join(run, n)).read() for n in before}  # nothing touched

    # The shipped policies keep their metrics packed: that is a run's record as well.
    packed = str(tmp_path / "packed")
    pack_metrics(base, packed)
    with pytest.raises(SystemExit):
        train.main(TINY + ["--out", packed, "--max-chunks", "2"])
    assert "already holds a run (metrics.jsonl.gz)" in _lines(capsys.readouterr().err)[0]

    # A run killed before its first checkpoint: config.json and rows, no checkpoints/.
    early = str(tmp_path / "early")
    os.makedirs(early)
    for n in ("config.json", "metrics.jsonl"):
        shutil.copy(os.path.join(base, n), early)
    also_early = _copy(early, tmp_path / "also_early")
    with pytest.raises(SystemExit):
        train.main(TINY + ["--out", early, "--max-chunks", "2"])
    assert "already holds a run" in _lines(capsys.readouterr().err)[0]
    proc = _train(TINY + ["--out", early, "--max-chunks", "2", "--overwrite"], jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _rows(early) == _rows(base)[:2]  # not appended to the old rows: a clean start

    # Last: a claim that passed stays locked by this process while the traceback lives.
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--out", also_early, *RESUME])
    assert exit_info.value.code == 2
    lines = _lines(capsys.readouterr().err)
    assert len(lines) == 1 and "no checkpoint yet" in lines[0] and "--overwrite" in lines[0], lines


@pytest.mark.parametrize("case", ["out_is_a_file", "out_not_creatable", "truncated_config",
                                  "edited_config", "not_json_object"])
def test_unusable_run_dirs_exit_2_one_line(case, base, tmp_path, capsys):
    run = _copy(base, tmp_path / "run")
    config = os.path.join(run, "config.json")
    if case == "out_is_a_file":
        args, says = TINY + ["--out", config], "is a file"
    elif case == "out_not_creatable":
        args, says = TINY + ["--out", "/proc/no_such_run"], "cannot create"
    else:
        text = open(config).read()
        if case == "truncated_config":
            text = text[:len(text) // 2]
            says = "unreadable"
        elif case == "edited_config":
            data = json.loads(text)
            data["config"]["num_envz"] = data["config"].pop("num_envs")
            text, says = json.dumps(data), "num_envz"
        else:
            text, says = "[1, 2]", "no 'config' object"
        with open(config, "w") as f:
            f.write(text)
        args = ["--out", run, *RESUME]
    with pytest.raises(SystemExit) as exit_info:
        train.main(args)
    assert exit_info.value.code == 2
    lines = _lines(capsys.readouterr().err)
    assert len(lines) == 1 and says in lines[0], lines


def test_second_writer_refused_and_sigterm_saves_and_exits_0(base, jax_cache, tmp_path):
    """Run A writes; B (fresh or --resume) on the same --out refuses in one line and changes
    nothing; SIGTERM ends A after its chunk with a checkpoint of it, exit 0; A resumes and its rows
    are the clean run's."""
    run = str(tmp_path / "run")
    a = _start(TINY + ["--out", run, "--checkpoint-every", "100000"], jax_cache, str(tmp_path / "a"))
    try:
        _wait_rows(run, 3, a)
        for args in (TINY + ["--out", run], ["--out", run, *RESUME]):
            b = _train(args, jax_cache)
            assert b.returncode == 2, b.stderr[-3000:]
            lines = _lines(b.stderr)
            assert len(lines) == 1 and f"in use by another train.py (pid {a.pid})" in lines[0], lines
        a.send_signal(signal.SIGTERM)
        assert a.wait(timeout=60) == 0, _logs(a)
    finally:
        if a.poll() is None:
            a.kill()
    stdout, stderr = _logs(a)
    assert "stopped by SIGTERM" in stdout and len(_lines(stderr, "SIGTERM")) == 1, (stdout, stderr)
    rows = _rows(run)
    chunks = [r["chunk"] for r in rows]
    assert chunks == list(range(1, len(chunks) + 1))
    assert _steps(run) == [chunks[-1]]  # only the SIGTERM save (checkpoint_every is huge)
    assert rows[:6] == _rows(base)[:len(rows[:6])]  # one writer: the clean run's rows

    proc = _train(["--out", run, "--max-chunks", str(chunks[-1] + 1), *RESUME], jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"from chunk {chunks[-1]}" in proc.stdout
    assert [r["chunk"] for r in _rows(run)] == list(range(1, chunks[-1] + 2))


def test_a_repeated_sigterm_is_one_request_and_a_later_one_exits_at_once(jax_cache, tmp_path):
    """GNU timeout signals the process and then its group, and both can arrive: a second SIGTERM
    right after the first still ends the run after its chunk with a checkpoint, exit 0. One sent
    after ``repeat_window`` exits at once."""
    run = str(tmp_path / "run")
    proc = _start(TINY + ["--out", run, "--checkpoint-every", "100000"], jax_cache, str(tmp_path / "p"))
    try:
        _wait_rows(run, 2, proc)
        proc.send_signal(signal.SIGTERM)
        # The kernel merges a signal sent while the same one is pending: wait for the first to be
        # taken (its line), then send the second while the chunk and its save are still running.
        end = time.time() + 30
        while "SIGTERM: stopping" not in _logs(proc)[1]:
            assert time.time() < end and proc.poll() is None, _logs(proc)
            time.sleep(0.001)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0, _logs(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    stdout, stderr = _logs(proc)
    assert "stopped by SIGTERM" in stdout and "exiting now" not in stderr, (stdout, stderr)
    assert _steps(run) == [len(_rows(run))]

    probe = textwrap.dedent("""
        import os, signal, time
        from mjx_assembly.train.rundir import TermSignal
        term = TermSignal("probe", repeat_window=0.2).install()
        os.kill(os.getpid(), signal.SIGTERM)
        while not term.requested:
            time.sleep(0.01)
        time.sleep(0.4)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10)
        print("still running")
    """)
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == TermSignal.EXIT_AT_ONCE, (out.stdout, out.stderr)
    assert len(_lines(out.stderr, "second SIGTERM: exiting now")) == 1, out.stderr


def test_kill_9_at_random_points_of_the_saves(base, jax_cache, tmp_path):
    """A checkpoint every chunk, so most kills land inside an (asynchronous) save. After each kill
    the run resumes (the lock died with the process) from the newest checkpoint on disk, at most
    two chunks behind its last row, and in the end its rows are consecutive and the clean run's."""
    rng = random.Random(16)
    run = str(tmp_path / "run")
    args = TINY + ["--out", run, "--checkpoint-every", "1"]
    for attempt in range(3):
        before = len(_rows(run))
        proc = _start(args if attempt == 0 else ["--out", run, *RESUME], jax_cache,
                      str(tmp_path / f"p{attempt}"))
        try:
            _wait_rows(run, before + 1, proc)
            end = time.time() + 60
            while not os.path.isdir(os.path.join(run, "checkpoints")) or not _steps(run):
                assert time.time() < end and proc.poll() is None, _logs(proc)
                time.sleep(0.01)  # a run killed before its first save can only start over
            time.sleep(rng.uniform(0.0, 0.4))
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        if attempt:
            stdout, stderr = _logs(proc)
            assert not _lines(stderr, "warning"), stderr  # a kill never leaves a damaged step
            resumed_from = int(stdout.split("from chunk ")[1].split()[0])
            assert resumed_from == newest and written - resumed_from <= 2, (written, newest, stdout)
        written, newest = len(_rows(run)), max(_steps(run))
        assert written > before
    clean = _rows(base)
    final = max(written + 1, len(clean))  # three quick kills may leave fewer rows than the clean run
    proc = _train(["--out", run, "--max-chunks", str(final), *RESUME], jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"from chunk {newest}" in proc.stdout
    rows = _rows(run)
    assert [r["chunk"] for r in rows] == list(range(1, final + 1))
    assert rows[:len(clean)] == clean


# ------------------------------------------------------------------------- divergence, NaN

def test_divergence_stops_with_the_last_finite_checkpoint(base, learner, jax_cache, tmp_path):
    """NaN rewards in the replay (a checkpoint with valid checksums) make the first update's losses
    and then the parameters non-finite: train.py names the chunk, keeps the last finite checkpoint
    as the newest one and exits 1; metrics.jsonl counts the NaN actions that followed."""
    abstract, _ = learner
    run = _copy(base, tmp_path / "run")

    def nan_rewards(state):
        data = state.replay.data
        return state._replace(replay=state.replay._replace(
            data=data._replace(reward=jnp.full_like(data.reward, jnp.nan))))

    _save_modified(run, abstract, 6, 7, nan_rewards)
    proc = _train(["--out", run, "--max-chunks", "12", *RESUME], jax_cache)
    assert proc.returncode == 1, proc.stderr[-3000:]
    errors = _lines(proc.stderr, "error")
    assert len(errors) == 1 and "non-finite losses and network parameters in chunk 8" in errors[0] \
        and "Last finite checkpoint: step 7" in errors[0], proc.stderr
    assert _steps(run)[-1] == 7
    last = json.loads(open(os.path.join(run, "metrics.jsonl")).readlines()[-1])
    assert last["chunk"] == 8 and last["nonfinite_loss_steps"] > 0 and last["nonfinite_params"] == 1
    assert last["nan_action_steps"] > 0
    assert all(r["nan_action_steps"] == 0 and r["nonfinite_params"] == 0 for r in _rows(base))


def test_eval_nan_actor_and_never_overwrites(base, learner, jax_cache, tmp_path):
    """An actor with NaN weights: by default eval reports its step and uses the previous one; asked
    for by --step it runs, and every trial is a nan_action in eval.json, eval.md and trials.csv.
    A second eval into the same --out is refused (the first is untouched) unless --overwrite; no
    --out writes a new folder under runs/eval/."""
    abstract, _ = learner
    run = _copy(base, tmp_path / "policy")
    _save_modified(run, abstract, 6, 7, _nan_actor)
    cwd = str(tmp_path / "cwd")
    os.makedirs(cwd)
    out = os.path.join(cwd, "first")
    common = ["--checkpoint", run, "--trials", "2", "--max-steps", "8", "--chunk-steps", "8"]

    proc = _eval(common + ["--step", "7", "--out", out], jax_cache, cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(_lines(proc.stderr, "non-finite parameters")) == 1, proc.stderr
    result = json.load(open(os.path.join(out, "eval.json")))["results"][0]
    assert result["checkpoint_step"] == 7
    assert result["summary"]["failures"]["nan_action"] == 2 and result["summary"]["nan_action_rate"] == 1.0
    assert "NaN action" in open(os.path.join(out, "eval.md")).read()
    assert "nan_action" in open(os.path.join(out, "trials.csv")).read()
    first = {n: open(os.path.join(out, n)).read() for n in ("eval.json", "eval.md", "trials.csv")}

    proc = _eval(common + ["--out", out], jax_cache, cwd)
    assert proc.returncode == 2
    lines = _lines(proc.stderr)
    assert len(lines) == 1 and "already holds an evaluation" in lines[0] and "--overwrite" in lines[0]
    assert first == {n: open(os.path.join(out, n)).read() for n in first}

    proc = _eval(common, jax_cache, cwd)  # no --out, default step: falls back past step 7
    assert proc.returncode == 0, proc.stderr[-3000:]
    warnings = _lines(proc.stderr, "warning")
    assert len(warnings) == 1 and "step 7" in warnings[0] and "using step 6" in warnings[0], proc.stderr
    made = os.listdir(os.path.join(cwd, "runs", "eval"))
    assert len(made) == 1 and made[0].startswith("policy_"), made
    result = json.load(open(os.path.join(cwd, "runs", "eval", made[0], "eval.json")))["results"][0]
    assert result["checkpoint_step"] == 6 and result["summary"]["failures"]["nan_action"] == 0
    assert first == {n: open(os.path.join(out, n)).read() for n in first}

    proc = _eval(common + ["--out", out, "--overwrite"], jax_cache, cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.load(open(os.path.join(out, "eval.json")))["results"][0]["checkpoint_step"] == 6
