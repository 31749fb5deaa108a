"""python -m mjx_assembly.view: the GIF where no display exists, the viewer replay where one does."""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco.viewer
import numpy as np
from PIL import Image
import pytest

from mjx_assembly import make_env
from mjx_assembly.env import scene
from mjx_assembly.viz import view

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SHIPPED = os.path.join(ROOT, "checkpoints", "dmddpg_square")


def test_view_writes_a_gif_without_a_display(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "mjx_assembly.view", "--checkpoint", SHIPPED],
                          cwd=str(tmp_path), capture_output=True, text=True, timeout=600,
                          env={**env, "PYTHONPATH": ROOT})
    if proc.returncode == 2 and "OpenGL" in proc.stderr:
        pytest.skip(f"no offscreen OpenGL here: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "no display found" in proc.stdout and "wrote dmddpg_square_rollout.gif" in proc.stdout

    with Image.open(tmp_path / "dmddpg_square_rollout.gif") as gif:
        assert gif.n_frames > 50  # the whole insertion (about 100 steps), then the held last frame


def test_view_replays_the_rollout_in_the_viewer(monkeypatch):
    """The interactive path with mujoco.viewer replaced by a stand-in that closes after a while:
    every live step of the trace reaches the viewer, with the trace's joint angles."""
    env = make_env(task="square", backend="kinematic")
    steps = 5
    qpos = np.random.default_rng(0).uniform(-0.3, 0.3, (1, steps + 2, 6)).astype(np.float32)
    traces = {"live": np.array([[True] * steps + [False, False]]), "qpos": qpos,
              "mocap_pos": np.tile(np.asarray(env.config.hole_pos, np.float32), (1, steps + 2, 1)),
              "mocap_quat": np.tile(np.array([1.0, 0, 0, 0], np.float32), (1, steps + 2, 1))}
    seen = []

    class FakeViewer:
        def __init__(self, model, data):
            self.data = data

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def is_running(self):
            return len(seen) < steps

        def sync(self):
            adr = [env.mj_model.jnt_qposadr[env.mj_model.joint(n).id] for n in scene.JOINT_NAMES]
            seen.append(self.data.qpos[adr].copy())

    monkeypatch.setattr(mujoco.viewer, "launch_passive", FakeViewer)
    monkeypatch.setattr(view.time, "sleep", lambda s: None)
    view.play(env, traces, {}, trials=1)
    np.testing.assert_allclose(np.stack(seen), qpos[0, :steps], atol=1e-6)


def test_view_help_is_clean():
    proc = subprocess.run([sys.executable, "-m", "mjx_assembly.view", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": ROOT})
    assert proc.returncode == 0 and "--checkpoint" in proc.stdout
    assert "warp" not in (proc.stdout + proc.stderr).lower()
