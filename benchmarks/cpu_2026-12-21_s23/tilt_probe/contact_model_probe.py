"""Is the first-touch force the contact model's friction? Patch the shaft's friction or the cone, rerun the tilt probe."""
import sys, runpy
import mujoco
from mjx_assembly.env import scene
mode = sys.argv.pop(1)
if mode.startswith("mu="):
    scene.SHAFT_FRICTION = float(mode[3:])
elif mode.startswith("allmu="):
    mu = float(mode[6:]); orig = scene.build_spec
    def build_spec(config):
        spec = orig(config)
        for g in spec.geoms:
            g.friction = [mu, 0.005, 0.0001]
        return spec
    scene.build_spec = build_spec
elif mode == "elliptic":
    orig = scene.build_spec
    def build_spec(config):
        spec = orig(config); spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC; return spec
    scene.build_spec = build_spec
sys.argv[0] = "/work/main/benchmarks/tilt_probe.py"
runpy.run_path(sys.argv[0], run_name="__main__")
