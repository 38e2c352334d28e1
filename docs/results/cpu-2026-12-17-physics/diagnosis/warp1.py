import sys, numpy as np, mujoco, pathlib, copy
import warp as wp
import mujoco_warp as mjw
from second_grasp_jax.train import config, envio, pipeline
run = pathlib.Path("runs/gpu_pr_jax")
cfg = config.load(str(run / "train/config.json"), [])
dirs = {s: pipeline.stage_dir(run, s, cfg) for s in pipeline.STAGES}
env = envio._load_full(cfg, dirs, {"randomize.mass_scale": (1.0, 1.0), "randomize.object_scales": (1.0,), "randomize.pseudo_pose_reset": 0.0, "impl": "jax"})
w = np.load("/tmp/div/warp.npz")
b = 0; row = int(w["rows"][b]); m0 = env.mj_model_for_row(row)
idx = env.index; va = m0.jnt_dofadr[m0.body_jntadr[idx.object_body]]
def state(mm, t):
  d = mujoco.MjData(mm)
  d.qpos[:] = w["qpos"][b, t]; d.qvel[:] = w["qvel"][b, t]; d.ctrl[:] = w["ctrl"][b, t + 1]
  d.qacc_warmstart[:] = w["qacc_warmstart"][b, t]
  return d
def cstep(t, iters):
  mm = copy.deepcopy(m0); mm.opt.iterations = iters; d = state(mm, t)
  for _ in range(2): mujoco.mj_step(mm, d)
  return d.qvel.copy()
def wstep(t, iters, ls=None):
  mm = copy.deepcopy(m0); mm.opt.iterations = iters
  if ls: mm.opt.ls_iterations = ls
  d = state(mm, t)
  wm = mjw.put_model(mm); wd = mjw.put_data(mm, d, nworld=1, nconmax=200, njmax=800)
  for _ in range(2): mjw.step(wm, wd)
  return wd.qvel.numpy()[0].copy(), int(wd.nacon.numpy()[0]) if hasattr(wd, "nacon") else -1
with wp.ScopedDevice("cpu"):
  for t in (40, 85, 95, 110, 135):
    c = cstep(t, 4); w4, nc = wstep(t, 4); w100, _ = wstep(t, 100, 50); rec = w["qvel"][b, t + 1]
    print(f"t {t} ncon {nc} obj vz: rec(MJX warp) {rec[va+2]:+.3f} mjw4 {w4[va+2]:+.3f} mjw100 {w100[va+2]:+.3f} C {c[va+2]:+.3f} | max|d| mjw4-rec {np.abs(w4-rec).max():.2f} mjw100-C {np.abs(w100-c).max():.2f} mjw4-C {np.abs(w4-c).max():.2f}", flush=True)
