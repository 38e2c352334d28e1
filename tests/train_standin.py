"""A cheap pure-JAX stand-in for the grasp-lift env (same contract, no MJX).

A point "hand" with `n_joints` joints moves in 3D; the "object" lifts once the
hand is within reach and the joints are closed. Observations are
`{"state": (8 + n_joints,), "privileged_state": (11 + n_joints,)}`; metrics hold
`reward/*` terms, `success` (sticky: 1 from the step the hold rule first holds),
`goal_dist` (m), `sad` (m) and `object_height` (m); info holds `joint_pos`,
`object_index`, `intent_index`.
"""

import jax
import jax.numpy as jnp

from brax.envs import base


class StandInGraspEnv(base.Env):
  """Brax-`State` (pipeline_state) env, so Brax's default wrapper applies."""

  def __init__(self, n_joints: int = 3, n_objects: int = 4, hold_steps: int = 5):
    self.n_joints = n_joints
    self.n_objects = n_objects
    self.hold_steps = hold_steps
    self.goal_height = 0.2

  @property
  def observation_size(self):
    return {"state": (8 + self.n_joints,), "privileged_state": (11 + self.n_joints,)}

  @property
  def action_size(self):
    return 3 + self.n_joints

  @property
  def backend(self):
    return "standin"

  def _obs(self, ps):
    hand, joints, obj = ps["hand"], ps["joints"], ps["obj"]
    state = jnp.concatenate([hand, obj[:2], obj[2:3] - self.goal_height,
                             joints, ps["t"][None] / 50.0, jnp.ones(2)[:1]])
    priv = jnp.concatenate([state, ps["target"], ps["obj_vel"][:0]])
    return {"state": state, "privileged_state": priv}

  def reset(self, rng):
    k1, k2, k3, k4 = jax.random.split(rng, 4)
    obj_index = jax.random.randint(k3, (), 0, self.n_objects)
    intent_index = jax.random.randint(k4, (), 0, 2)
    ps = {
        "hand": jax.random.uniform(k1, (3,), minval=-0.3, maxval=0.3) + jnp.array([0, 0, 0.3]),
        "joints": jnp.zeros(self.n_joints),
        "obj": jnp.zeros(3),
        "obj_vel": jnp.zeros(3),
        "target": jax.random.uniform(k2, (3,), minval=-0.05, maxval=0.05),
        "t": jnp.zeros(()),
        "held": jnp.zeros(()),
        "succeeded": jnp.zeros(()),
    }
    metrics = {"reward/approach": jnp.zeros(()), "reward/lift": jnp.zeros(()),
               "success": jnp.zeros(()), "goal_dist": jnp.zeros(()),
               "sad": jnp.zeros(()), "object_height": jnp.zeros(())}
    info = {"joint_pos": ps["joints"], "object_index": obj_index,
            "intent_index": intent_index}
    return base.State(pipeline_state=ps, obs=self._obs(ps), reward=jnp.zeros(()),
                      done=jnp.zeros(()), metrics=metrics, info=info)

  def step(self, state, action):
    ps = dict(state.pipeline_state)
    hand = ps["hand"] + 0.05 * action[:3]
    joints = jnp.clip(ps["joints"] + 0.2 * action[3:], -1.0, 1.0)
    d = jnp.linalg.norm(hand - ps["obj"] - ps["target"])
    grasp = (d < 0.08) & (jnp.mean(joints) > 0.3)
    obj = jnp.where(grasp, hand - ps["target"], ps["obj"])
    goal = jnp.array([0.0, 0.0, self.goal_height])
    goal_dist = jnp.linalg.norm(obj - goal)
    held = jnp.where(goal_dist < 0.05, ps["held"] + 1, 0.0)
    now = (held >= self.hold_steps) & (ps["succeeded"] < 1)
    succeeded = jnp.maximum(ps["succeeded"], now.astype(jnp.float32))
    ps.update(hand=hand, joints=joints, obj=obj, t=ps["t"] + 1, held=held,
              succeeded=succeeded)
    r_approach = -d
    r_lift = jnp.where(grasp, 1.0 - goal_dist, 0.0)
    metrics = {"reward/approach": r_approach, "reward/lift": r_lift,
               "success": succeeded, "goal_dist": goal_dist,
               "sad": d, "object_height": obj[2]}
    info = {**state.info, "joint_pos": joints}
    return state.replace(pipeline_state=ps, obs=self._obs(ps),
                         reward=r_approach + r_lift, metrics=metrics, info=info)
