"""The scene's contact geometry: the free clearance is the physical 0.8 mm for both holes."""

import math

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_assembly.env import kinematics, rewards, scene
from mjx_assembly.env.config import EnvConfig


def _min_distance(model, data, offset, shaft_rot=np.eye(3)):
    """Smallest distance from the shaft geom, placed at ``offset`` in the hole frame, to any hole geom."""
    mujoco.mj_kinematics(model, data)
    shaft = model.geom("shaft").id
    hole_body = model.body("hole").id
    hole_pos = data.xpos[hole_body]
    hole_rot = data.xmat[hole_body].reshape(3, 3)
    data.geom_xpos[shaft] = hole_pos + hole_rot @ offset
    data.geom_xmat[shaft] = (hole_rot @ shaft_rot).ravel()
    best = np.inf
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == hole_body and model.geom_conaffinity[g]:
            fromto = np.zeros(6)
            best = min(best, mujoco.mj_geomDistance(model, data, shaft, g, 0.05, fromto))
    return best


def _scene(task):
    """Model, data and the shaft geom's half length (the tip is that far below the geom centre)."""
    model = scene.build_model(EnvConfig(task=task))
    half_length = model.geom_size[model.geom("shaft").id][2 if task == "square" else 1]
    return model, mujoco.MjData(model), half_length


@pytest.mark.parametrize("task", ["square", "round"])
def test_free_clearance_is_0p8_mm(task):
    model, data, half_length = _scene(task)
    depth = 0.05 - half_length  # the geom centre sits this far below the entrance when the tip is 50 mm deep
    centred = _min_distance(model, data, np.array([0, 0, -depth]))
    assert centred == pytest.approx(0.0004, abs=2e-5)
    directions = [0.0, math.pi / 2, math.pi] if task == "square" else np.linspace(0, 2 * math.pi, 49)
    for angle in directions:
        unit = np.array([math.cos(angle), math.sin(angle), 0.0])
        assert _min_distance(model, data, np.array([0, 0, -depth]) + 0.00038 * unit) > 0, angle
        # Past the 0.4 mm per side (plus the 3 um scallop of the capsule ring) the shaft touches.
        assert _min_distance(model, data, np.array([0, 0, -depth]) + 0.00041 * unit) < 0, angle


def test_round_ring_scallop_is_tiny():
    play = scene.round_hole_max_play(0.02, 0.0004)
    assert 0.0004 <= play < 0.000405


def test_only_shaft_hole_pairs_collide():
    for task in ("square", "round"):
        model = scene.build_model(EnvConfig(task=task))
        colliding = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
        bodies = {model.body(model.geom_bodyid[g]).name for g in colliding}
        assert bodies == {"shaft", "hole"}


def test_scene_xml_roundtrip(tmp_path):
    spec = scene.build_spec(EnvConfig(task="round"))
    path = tmp_path / "scene.xml"
    path.write_text(spec.to_xml())
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu == 6 and model.nsensor == 2


@pytest.mark.parametrize("task", ["square", "round"])
def test_bottom_stops_the_tip_at_the_hole_depth(task):
    model, data, half_length = _scene(task)
    for tip_depth, touching in ((0.0995, False), (0.1005, True)):
        centre = np.array([0, 0, -(tip_depth - half_length)])
        assert (_min_distance(model, data, centre) < 0) == touching, (task, tip_depth)


@pytest.mark.parametrize("task", ["square", "round"])
def test_kinematic_wall_test_matches_mujoco_contact(task):
    """The kinematic backend's rigid contact test (rewards.wall_contact) against MuJoCo's own
    distance between the shaft and the hole geoms, on random poses near and in the bore."""
    model, data, half_length = _scene(task)
    config = EnvConfig(task=task, backend="kinematic")
    rng = np.random.default_rng(0)
    agree, near_boundary = 0, 0
    n = 300
    for _ in range(n):
        tip = np.array([*rng.uniform(-0.0006, 0.0006, 2), -rng.uniform(-0.003, 0.099)])
        axis = rng.normal(size=3)
        rot_vec = axis / np.linalg.norm(axis) * math.radians(rng.uniform(0.0, 1.5))
        quat = np.asarray(kinematics.axis_angle_quaternion(rot_vec / (np.linalg.norm(rot_vec) + 1e-12),
                                                           np.linalg.norm(rot_vec)))
        rot = np.asarray(kinematics.quaternion_to_rotation(jnp.asarray(quat)), np.float64)
        # The geom centre sits half_length back up the shaft (frame M's +z) from the tip.
        distance = _min_distance(model, data, tip + rot @ np.array([0, 0, half_length]), rot)
        geo = rewards.geometry(jnp.asarray(tip, jnp.float32), jnp.asarray(rot, jnp.float32),
                               jnp.zeros(3), jnp.eye(3), config)
        predicted = bool(rewards.wall_contact(geo, jnp.asarray(rot, jnp.float32), jnp.eye(3), config))
        if predicted == (distance < 0):
            agree += 1
        else:
            # Disagreement only within a few micrometres of touching (float32 poses, the round
            # ring's 3.5 µm scallop, the 128-gon rim).
            assert abs(distance) < 1.5e-5, (tip, rot_vec, distance, predicted)
            near_boundary += 1
    assert agree >= 0.97 * n, (agree, near_boundary)
