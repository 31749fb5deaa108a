"""Offscreen rendering on CPU: frames are not blank, the panel is drawn, GIFs are written."""


import numpy as np
from PIL import Image
import pytest

from mjx_assembly import make_env
from mjx_assembly.eval.policies import expert_policy
from mjx_assembly.viz import video


@pytest.fixture(scope="module")
def gl_backend():
    # Probe in a subprocess (EGL through Mesa's llvmpipe, or OSMesa) before mujoco makes a context.
    try:
        return video.select_gl_backend()
    except video.RenderError as e:
        pytest.skip(f"no OpenGL backend can be loaded here: {e}")


@pytest.fixture(scope="module")
def env():
    return make_env(task="square", backend="kinematic")


def _frames(env, poses, camera="closeup"):
    renderer = video.FrameRenderer(env, width=160, height=120, camera=camera)
    try:
        mocap_pos = np.asarray(env.config.hole_pos, np.float32)[None]
        mocap_quat = np.array([[1.0, 0.0, 0.0, 0.0]])
        return [renderer.render(q, mocap_pos, mocap_quat) for q in poses]
    finally:
        renderer.close()


def test_rendered_frames_are_not_blank(gl_backend, env):
    poses = [np.zeros(6), np.array([0.3, -0.2, 0.2, 0.0, 0.3, 0.0]), np.array([-0.3, 0.2, -0.1, 0.4, 0.0, 0.2])]
    frames = _frames(env, poses, camera="overview")
    assert all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for f in frames)
    assert not any(video.frame_is_blank(f) for f in frames)
    # The arm moved between poses, so the images differ.
    assert np.abs(frames[0].astype(int) - frames[1].astype(int)).mean() > 1.0
    closeup = _frames(env, poses[:1])[0]
    assert not video.frame_is_blank(closeup)


def test_panel_and_gif(gl_backend, env, tmp_path):
    image = _frames(env, [np.zeros(6)])[0]
    lines = [("R_g  +0.000", 0.0, 5.0, (120, 200, 120)), ("force rate 10 N/s", 10.0, 50.0, (230, 120, 60))]
    history = {"force": (np.array([0.0, 10.0, 20.0]), 50.0), "torque": (np.array([0.0, 0.1, 0.3]), 0.5)}
    frame = video.compose_frame(image, lines, ["title", "step 1"], history, panel_width=200,
                                banner="success after 1.0 s")
    assert frame.shape == (120, 360, 3)
    panel = frame[:, 160:]
    assert not video.frame_is_blank(panel, min_std=2.0)  # text and bars were drawn
    path = video.write_video(str(tmp_path / "x.gif"), [frame, np.zeros_like(frame), frame], fps=5)

    with Image.open(path) as gif:
        assert gif.n_frames == 3 and gif.size == (360, 120)
        decoded = []
        for i in range(3):
            gif.seek(i)
            decoded.append(np.asarray(gif.convert("RGB"), dtype=int))
    # Frames stored as their change from the one before (optimize) still decode whole.
    assert np.array_equal(decoded[0], decoded[2]) and not decoded[1].any()
    assert np.abs(decoded[0] - frame).mean() < 8  # only the palette's quantization


def test_render_rollouts_of_the_expert(gl_backend, env, tmp_path):
    """The full path: a 3-step deterministic rollout of the expert, rendered with the panel."""
    path = video.render_rollouts(env, expert_policy(env), str(tmp_path / "r.gif"), trials=1,
                                 max_steps=3, chunk_steps=3, width=160, height=120, title="expert")

    with Image.open(path) as gif:
        # 3 steps + the last one held for the outcome banner.
        assert gif.n_frames >= 3
        gif.seek(1)
        assert not video.frame_is_blank(np.asarray(gif.convert("RGB")))


def test_bad_video_path(tmp_path):
    with pytest.raises(video.RenderError, match=".gif or .mp4"):
        video.write_video(str(tmp_path / "x.avi"), [np.zeros((4, 4, 3), np.uint8)])
