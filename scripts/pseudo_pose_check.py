"""Checks a run's pseudo poses against the lift env that trains on them (CPU).

1. Frames: the env's hand set to each pseudo pose, object at the world origin,
   puts its fingertips where the IK stage says (`ik/<hand>/pseudo_poses.npz`).
2. Reach: how far the hand's reset orientation is from each pseudo pose's
   (the pose reward's dphi at t = 0, object yaw 0), and which way the
   initially downward-facing wrist axis points in the pseudo poses.
3. Yaw: the share of rows whose pseudo pose the wrist hinges reach on the
   object turned by a random yaw (`randomize.pseudo_pose_reset` starts).

Usage: .venv/bin/python scripts/pseudo_pose_check.py [RUN_DIR] [--rows N]
"""
import argparse

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from second_grasp_jax import envs
from second_grasp_jax.envs import lift, rewards


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir", nargs="?", default="runs/gpu")
  p.add_argument("--hand", default="shadow")
  p.add_argument("--rows", type=int, default=200, help="rows checked (every k-th)")
  a = p.parse_args()
  run = a.run_dir
  env = envs.load(f"{a.hand.capitalize()}Lift", config_overrides={
      "data.objects_dir": f"{run}/objects", "data.contact_dir": f"{run}/contact",
      "data.pseudo_pose_dir": f"{run}/ik/{a.hand}"})
  m, idx, bank = env.mj_model, env.index, env.bank
  ik = np.load(f"{run}/ik/{a.hand}/pseudo_poses.npz")
  n_ik = ik["h"].shape[0]
  # the env is built without the preset's size copies: bank row r is IK row r
  rows = np.arange(0, n_ik, max(1, n_ik // max(1, a.rows)))
  d = mujoco.MjData(m)
  err = []
  for r in rows:
    d.qpos[:] = m.qpos0
    o = idx.object_qpos
    d.qpos[o:o + 7] = [0, 0, 0, 1, 0, 0, 0]
    d.qpos[idx.hand_qpos] = np.asarray(bank.pseudo_h[r])
    mujoco.mj_kinematics(m, d)
    err.append(np.abs(d.site_xpos[idx.fingertip_sites] - ik["fingertips"][r]).max())
  print(f"frames: {len(rows)} rows, max |env fingertip - IK fingertip| = "
        f"{max(err):.2e} m")

  d.qpos[:] = np.asarray(env._qpos0)  # pylint: disable=protected-access
  mujoco.mj_kinematics(m, d)
  q0 = d.xquat[idx.wrist_body].copy()
  quats = np.array([np.asarray(lift.wrist_fk(env._chain,  # pylint: disable=protected-access
                                             jnp.asarray(bank.pseudo_h[r, :6]))[1])
                    for r in rows])
  dphi = np.asarray(rewards.rotation_angle(jnp.asarray(q0)[None], jnp.asarray(quats)))
  print(f"reach: dphi(reset, pseudo pose) rad mean {dphi.mean():.2f}, median "
        f"{np.median(dphi):.2f}, p10 {np.percentile(dphi, 10):.2f}, "
        f"p90 {np.percentile(dphi, 90):.2f}")
  mat0 = np.asarray(rewards.quat_to_mat(jnp.asarray(q0)))
  down = np.asarray(rewards.quat_to_mat(jnp.asarray(quats))) @ (mat0.T @ [0, 0, -1.0])
  print(f"reach: the reset's downward wrist axis in the pseudo poses: down "
        f"{np.mean(down[:, 2] < -0.3):.0%}, horizontal "
        f"{np.mean(np.abs(down[:, 2]) <= 0.3):.0%}, up {np.mean(down[:, 2] > 0.3):.0%}")

  h6 = jnp.asarray(bank.pseudo_h[:n_ik, :6])
  yaw = jax.random.uniform(jax.random.PRNGKey(0), (n_ik,), minval=-np.pi, maxval=np.pi)
  _, ok = jax.jit(jax.vmap(env._yawed_wrist))(h6, yaw)  # pylint: disable=protected-access
  print(f"yaw: {int(np.sum(ok))} of {n_ik} rows reached at random yaws")


if __name__ == "__main__":
  main()
