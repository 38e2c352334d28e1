"""Reward terms and success rules of SECOND-Grasp, as pure functions of arrays.

Paper appendix ("Reward Terms"):
  r_track   = exp(-lw ||dw||_2 - lphi ||dphi||_2 - ltheta ||dtheta||_1)
  r_pose    = beta * kappa_t * r_track          (beta = 0.55)
  r_contact = beta_c * b_t * r_track            (beta_c = 0.25)
  r_task    = approach + lift + goal + bonus    (UniDexGrasp / ResDex)
and two of ours, off by default: r_intent = bonus * exp(-SAD / s), the goal
bonus again, scaled by how close the touching fingertips are to the intended
region (see intent_reward), and a gate on lift, goal and bonus that pays them
less the farther the grasp is from that region (see intent_gate).
with lw, lphi, ltheta = 7.0, 2.0, 0.12 and kappa_t decaying over the first 80
steps to 0.15. Every function here works on one world (vmap for a batch) and
takes plain arrays, so tests compare each with a float64 NumPy reference.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
  """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
  aw, ax, ay, az = jnp.moveaxis(a, -1, 0)
  bw, bx, by, bz = jnp.moveaxis(b, -1, 0)
  return jnp.stack([aw * bw - ax * bx - ay * by - az * bz,
                    aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx,
                    aw * bz + ax * by - ay * bx + az * bw], -1)


def quat_conj(q: jax.Array) -> jax.Array:
  return q * jnp.array([1.0, -1.0, -1.0, -1.0], q.dtype)


def quat_rotate(q: jax.Array, v: jax.Array) -> jax.Array:
  """Rotates (..., 3) vectors by (..., 4) unit quaternions."""
  w, u = q[..., :1], q[..., 1:]
  t = 2.0 * jnp.cross(u, v)
  return v + w * t + jnp.cross(u, t)


def quat_to_mat(q: jax.Array) -> jax.Array:
  """(..., 4) -> (..., 3, 3)."""
  eye = jnp.eye(3, dtype=q.dtype)
  cols = [quat_rotate(q, jnp.broadcast_to(eye[i], q.shape[:-1] + (3,)))
          for i in range(3)]
  return jnp.stack(cols, -1)


def rotation_angle(q_a: jax.Array, q_b: jax.Array) -> jax.Array:
  """Angle (radians, in [0, pi]) of the rotation taking frame a to frame b."""
  rel = quat_mul(quat_conj(q_a), q_b)
  vec = jnp.linalg.norm(rel[..., 1:] + 1e-12, axis=-1)
  return 2.0 * jnp.arctan2(vec, jnp.abs(rel[..., 0]))


# ----------------------------------------------------------------------------
# Pose guidance.


def track_errors(wrist_pos, wrist_quat, theta, ref_pos, ref_quat, ref_theta):
  """Wrist position, wrist orientation and joint errors against the reference.

  Args:
    wrist_pos: (3,) and wrist_quat: (4,) the current wrist frame (world).
    theta: (d,) current hand joints.
    ref_pos: (3,), ref_quat: (4,) the reference wrist frame (world; the pseudo
      pose moved by the object's current pose).
    ref_theta: (d,) the pseudo pose's joints theta*.

  Returns:
    (||dw||_2, ||dphi||_2 = the rotation angle, ||dtheta||_1), each ().
  """
  dw = jnp.linalg.norm(wrist_pos - ref_pos + 1e-12)
  dphi = rotation_angle(wrist_quat, ref_quat)
  dtheta = jnp.sum(jnp.abs(theta - ref_theta))
  return dw, dphi, dtheta


def track_score(dw, dphi, dtheta, lambda_w=7.0, lambda_phi=2.0,
                lambda_theta=0.12):
  """r_track = exp(-lambda_w dw - lambda_phi dphi - lambda_theta dtheta)."""
  return jnp.exp(-lambda_w * dw - lambda_phi * dphi - lambda_theta * dtheta)


