import numpy as np, mujoco, pathlib, copy
import warp as wp, mujoco_warp as mjw
from mujoco import mjx
from second_grasp_jax.train import config, envio, pipeline
run = pathlib.Path("runs/gpu_pr_jax")
cfg = config.load(str(run / "train/config.json"), [])
dirs = {s: pipeline.stage_dir(run, s, cfg) for s in pipeline.STAGES}
env = envio._load_full(cfg, dirs, {"randomize.mass_scale": (1.0, 1.0), "randomize.object_scales": (1.0,), "randomize.pseudo_pose_reset": 0.0, "impl": "warp", "warp.max_worlds": 16})
w = np.load("/tmp/div/warp.npz")
b = 0; row = int(w["rows"][b]); m0 = env.mj_model_for_row(row); tm = env.mj_model
og = env.index.object_geoms
print("template aabb", tm.geom_aabb[og][:2], "row aabb (C)", m0.geom_aabb[og][:2])
wm_jax = env.world_model(np.int32(row))
print("mjx warp model geom_aabb shape", np.shape(wm_jax.geom_aabb), "values", np.asarray(wm_jax.geom_aabb)[og][:2] if np.ndim(wm_jax.geom_aabb)==2 else np.asarray(wm_jax.geom_aabb).reshape(-1)[:12])
def wstep(mm, t):
  d = mujoco.MjData(mm)
  d.qpos[:] = w["qpos"][b, t]; d.qvel[:] = w["qvel"][b, t]; d.ctrl[:] = w["ctrl"][b, t + 1]; d.qacc_warmstart[:] = w["qacc_warmstart"][b, t]
  wmm = mjw.put_model(mm); wd = mjw.put_data(mm, d, nworld=1, nconmax=200, njmax=800)
  for _ in range(2): mjw.step(wmm, wd)
  return wd.qvel.numpy()[0].copy()
mt = copy.deepcopy(m0); mt.geom_aabb[og] = tm.geom_aabb[og]
with wp.ScopedDevice("cpu"):
  for t in (8, 10, 40, 85):
    rec = w["qvel"][b, t + 1]
    print(t, "row model", np.abs(wstep(m0, t) - rec).max().round(3), "row + template aabb", np.abs(wstep(mt, t) - rec).max().round(3), flush=True)
