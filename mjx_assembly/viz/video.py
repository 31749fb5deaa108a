"""Offscreen rollout videos: ``mujoco.Renderer`` frames with the reward terms and F/T rates beside.

The rollout is the evaluation's own (``eval.rollout.rollout(record=True)``): the same deterministic
policy and the same first-episode bookkeeping, with a per-step trace of joint angles, hole pose,
reward terms and force/torque rates. Frames are rendered afterwards on the host from that trace
(``mj_forward`` of the joint angles), so the rendering never touches the jitted rollout.

OpenGL: ``MUJOCO_GL`` decides the backend and mujoco reads it at import time. If it is unset,
:func:`select_gl_backend` probes the headless backends in a subprocess (EGL first with a GPU,
OSMesa first without; Mesa's EGL also renders on a CPU through llvmpipe), sets it, and points the
already imported mujoco at it (no GL context exists until a ``Renderer`` is made).
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any, Sequence

import imageio.v2 as imageio
import jax
import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mjx_assembly.console import RolloutProgress, Ticker
from mjx_assembly.env.scene import JOINT_NAMES
from mjx_assembly.eval.rollout import rollout
from mjx_assembly.names import OUTCOMES, REWARD_TERMS

GL_ENV = "MUJOCO_GL"
_HEADLESS = ("egl", "osmesa")


class RenderError(Exception):
    """No usable OpenGL backend, or a video cannot be written; the message is one line."""


def _probe(backend: str) -> str | None:
    """None if ``backend`` renders a tiny scene in a fresh process, else the error's last line."""
    code = ("import mujoco\n"
            "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
            "r = mujoco.Renderer(m, 16, 16)\n"
            "d = mujoco.MjData(m); mujoco.mj_forward(m, d); r.update_scene(d); r.render(); r.close()\n")
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                              timeout=120)
    except subprocess.TimeoutExpired:
        return "timed out"
    if proc.returncode == 0:
        return None
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {proc.returncode}"


def _has_gpu() -> bool:
    return os.path.exists("/dev/nvidia0") or os.path.exists("/proc/driver/nvidia")


def select_gl_backend(candidates: Sequence[str] | None = None) -> str:
    """Make sure an offscreen GL backend is set up; returns its name ('egl' or 'osmesa').

    A ``MUJOCO_GL`` already set is respected. Otherwise each candidate is probed in a subprocess and
    the first that renders is put into ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``). If mujoco is
    already imported, its GL context class is switched to the chosen backend as well.
    """
    current = os.environ.get(GL_ENV, "").strip().lower()
    if current:
        return current
    order = candidates or (("egl", "osmesa") if _has_gpu() else ("osmesa", "egl"))
    errors = []
    for backend in order:
        error = _probe(backend)
        if error is None:
            os.environ[GL_ENV] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            _patch_imported_mujoco(backend)
            return backend
        errors.append(f"{backend}: {error}")
    raise RenderError("no offscreen OpenGL backend works here (" + "; ".join(errors) + "); install "
                      "libegl1 (EGL) or libosmesa6 (OSMesa), or set MUJOCO_GL")


def _patch_imported_mujoco(backend: str) -> None:
    """mujoco picked its GL context class at import; point it at ``backend`` if it came first."""
    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    if module is None:
        return
    # Here, not at the top: each of these imports PyOpenGL for its own platform.
    if backend == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    module.GLContext = GLContext


# ------------------------------------------------------------------------------------- rendering

def _panel_font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: bitmap font only
        return ImageFont.load_default()


def _bar(draw, x: int, y: int, width: int, value: float, scale: float, color, height: int = 6) -> None:
    """A horizontal bar of ``value / scale`` (clipped to ±1), centred for signed values."""
    draw.rectangle([x, y, x + width, y + height], outline=(90, 90, 90))
    frac = float(np.clip(value / scale if scale else 0.0, -1.0, 1.0))
    mid = x + width // 2
    end = mid + int(frac * width / 2)
    draw.rectangle([min(mid, end), y + 1, max(mid, end), y + height - 1], fill=color)