def pose_weight(t, decay_steps=80, floor=0.15):
  """kappa_t: 1 at t = 0, linear down to `floor` at t = decay_steps, then flat."""
  t = jnp.asarray(t, jnp.float32)
  return jnp.maximum(floor, 1.0 - (1.0 - floor) * t / decay_steps)


def pose_reward(r_track, kappa, beta=0.55):
  return beta * kappa * r_track


def contact_reward(r_track, b, beta_c=0.25):
  return beta_c * b * r_track


# ----------------------------------------------------------------------------
# Contact with the intended region.


def box_sdf(points, box_center, box_quat, box_half, box_valid):
  """Signed distance from points to a union of boxes (object frame).

  Args:
    points: (F, 3) query points in the object frame.
    box_center: (P, 3), box_quat: (P, 4), box_half: (P, 3), box_valid: (P,).

  Returns:
    (F,) distance to the nearest valid box (negative inside).
  """
  rel = points[:, None, :] - box_center[None]                 # (F, P, 3)
  local = quat_rotate(quat_conj(box_quat)[None], rel)          # (F, P, 3)
  q = jnp.abs(local) - box_half[None]
  outside = jnp.linalg.norm(jnp.maximum(q, 0.0) + 1e-12, axis=-1)
  inside = jnp.minimum(jnp.max(q, axis=-1), 0.0)
  d = outside + inside
  d = jnp.where(box_valid[None] > 0, d, jnp.inf)
  return jnp.min(d, axis=-1)


def region_distance(points, region_points, region_valid):
  """(F,) distance from each point to the nearest valid contact-map point."""
  d = jnp.linalg.norm(points[:, None, :] - region_points[None] + 1e-12, axis=-1)
  d = jnp.where(region_valid[None] > 0, d, jnp.inf)
  return jnp.min(d, axis=-1)


def contact_indicator(region_dist, surface_dist, region_threshold=0.02,
                      touch_threshold=0.01, min_fingertips=1):
  """b_t: fingertips touching the intended region.

  A fingertip counts when it is within `region_threshold` of a contact-map point
  AND touches the object (its site within `touch_threshold` of the proxies'
  surface). b_t = 1 when at least `min_fingertips` count.

  Args:
    region_dist: (F,) fingertip-to-region distances.
    surface_dist: (F,) fingertip-to-object signed distances.

  Returns:
    (b (), on_region (F,) bool, touching (F,) bool).
  """
  touching = surface_dist < touch_threshold
  on_region = touching & (region_dist < region_threshold)
  b = (jnp.sum(on_region) >= min_fingertips).astype(jnp.float32)
  return b, on_region, touching


def success_affordance_distance(region_dist, touching):
  """SAD: mean fingertip-to-region distance over touching fingertips.

  With no fingertip touching, the mean over all fingertips (a contact-free grasp
  then cannot pass ISR's 4 cm test by accident).
  """
  n = jnp.sum(touching)
  touched_mean = jnp.sum(jnp.where(touching, region_dist, 0.0)) / jnp.maximum(n, 1)
  return jnp.where(n > 0, touched_mean, jnp.mean(region_dist))


# ----------------------------------------------------------------------------
# Task reward (UniDexGrasp's grasp-and-lift reward, kept by ResDex).


