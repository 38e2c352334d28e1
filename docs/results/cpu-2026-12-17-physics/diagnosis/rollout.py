"""Roll the 24.5-min policy out on unseen kettle rows under one impl; save states."""
import sys, pathlib, numpy as np, jax, jax.numpy as jnp
from second_grasp_jax.train import config, envio, pipeline, policy as policy_lib
impl = sys.argv[1]; nrows = int(sys.argv[2]) if len(sys.argv) > 2 else 8
run = pathlib.Path("runs/gpu_pr_jax")
cfg = config.load(str(run / "train/config.json"), ["eval.categories=('kettle',)"])
dirs = {s: pipeline.stage_dir(run, s, cfg) for s in pipeline.STAGES}
extra = {"randomize.mass_scale": (1.0, 1.0), "randomize.object_scales": (1.0,),
         "randomize.pseudo_pose_reset": 0.0, "impl": impl, "warp.max_worlds": 16}
env = envio._load_full(cfg, dirs, extra)
names = envio.index_names(dirs)
splits = envio.object_splits(dirs["objects"])
from second_grasp_jax import objects
cats = [o.category for o in objects.load_manifest(dirs["objects"]).objects]
obj = np.asarray(env.bank.object_index)
rows = np.array([r for r in range(env.bank.size) if cats[obj[r]] == "kettle" and splits[obj[r]] == "test_unseen"])[:nrows]
pol = policy_lib.load_policy(run / "train/policy")
step = jax.jit(jax.vmap(env.step)); reset = jax.jit(jax.vmap(env.reset_with_object))
rngs = jax.random.split(jax.random.PRNGKey(0), len(rows))
s = reset(rngs, jnp.asarray(rows, jnp.int32))
rec = {k: [] for k in ("qpos", "qvel", "ctrl", "qacc_warmstart", "success", "obj_z")}
act_fn = jax.jit(pol.__call__)
for t in range(200):
  for k in ("qpos", "qvel", "ctrl", "qacc_warmstart"):
    rec[k].append(np.asarray(getattr(s.data, k)))
  s = step(s, act_fn(s.obs))
  rec["success"].append(np.asarray(s.info["success"]))
  rec["obj_z"].append(np.asarray(s.metrics["object_height"]))
np.savez(f"/tmp/div/{impl}.npz", rows=rows, **{k: np.stack(v, 1) for k, v in rec.items()})
print(impl, "rows", rows, "success", np.stack(rec["success"], 1).max(1), "max height", np.stack(rec["obj_z"], 1).max(1).round(3))
