import sys, time, math
import jax, jax.numpy as jnp, numpy as np
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.search import SearchConfig, make_search
from mjx_assembly.env import kinematics
import ast
kw = ast.literal_eval(sys.argv[1]); steps = int(sys.argv[2]); every = int(sys.argv[3]); tilt = float(sys.argv[4]) if len(sys.argv) > 4 else 1.0
envkw = ast.literal_eval(sys.argv[5]) if len(sys.argv) > 5 else {}
env = make_env(task="square", hole_tilt_error=float(np.radians(tilt)), admittance=True, max_episode_steps=steps, **envkw)
pol = make_search(env, SearchConfig(**kw))
def one(state):
    a = pol(state)
    return env.step(state, a)
step = jax.jit(one)
st = jax.jit(env.reset)(jax.random.PRNGKey(int(sys.argv[6]) if len(sys.argv) > 6 else 0))
t0 = time.time()
for i in range(steps):
    st = step(st)
    if i % every == 0 or bool(st.done):
        hp, hr = env.control_hole(st)
        tp, tr = kinematics.tip_pose(env.joint_angles(st))
        rel = np.asarray(hr.T @ (tp - hp))
        xc = np.asarray(hr.T @ st.info["compliance"][:3]) * 1e3
        rd, rate = env.wrench_reading(st)
        print(f"{i:4d} z {rel[2]*1e3:7.2f} xy {rel[0]*1e3:6.3f} {rel[1]*1e3:6.3f} xc {xc[0]:6.3f} {xc[1]:6.3f} "
              f"ori {math.degrees(float(st.metrics['orientation_error'])) if 'orientation_error' in st.metrics else -1:.3f} "
              f"F {np.linalg.norm(np.asarray(rd[:3])):.3f} fr {float(st.metrics['force_rate']):.2f} tr {float(st.metrics['torque_rate']):.3f}", flush=True)
    if bool(st.done):
        print("done", {k: float(v) for k, v in st.metrics.items() if k in ("success", "collision")}); break
print("wall", time.time() - t0)