def compose_frame(image: np.ndarray, lines: list[tuple[str, float | None, float, tuple]],
                  header: list[str], history: dict[str, tuple[np.ndarray, float]] | None = None,
                  panel_width: int = 280, banner: str | None = None,
                  banner_color: tuple = (40, 160, 60)) -> np.ndarray:
    """The rendered ``image`` with a side panel: header text, labelled bars, F/T rate history."""
    h, w = image.shape[:2]
    canvas = Image.new("RGB", (w + panel_width, h), (24, 24, 28))
    canvas.paste(Image.fromarray(image), (0, 0))
    draw = ImageDraw.Draw(canvas)
    font = _panel_font(12)
    x0, y = w + 8, 6
    for text in header:
        draw.text((x0, y), text, fill=(235, 235, 235), font=font)
        y += 15
    y += 4
    bar_x, bar_w = w + panel_width - 100, 90
    for label, value, scale, color in lines:
        draw.text((x0, y), label, fill=(210, 210, 210), font=font)
        if value is not None:
            _bar(draw, bar_x, y + 4, bar_w, value, scale, color)
        y += 15
    if history:
        # Force and torque rate so far, each as a fraction of its collision limit (dashed at 1).
        top, bottom = y + 6, h - 8
        if bottom - top > 30:
            draw.text((x0, top), "F/T rate / limit (history)", fill=(200, 200, 200), font=font)
            top += 16
            draw.rectangle([x0, top, w + panel_width - 8, bottom], outline=(90, 90, 90))
            width = w + panel_width - 8 - x0
            for name, (values, limit) in history.items():
                color = (230, 120, 60) if name.startswith("force") else (90, 160, 230)
                if len(values) < 2:
                    continue
                frac = np.clip(np.asarray(values) / limit, 0.0, 1.2) / 1.2
                xs = x0 + np.linspace(0, width, len(values))
                ys = bottom - frac * (bottom - top)
                draw.line(list(zip(xs.tolist(), ys.tolist())), fill=color, width=1)
            limit_y = bottom - (bottom - top) / 1.2
            for xd in range(x0, w + panel_width - 8, 8):
                draw.line([(xd, limit_y), (xd + 3, limit_y)], fill=(200, 60, 60))
    if banner:
        draw.rectangle([0, h - 26, w, h], fill=banner_color)
        draw.text((8, h - 21), banner, fill=(255, 255, 255), font=_panel_font(14))
    return np.asarray(canvas)


class FrameRenderer:
    """Renders a trace step by step through ``mujoco.Renderer`` (call :meth:`close` when done)."""

    def __init__(self, env, width: int = 400, height: int = 300, camera: str = "closeup"):
        self.env = env
        self.model = env.mj_model
        names = [self.model.camera(i).name for i in range(self.model.ncam)]
        if camera not in names:
            raise RenderError(f"camera {camera!r} not in the scene (has {', '.join(names)})")
        self.camera = camera
        self.data = mujoco.MjData(self.model)
        try:
            self.renderer = mujoco.Renderer(self.model, height, width)
        except Exception as e:  # mujoco raises several kinds when GL is missing
            raise RenderError(f"cannot create an offscreen renderer with MUJOCO_GL="
                              f"{os.environ.get(GL_ENV, '')!r}: {' '.join(str(e).split())[:200]}") from None

    def render(self, qpos: np.ndarray, mocap_pos: np.ndarray, mocap_quat: np.ndarray) -> np.ndarray:
        qpos = np.asarray(qpos)
        if qpos.shape[0] == self.model.nq:
            self.data.qpos[:] = qpos
        else:  # only the six arm joints in the trace
            adr = [self.model.jnt_qposadr[self.model.joint(n).id] for n in JOINT_NAMES]
            self.data.qpos[adr] = qpos
        self.data.mocap_pos[:] = np.asarray(mocap_pos).reshape(self.data.mocap_pos.shape)
        self.data.mocap_quat[:] = np.asarray(mocap_quat).reshape(self.data.mocap_quat.shape)
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