def task_terms(fingertip_pos, palm_pos, object_pos, goal_pos, action_z,
               lift_height=0.63, high_height=0.80, finger_gate=0.6,
               palm_gate=0.12, finger_clip=3.0, palm_clip=0.5,
               success_radius=0.05):
  """The four task terms of UniDexGrasp / ResDex (world frame, metres).

  approach = -0.5 sum_f ||tip_f - obj|| - 1.0 ||palm - obj||  (sums clipped at
    3.0 and 0.5 as in their code);
  gate ("holding") = finger sum <= 0.6 and palm distance <= 0.12;
  goal  = gate * (0.9 - 2 ||obj - goal||);
  lift  = gate * (0.1 + 0.1 a_z) once obj z >= 0.63, gate * 0.2 once z >= 0.80;
  bonus = gate * 1 / (1 + 10 ||obj - goal||) within 0.05 m of the goal.

  Args:
    fingertip_pos: (F, 3), palm_pos: (3,), object_pos: (3,), goal_pos: (3,).
    action_z: () the wrist's vertical action component a[2] in [-1, 1].

  Returns:
    dict approach, lift, goal, bonus (each ()) and the gate (()).
  """
  finger_dist = jnp.sum(jnp.linalg.norm(fingertip_pos - object_pos + 1e-12, axis=-1))
  finger_dist = jnp.minimum(finger_dist, finger_clip)
  palm_dist = jnp.minimum(jnp.linalg.norm(palm_pos - object_pos + 1e-12), palm_clip)
  goal_dist = jnp.linalg.norm(object_pos - goal_pos + 1e-12)
  gate = ((finger_dist <= finger_gate) & (palm_dist <= palm_gate)).astype(jnp.float32)
  z = object_pos[2]
  lift = jnp.where(z >= lift_height, 0.1 + 0.1 * action_z, 0.0)
  lift = jnp.where(z >= high_height, 0.2, lift)
  bonus = jnp.where(goal_dist <= success_radius, 1.0 / (1.0 + 10.0 * goal_dist), 0.0)
  return {
      "approach": -0.5 * finger_dist - 1.0 * palm_dist,
      "lift": gate * lift,
      "goal": gate * (0.9 - 2.0 * goal_dist),
      "bonus": gate * bonus,
      "gate": gate,
  }


def intent_reward(bonus, sad, scale=0.02):
  """r_intent = bonus * exp(-SAD / scale): an intent-weighted goal bonus.

  Not in the paper. Its guidance terms pay only near the pseudo pose (r_track
  is ~0 elsewhere), so a policy that lifts the object by any part earns almost
  all of the reward (docs/benchmarks/train.md). This term pays only while the
  object is held at the goal, and more the closer the touching fingertips are
  to the requested part, so it never pays for resting on the region without
  lifting.

  Args:
    bonus: () the task bonus this step (gate * 1/(1 + 10 d) within the
      success radius, else 0).
    sad: () success affordance distance this step (m).
    scale: metres; 0.02 gives 0.6 at SAD = 1 cm and 0.14 at ISR's 4 cm.
  """
  return bonus * jnp.exp(-sad / scale)


def intent_gate(sad, strength, scale=0.02):
  """Factor on the holding terms (lift, goal, bonus): 1 - s + s exp(-SAD / scale).

  Not in the paper. intent_reward adds pay for holding the requested part;
  this takes pay away from holding any other part. strength s = 0 leaves the
  task terms as the paper has them; s = 1 pays a lift by a part 4 cm from the
  requested one (ISR's threshold) 14 % of a lift by the part itself (scale
  2 cm), so a policy that lifts a mug by its body when asked for the handle
  keeps the approach term and little else.

  Args:
    sad: () success affordance distance this step (m).
    strength: share in [0, 1].
    scale: metres (the env passes reward.intent_scale).
  """
  return 1.0 - strength + strength * jnp.exp(-sad / scale)


# ----------------------------------------------------------------------------
# Success rules.


def success_update(hold_steps, success, latched, goal_dist, radius=0.05,
                   required=20):
  """Advances both success rules by one step.

  Args:
    hold_steps: () consecutive steps so far within `radius` of the goal.
    success: () 1 once the object stayed within `radius` for `required`
      consecutive steps (the paper's rule; stays 1 for the episode).
    latched: () 1 once the object was within `radius` on any single step (the
      baselines' rule; stays 1).
    goal_dist: () object-to-goal distance this step.

  Returns:
    (hold_steps, success, latched), same dtypes (float32).
  """
  near = goal_dist <= radius
  hold_steps = jnp.where(near, hold_steps + 1.0, 0.0)
  success = jnp.maximum(success, (hold_steps >= required).astype(jnp.float32))
  latched = jnp.maximum(latched, near.astype(jnp.float32))
  return hold_steps, success, latched
