"""The scene's contact geometry: the free clearance is the physical 0.8 mm for both holes."""

import math

import mujoco
import numpy as np
import pytest

from mjx_assembly import scene
from mjx_assembly.config import EnvConfig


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
