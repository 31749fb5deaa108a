"""Trace the search at a tilted-hole error on MJX: where and why the collision test trips."""
import sys, time, dataclasses
import jax, jax.numpy as jnp, numpy as np
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.search import make_search, SearchConfig
from mjx_assembly.eval.rollout import rollout

deg = float(sys.argv[1]); adm = sys.argv[2] == "1"
kw = dict(eval(sys.argv[3])) if len(sys.argv) > 3 else {}
ekw = dict(eval(sys.argv[4])) if len(sys.argv) > 4 else {}
env = make_env(task="square", hole_tilt_error=np.radians(deg), admittance=adm, max_episode_steps=1000, **ekw)
pol = make_search(env, SearchConfig(**kw))
keys = jax.random.split(jax.random.PRNGKey(0), 4)
t = time.time()
rec, tr = rollout(env, pol, keys, 1000, 50, record=True)
print("time", time.time() - t, "outcomes", [("S" if s else "C" if c else "T") for s, c in zip(rec["success"], rec["collision"])], "len", rec["length"])
for i in range(4):
    L = rec["length"][i]
    print(f"trial {i} len {L}")
    for s in range(max(0, L - 6), L):
        print(f"  {s:3d} depth {tr['depth'][i,s]*1e3:7.2f} mm lat {tr['lateral_error'][i,s]*1e3:6.3f} ori {np.degrees(tr['orientation_error'][i,s]):6.3f} Fr {tr['force_rate'][i,s]:8.2f} Mr {tr['torque_rate'][i,s]:7.3f}")
