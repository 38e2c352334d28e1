"""A contact-rich lift-env state and one control step of it under an impl, shared
by the physics tests (test_envs_physics_c.py; test_envs_warp.py where Warp is
installed): every impl is checked against MuJoCo's C engine (env.impl="c").

The object is one box larger than the scene template's 2 cm boxes, pushed up
into the palm-down hand, so hand-object contacts lie far from the box centre:
where an impl's collision bounds still had the template's size (MuJoCo Warp's
geom_aabb until 2026-12-17), those contacts were culled.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from second_grasp_jax import envs
from second_grasp_jax.envs import object_bank

BOX_HALF = (0.07, 0.05, 0.06)  # m


def big_box_bank(env_for_sizes) -> object_bank.ObjectBank:
  """One-row bank: a single box of BOX_HALF."""
  nq_hand = len(env_for_sizes.index.hand_qpos)
  num_tips = len(env_for_sizes.index.fingertip_sites)
  half = np.array([BOX_HALF])
  top = np.array([0.0, 0.0, BOX_HALF[2]])
  pts = top + np.random.default_rng(0).uniform(-1, 1, (16, 3)) * np.r_[half[0, :2], 0]
  hand = np.zeros(nq_hand)
  hand[2], hand[3] = 0.1, np.pi
  row = object_bank.make_row(
      "big_box", dict(box_center=np.zeros((1, 3)), box_quat=np.array([[1.0, 0, 0, 0]]),
                      box_half=half),
      pts, np.ones(16), hand, np.repeat(top[None], num_tips, 0),
      env_for_sizes.config.max_boxes, max_points=env_for_sizes.config.max_points)
  return object_bank.from_rows([row])


def load_env(impl: str, bank=None, **overrides):
  """The Shadow lift env under `impl` on `bank` (one world's worth of Warp buffers)."""
  over = {"impl": impl, "data.synthetic_objects": 1, "warp.max_worlds": 1, **overrides}
  return envs.load("ShadowLift", config_overrides=over, bank=bank)


def pressed_state(env, depth: float = 0.01):
  """A reset state (one world, row 0) whose object is raised into the hand
  until MuJoCo C finds a hand-object contact `depth` deep, and the number of
  hand-object contacts C finds there. The same qpos under every impl (reset
  is deterministic); the data is `env`'s own (Warp needs its own buffers).
  """
  state = jax.jit(env.reset_with_object)(jax.random.PRNGKey(0), jnp.int32(0))
  m = env.mj_model_for_row(0)
  d = mujoco.MjData(m)
  qpos = np.asarray(state.data.qpos, np.float64)
  z = env.index.object_qpos + 2
  obj = env.index.object_body
  for _ in range(400):
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    dists = [c.dist for c in d.contact[:d.ncon]
             if (m.geom_bodyid[c.geom1] == obj) != (m.geom_bodyid[c.geom2] == obj)
             and 0 not in (m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2])]
    if dists and min(dists) < -depth:
      data = state.data.replace(qpos=jnp.asarray(qpos, state.data.qpos.dtype))
      return state.replace(data=data), len(dists)
    qpos[z] += 0.001
  raise AssertionError("the raised box never met the hand")


def one_step(env, state) -> np.ndarray:
  """qvel (nv,) after one control step with a zero action."""
  nxt = jax.jit(env.step)(state, jnp.zeros(env.action_size))
  return np.asarray(nxt.data.qvel)


def free_step(env, state) -> np.ndarray:
  """qvel (nv,) after the same step in MuJoCo C with contacts switched off."""
  m = env.mj_model_for_row(0)
  m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(state.data.qpos)
  d.ctrl[:] = np.asarray(state.data.ctrl)
  for _ in range(round(env.config.ctrl_dt / env.config.sim_dt)):
    mujoco.mj_step(m, d)
  return d.qvel.copy()


def object_push_error(env, qvel: np.ndarray, qvel_c: np.ndarray,
                      qvel_free: np.ndarray) -> float:
  """|dv - dv_C| / |dv_C| of the object's 6-vector velocity change that the
  contacts caused (dv: against the contact-free step); 1 when an impl sees
  no contact at all."""
  obj = slice(env.index.object_dof, env.index.object_dof + 6)
  dv_c = qvel_c[obj] - qvel_free[obj]
  return float(np.linalg.norm(qvel[obj] - qvel_c[obj]) / np.linalg.norm(dv_c))
