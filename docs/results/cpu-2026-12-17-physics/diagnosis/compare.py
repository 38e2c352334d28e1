import sys, numpy as np, mujoco, pathlib
from second_grasp_jax.train import config, envio, pipeline
run = pathlib.Path("runs/gpu_pr_jax")
cfg = config.load(str(run / "train/config.json"), [])
dirs = {s: pipeline.stage_dir(run, s, cfg) for s in pipeline.STAGES}
env = envio._load_full(cfg, dirs, {"randomize.mass_scale": (1.0, 1.0), "randomize.object_scales": (1.0,), "randomize.pseudo_pose_reset": 0.0, "impl": "jax"})
w = np.load("/tmp/div/warp.npz")
b = int(sys.argv[1]) if len(sys.argv) > 1 else 0
row = int(w["rows"][b]); m = env.mj_model_for_row(row); d = mujoco.MjData(m)
idx = env.index
od = int(m.body_jntadr[idx.object_body]); qa = m.jnt_qposadr[od]; va = m.jnt_dofadr[od]
print("row", row, "object mass", m.body_mass[idx.object_body], "timestep", m.opt.timestep, "iters", m.opt.iterations)
for t in range(0, 199, 5):
  d.qpos[:] = w["qpos"][b, t]; d.qvel[:] = w["qvel"][b, t]; d.ctrl[:] = w["ctrl"][b, t + 1]
  d.qacc_warmstart[:] = w["qacc_warmstart"][b, t]
  for _ in range(2): mujoco.mj_step(m, d)
  vz_c = d.qvel[va + 2]; vz_w = w["qvel"][b, t + 1, va + 2]
  z = w["qpos"][b, t, qa + 2]
  ncon_h = sum(1 for c in d.contact[:d.ncon] if (m.geom_bodyid[c.geom1] == idx.object_body) != (m.geom_bodyid[c.geom2] == idx.object_body))
  print(f"t {t:3d} obj z {z:.3f} vz warp {vz_w:+.3f} C {vz_c:+.3f}  ncon {d.ncon} obj-contacts {ncon_h} dqvel_hand {np.abs(np.delete(d.qvel - w['qvel'][b,t+1], range(va, va+6))).max():.3f}")