def trial_frames(renderer: FrameRenderer, traces: dict[str, np.ndarray], records: dict[str, np.ndarray],
                 trial: int, title: str = "", hold_frames: int = 10,
                 max_frames: int | None = None) -> list[np.ndarray]:
    """Frames of one trial's first episode, with the panel; the last frame is held with the outcome."""
    cfg = renderer.env.config
    live = np.flatnonzero(traces["live"][trial])
    if max_frames is not None:
        live = live[:max_frames]
    outcome = next((o for o in OUTCOMES if records[o][trial]), "running")
    terms = [t for t in REWARD_TERMS if f"reward/{t}" in traces]
    frames, ret = [], 0.0
    force_hist, torque_hist = [], []
    for n, k in enumerate(live):
        image = renderer.render(traces["qpos"][trial, k], traces["mocap_pos"][trial, k],
                                traces["mocap_quat"][trial, k])
        reward = float(traces["reward"][trial, k])
        ret += reward
        force, torque = float(traces["force_rate"][trial, k]), float(traces["torque_rate"][trial, k])
        force_hist.append(force)
        torque_hist.append(torque)
        header = [title, f"trial {trial}  step {n + 1}  t = {(n + 1) * cfg.control_dt:.1f} s",
                  f"reward {reward:+.2f}   return {ret:+.1f}"]
        lines = [(f"{t:<12}{float(traces[f'reward/{t}'][trial, k]):+8.3f}",
                  float(traces[f"reward/{t}"][trial, k]), 5.0, (120, 200, 120)) for t in terms]
        lines += [
            (f"force rate  {force:7.2f} N/s", force, cfg.force_rate_limit, (230, 120, 60)),
            (f"torque rate {torque:7.3f} N·m/s", torque, cfg.torque_rate_limit, (90, 160, 230)),
            (f"lateral     {1e3 * float(traces['lateral_error'][trial, k]):7.2f} mm", None, 1.0, ()),
            (f"orientation {np.degrees(float(traces['orientation_error'][trial, k])):7.2f} deg", None, 1.0, ()),
            (f"depth       {1e3 * float(traces['depth'][trial, k]):7.1f} mm", None, 1.0, ()),
        ]
        last = n == len(live) - 1
        banner = None
        if last:
            banner = f"{outcome.replace('_', ' ')} after {(n + 1) * cfg.control_dt:.1f} s"
        history = {"force": (np.asarray(force_hist), cfg.force_rate_limit),
                   "torque": (np.asarray(torque_hist), cfg.torque_rate_limit)}
        color = (40, 160, 60) if outcome == "success" else (180, 50, 50)
        frame = compose_frame(image, lines, header, history, banner=banner, banner_color=color)
        frames.append(frame)
        if last:
            frames += [frame] * hold_frames
    return frames


def write_video(path: str, frames: list[np.ndarray], fps: int = 10) -> str:
    """Write ``frames`` as .gif (Pillow) or .mp4 (imageio + ffmpeg)."""
    if not frames:
        raise RenderError("no frames to write")
    ext = os.path.splitext(path)[1].lower()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if ext == ".gif":
        images = [Image.fromarray(f) for f in frames]
        # One shared adaptive palette keeps the colors steady between frames. It has 255 colors so
        # that Pillow's optimize pass can use the 256th as transparency for the pixels a frame
        # leaves unchanged: the same frames in a file about 6x smaller (a 239-frame MJX rollout,
        # 5.3 MB -> 0.83 MB).
        palette = images[0].quantize(colors=255, method=Image.Quantize.MEDIANCUT)
        images = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0,
                       optimize=True)
        return path
    if ext == ".mp4":
        try:
            writer = imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8)
        except Exception as e:  # no ffmpeg backend installed
            raise RenderError(f"writing .mp4 needs imageio-ffmpeg (pip install imageio-ffmpeg) or "
                              f"use .gif ({' '.join(str(e).split())[:150]})") from None
        with writer:
            for f in frames:
                writer.append_data(f)
        return path
    raise RenderError(f"video file must end in .gif or .mp4, got {path!r}")


def render_rollouts(env, policy, path: str, trials: int = 2, seed: int = 0, max_steps: int | None = None,
                    camera: str = "closeup", fps: int = 10, width: int = 400, height: int = 300,
                    title: str = "", chunk_steps: int = 25, progress: str | None = None) -> str:
    """Roll out ``trials`` first episodes of ``policy`` and write them one after another to ``path``.

    ``progress``: a label for a compile line and progress bar over the rollout, then a line while
    the frames render (an MJX rollout compiles for a minute or so on a CPU, silently otherwise)."""
    select_gl_backend()
    max_steps = max_steps or env.config.max_episode_steps
    keys = jax.random.split(jax.random.PRNGKey(seed), trials)
    bar = None
    if progress is not None:
        bar = RolloutProgress(progress, -(-max_steps // chunk_steps) * chunk_steps)
    try:
        records, traces = rollout(env, policy, keys, max_steps, chunk_steps=chunk_steps,
                                  record=True, on_chunk=bar.update if bar else None)
    finally:
        if bar is not None:
            bar.close()
    renderer = FrameRenderer(env, width=width, height=height, camera=camera)
    ticker = Ticker(f"{progress}: rendering {trials} rollout(s)").start() if progress else None
    try:
        frames = []
        for i in range(trials):
            frames += trial_frames(renderer, traces, records, i, title=title)
    finally:
        renderer.close()
        if ticker is not None:
            ticker.stop()
    return write_video(path, frames, fps=fps)


def frame_is_blank(frame: np.ndarray, min_std: float = 5.0) -> bool:
    """True if an image is (nearly) one flat color: what a failed GL context renders."""
    return float(np.asarray(frame, np.float32).std()) < min_std


__all__: list[Any] = ["RenderError", "select_gl_backend", "FrameRenderer", "compose_frame",
                      "trial_frames", "write_video", "render_rollouts", "frame_is_blank"]
