"""Builds the assembly scene with ``mujoco.MjSpec``: the BA006N arm of ``models/ba006n.xml``, a wrist
force/torque sensor, the shaft and a hole whose sizes come from :class:`EnvConfig`.

Contact geometry is chosen for what MJX's JAX implementation supports:
- square: a box shaft against five box slabs (box-box);
- round: a cylinder shaft against a ring of vertical capsules and a floor of horizontal capsules
  (cylinder-capsule only); MJX has no cylinder-box, and its cylinder-plane contact misfired. ``ROUND_RING_CAPSULES`` capsules of radius
  ``ROUND_RING_RADIUS`` leave a free radial play of clearance/2 between capsules and at most
  ``round_hole_max_play`` between them (0.403 mm for 0.4 mm nominal): the physical 0.8 mm.
  Their hemispherical tops give the entrance a 5 mm rounded lip.

Only the shaft collides (contype 1, conaffinity 0) and only the hole is hit (contype 0,
conaffinity 1): arm links carry mass and inertia but no collision, so MJX only tests shaft-hole pairs.

``python -m mjx_assembly.env.scene --task square --out scene.xml`` writes the scene for the MuJoCo viewer.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import mujoco
import numpy as np

from mjx_assembly.env.config import EnvConfig
from mjx_assembly.env.kinematics import TIP_OFFSET

MODELS_DIR = Path(os.environ.get("MJX_ASSEMBLY_MODELS", Path(__file__).resolve().parents[2] / "models"))
ARM_XML = MODELS_DIR / "ba006n.xml"

SENSOR_THICKNESS = 0.025
"""The F/T sensor disc between flange and shaft, m; the shaft proper is TIP_OFFSET minus this."""
SHAFT_MASS = 0.2
SENSOR_MASS = 0.1
WALL_THICKNESS = 0.04
ROUND_RING_CAPSULES = 24
ROUND_RING_RADIUS = 0.005
ROUND_FLOOR_CAPSULES = 5
# Stiffer than MuJoCo's default (0.02 s): keeps penetration well under the 0.4 mm gap at the
# forces that jam a shaft; requires physics_dt <= 0.005.
CONTACT_SOLREF = (0.01, 1.0)

JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
ACTUATOR_NAMES = tuple(f"servo{i}" for i in range(1, 7))


def round_hole_max_play(shaft_radius: float, gap: float, n: int = ROUND_RING_CAPSULES,
                        r_capsule: float = ROUND_RING_RADIUS) -> float:
    """Largest radial travel of a centred cylinder before it touches the capsule ring.

    Worst direction is midway between two capsules: solve |c - δ e| = shaft_radius + r_capsule for δ.
    """
    ring = shaft_radius + gap + r_capsule
    half = math.pi / n
    reach = shaft_radius + r_capsule
    return ring * math.cos(half) - math.sqrt(reach**2 - (ring * math.sin(half)) ** 2)


def build_spec(config: EnvConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(ARM_XML))
    spec.modelname = f"ba006n_{config.task}_hole"
    opt = spec.option
    opt.timestep = config.physics_dt
    # implicitfast treats the stiff joint damping implicitly; Newton converges in few iterations for
    # the handful of shaft-hole contacts, and MJX runs every env to the slowest one.
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.iterations = config.solver_iterations
    opt.ls_iterations = config.solver_ls_iterations

    _add_shaft(spec, config)
    _add_hole(spec, config)
    _add_surroundings(spec, config)
    return spec


def _add_shaft(spec: mujoco.MjSpec, config: EnvConfig) -> None:
    flange = spec.body("link6")
    # The shaft body carries frame M's orientation (flange frame turned π about x), so the shaft
    # extends along its -z and an aligned shaft has the same orientation as the hole frame.
    shaft = flange.add_body(name="shaft", quat=[0.0, 1.0, 0.0, 0.0], gravcomp=1.0)
    shaft.add_site(name="ft_sensor", size=[0.004, 0, 0], rgba=[1, 0.5, 0, 1])
    shaft.add_geom(name="ft_sensor_body", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                   size=[0.035, SENSOR_THICKNESS / 2, 0], pos=[0, 0, -SENSOR_THICKNESS / 2],
                   contype=0, conaffinity=0, mass=SENSOR_MASS, rgba=[0.15, 0.15, 0.15, 1])
    length = TIP_OFFSET - SENSOR_THICKNESS
    center = [0, 0, -SENSOR_THICKNESS - length / 2]
    half = config.shaft_size / 2
    common = dict(name="shaft", pos=center, contype=1, conaffinity=0, condim=3, mass=SHAFT_MASS,
                  friction=_friction(config), solref=list(CONTACT_SOLREF),
                  rgba=[0.2, 0.45, 0.8, 1])
    if config.task == "square":
        shaft.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, length / 2], **common)
    else:
        shaft.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[half, length / 2, 0], **common)
    shaft.add_site(name="shaft_tip", pos=[0, 0, -TIP_OFFSET], size=[0.003, 0, 0], rgba=[1, 0, 0, 1])
    spec.add_sensor(name="ft_force", type=mujoco.mjtSensor.mjSENS_FORCE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft_sensor")
    spec.add_sensor(name="ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft_sensor")


def _add_hole(spec: mujoco.MjSpec, config: EnvConfig) -> None:
    # A mocap body: its pose lives in mjx.Data (mocap_pos/mocap_quat), so one compiled model serves
    # every hole pose of Sec 5.3.
    hole = spec.worldbody.add_body(name="hole", mocap=True, pos=list(config.hole_pos),
                                   quat=_tilt_quat(config.hole_tilt))
    hole.add_site(name="hole_entrance", size=[0.003, 0, 0], rgba=[0, 1, 0, 1])
    depth = config.hole_depth
    gap_half = config.hole_width / 2
    wall = dict(contype=0, conaffinity=1, condim=3, solref=list(CONTACT_SOLREF),
                friction=_friction(config), rgba=[0.55, 0.4, 0.3, 1], group=0)
    if config.task == "square" and config.hole_chamfer > 0:
        _add_chamfered_square(hole, config, wall)
    elif config.task == "square":
        t = WALL_THICKNESS
        box = mujoco.mjtGeom.mjGEOM_BOX
        for sign in (1.0, -1.0):
            hole.add_geom(name=f"wall_x{'+' if sign > 0 else '-'}", type=box,
                          size=[t / 2, gap_half + t, depth / 2],
                          pos=[sign * (gap_half + t / 2), 0, -depth / 2], **wall)
            hole.add_geom(name=f"wall_y{'+' if sign > 0 else '-'}", type=box,
                          size=[gap_half, t / 2, depth / 2],
                          pos=[0, sign * (gap_half + t / 2), -depth / 2], **wall)
        hole.add_geom(name="bottom", type=box, size=[gap_half + t, gap_half + t, 0.01],
                      pos=[0, 0, -depth - 0.01], **wall)
    else:
        r = ROUND_RING_RADIUS
        ring = gap_half + r
        for i in range(ROUND_RING_CAPSULES):
            angle = 2 * math.pi * i / ROUND_RING_CAPSULES
            x, y = ring * math.cos(angle), ring * math.sin(angle)
            # Straight part spans the bore from the bottom to r below the entrance; the cap's top
            # is flush with the entrance plane.
            hole.add_geom(name=f"ring{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[x, y, -depth, x, y, -r], size=[r, 0, 0], **wall)
        # The bottom: parallel horizontal capsules whose tops are flush with the hole depth. Not a
        # plane: MJX's cylinder-plane contact reported 3 mm of penetration with the shaft tip 5 mm
        # above the plane (C MuJoCo: no contact), which tripped the collision test.
        span = gap_half - 0.001
        for j, y in enumerate(np.linspace(-span + r, span - r, ROUND_FLOOR_CAPSULES)):
            half = math.sqrt(max(gap_half**2 - y**2, 1e-8))
            hole.add_geom(name=f"bottom{j}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[-half, y, -depth - r, half, y, -depth - r], size=[r, 0, 0], **wall)
    # Visual block around the bore (no collision) so the hole reads as a part on a fixture.
    outer = gap_half + WALL_THICKNESS
    hole.add_geom(name="fixture", type=mujoco.mjtGeom.mjGEOM_BOX, size=[outer * 1.6, outer * 1.6, 0.02],
                  pos=[0, 0, -depth - 0.04], contype=0, conaffinity=0, rgba=[0.35, 0.35, 0.4, 1],
                  group=1)


def _add_chamfered_square(hole: mujoco.MjsBody, config: EnvConfig, wall: dict) -> None:
    """The square hole with a 45° chamfer of width c on its four entrance edges, from boxes only
    (box-box is what MJX collides): each wall is a slab below the chamfer plus a slab set back by
    c above it, and the slope between them is the face of a box turned 45° about the edge, whose
    body lies inside the two slabs."""
    c, t, depth = config.hole_chamfer, WALL_THICKNESS, config.hole_depth
    g = config.hole_width / 2
    box = mujoco.mjtGeom.mjGEOM_BOX
    thick = min(t / 4, 0.005)  # the slope box's depth behind its face
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            name = f"{'xy'[axis]}{'+' if sign > 0 else '-'}"
            # x walls span the y± walls' ends; y walls fit between them (as the sharp hole does).
            span = g + t if axis == 0 else g
            for part, (z_top, inner) in (("low", (-c, g)), ("high", (0.0, g + c))):
                z_bottom = -depth if part == "low" else -c
                outer = g + t
                centre = [0.0, 0.0, (z_top + z_bottom) / 2]
                centre[axis] = sign * (inner + outer) / 2
                size = [0.0, 0.0, (z_top - z_bottom) / 2]
                size[axis] = (outer - inner) / 2
                size[1 - axis] = span if axis == 0 or part == "low" else span + c
                hole.add_geom(name=f"wall_{name}_{part}", type=box, size=size, pos=centre, **wall)
            # The slope runs from (g, -c) to (g + c, 0) across the edge; the box's face lies on it
            # and its body extends outwards-down, into the slabs.
            half_face = c / math.sqrt(2)
            normal_out = np.array([sign / math.sqrt(2), -1 / math.sqrt(2)])  # (lateral, z), into wall
            mid = np.array([sign * (g + c / 2), -c / 2]) + normal_out * thick / 2
            centre = [0.0, 0.0, float(mid[1])]
            centre[axis] = float(mid[0])
            size = [0.0, 0.0, thick / 2]
            size[axis] = half_face
            size[1 - axis] = g + c
            # Turn 45° about the edge so the box's top face becomes the slope.
            edge = [0.0, 0.0, 0.0]
            edge[1 - axis] = 1.0
            angle = -sign * math.pi / 4 if axis == 0 else sign * math.pi / 4
            quat = [math.cos(angle / 2)] + [math.sin(angle / 2) * e for e in edge]
            hole.add_geom(name=f"chamfer_{name}", type=box, size=size, pos=centre, quat=quat, **wall)
    hole.add_geom(name="bottom", type=box, size=[g + t, g + t, 0.01], pos=[0, 0, -depth - 0.01], **wall)


def _add_surroundings(spec: mujoco.MjSpec, config: EnvConfig) -> None:
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1],
                   contype=0, conaffinity=0, rgba=[0.6, 0.62, 0.65, 1], group=1)
    world.add_light(name="key", pos=[1.0, 0.0, 2.5], dir=[-0.3, 0.4, -1.0], diffuse=[0.8, 0.8, 0.8])
    world.add_light(name="fill", pos=[-1.0, 2.0, 2.0], dir=[0.4, -0.4, -1.0], diffuse=[0.4, 0.4, 0.4])
    # Close-up of the shaft over the hole, and a view of the whole arm.
    world.add_camera(name="closeup", pos=[0.45, 0.85, 1.05], mode=mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY,
                     targetbody="hole", fovy=45)
    world.add_camera(name="overview", pos=[2.0, 0.6, 1.6], mode=mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY,
                     targetbody="link3", fovy=50)


def _friction(config: EnvConfig) -> list[float]:
    """Sliding, torsional and rolling friction of the shaft's and the hole's geoms (MuJoCo's
    defaults for the last two)."""
    return [config.contact_friction, 0.005, 0.0001]


def _tilt_quat(tilt: float) -> list[float]:
    return [math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0]


def build_model(config: EnvConfig) -> mujoco.MjModel:
    model = build_spec(config).compile()
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the assembly scene as MJCF for the MuJoCo viewer.")
    parser.add_argument("--task", choices=("square", "round"), default="square")
    parser.add_argument("--out", type=Path, default=Path("scene.xml"))
    args = parser.parse_args()
    spec = build_spec(EnvConfig(task=args.task))
    args.out.write_text(spec.to_xml())
    print(f"wrote {args.out}  (open with: python -m mujoco.viewer --mjcf {args.out})")


if __name__ == "__main__":
    main()
