"""Reward terms and success rules vs float64 NumPy references (no MJX)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from second_grasp_jax.envs import object_bank, rewards


def _np_quat_angle(qa, qb):
  ra = Rotation.from_quat(np.r_[qa[1:], qa[0]])
  rb = Rotation.from_quat(np.r_[qb[1:], qb[0]])
  return (ra.inv() * rb).magnitude()


def _rand_quat(rng):
  q = rng.normal(size=4)
  return q / np.linalg.norm(q)


def np_track(wp, wq, th, rp, rq, rth, lw=7.0, lp=2.0, lt=0.12):
  dw = np.linalg.norm(wp - rp)
  dphi = _np_quat_angle(wq, rq)
  dth = np.abs(th - rth).sum()
  return np.exp(-lw * dw - lp * dphi - lt * dth), dw, dphi, dth


def np_task(tips, palm, obj, goal, az):
  fd = min(np.linalg.norm(tips - obj, axis=1).sum(), 3.0)
  pd = min(np.linalg.norm(palm - obj), 0.5)
  gd = np.linalg.norm(obj - goal)
  gate = float(fd <= 0.6 and pd <= 0.12)
  lift = 0.0
  if obj[2] >= 0.63:
    lift = 0.1 + 0.1 * az
  if obj[2] >= 0.80:
    lift = 0.2
  bonus = 1.0 / (1 + 10 * gd) if gd <= 0.05 else 0.0
  return dict(approach=-0.5 * fd - 1.0 * pd, lift=gate * lift,
              goal=gate * (0.9 - 2 * gd), bonus=gate * bonus)


def np_box_sdf(p, c, q, h, v):
  best = np.inf
  for k in range(len(c)):
    if not v[k]:
      continue
    r = Rotation.from_quat(np.r_[q[k][1:], q[k][0]])
    local = r.inv().apply(p - c[k])
    d = np.abs(local) - h[k]
    out = np.linalg.norm(np.maximum(d, 0))
    best = min(best, out + min(d.max(), 0))
  return best


def test_track_score_matches_numpy():
  rng = np.random.default_rng(0)
  f = jax.jit(lambda *a: rewards.track_score(*rewards.track_errors(*a)))
  for _ in range(20):
    args = (rng.normal(size=3) * 0.1, _rand_quat(rng), rng.normal(size=22),
            rng.normal(size=3) * 0.1, _rand_quat(rng), rng.normal(size=22))
    want = np_track(*args)[0]
    got = f(*[jnp.asarray(a, jnp.float32) for a in args])
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-7)


def test_track_score_is_one_at_the_reference():
  q = jnp.array([0.5, 0.5, 0.5, 0.5])
  dw, dphi, dth = rewards.track_errors(jnp.ones(3), q, jnp.ones(5), jnp.ones(3), -q,
                                       jnp.ones(5))
  np.testing.assert_allclose(rewards.track_score(dw, dphi, dth), 1.0, atol=1e-5)


def test_pose_weight_linear_decay_to_floor():
  t = np.arange(0, 120)
  want = np.maximum(0.15, 1 - 0.85 * t / 80)
  np.testing.assert_allclose(jax.vmap(rewards.pose_weight)(t), want, atol=1e-6)
  assert float(rewards.pose_weight(0)) == 1.0
  np.testing.assert_allclose(rewards.pose_weight(80), 0.15, atol=1e-6)
  np.testing.assert_allclose(rewards.pose_reward(0.8, 0.5), 0.55 * 0.5 * 0.8)
  np.testing.assert_allclose(rewards.contact_reward(0.8, 1.0), 0.25 * 0.8)
  assert float(rewards.contact_reward(0.8, 0.0)) == 0.0


def test_task_terms_match_numpy():
  rng = np.random.default_rng(1)
  f = jax.jit(rewards.task_terms)
  goal = np.array([0.0, 0.0, 0.9])
  seen_gate = seen_bonus = seen_high = 0
  for i in range(60):
    obj = np.array([0, 0, rng.uniform(0.6, 0.95)])
    if i % 3 == 0:
      obj = goal + rng.normal(size=3) * 0.02
    spread = 0.03 if i % 2 else 0.3
    tips = obj + rng.normal(size=(5, 3)) * spread
    palm = obj + rng.normal(size=3) * (0.03 if i % 2 else 0.3)
    az = rng.uniform(-1, 1)
    want = np_task(tips, palm, obj, goal, az)
    got = f(*[jnp.asarray(a, jnp.float32) for a in (tips, palm, obj, goal, az)])
    for k, v in want.items():
      np.testing.assert_allclose(got[k], v, rtol=1e-4, atol=1e-5, err_msg=k)
    seen_gate += float(got["gate"])
    seen_bonus += want["bonus"] > 0
    seen_high += obj[2] >= 0.8 and float(got["gate"]) > 0
  assert seen_gate > 0 and seen_bonus > 0 and seen_high > 0  # every branch ran


def test_box_sdf_matches_numpy():
  rng = np.random.default_rng(2)
  c = rng.normal(size=(3, 3)) * 0.03
  q = np.stack([_rand_quat(rng) for _ in range(3)])
  h = rng.uniform(0.01, 0.04, size=(3, 3))
  v = np.array([1.0, 1.0, 0.0])
  pts = rng.normal(size=(40, 3)) * 0.05
  got = rewards.box_sdf(*[jnp.asarray(a, jnp.float32) for a in (pts, c, q, h, v)])
  want = [np_box_sdf(p, c, q, h, v) for p in pts]
  np.testing.assert_allclose(got, want, atol=2e-5)
  assert (np.asarray(got) < 0).any() and (np.asarray(got) > 0).any()


def test_contact_indicator_and_sad():
  region = np.array([[0.0, 0, 0], [0.1, 0, 0]])
  valid = np.array([1.0, 0.0])  # the second point is padding
  tips = np.array([[0.005, 0, 0], [0.1, 0, 0], [0.0, 0.03, 0]])
  rd = rewards.region_distance(jnp.asarray(tips), jnp.asarray(region), jnp.asarray(valid))
  np.testing.assert_allclose(rd, [0.005, 0.1, 0.03], atol=1e-6)
  surface = jnp.array([0.0, 0.0, 0.05])
  b, on, touch = rewards.contact_indicator(rd, surface, 0.02, 0.01, 1)
  assert float(b) == 1.0 and on.tolist() == [True, False, False]
  assert touch.tolist() == [True, True, False]
  b2, _, _ = rewards.contact_indicator(rd, surface, 0.02, 0.01, 2)
  assert float(b2) == 0.0
  np.testing.assert_allclose(rewards.success_affordance_distance(rd, touch),
                             (0.005 + 0.1) / 2, atol=1e-6)
  none = jnp.zeros(3, bool)
  np.testing.assert_allclose(rewards.success_affordance_distance(rd, none),
                             np.mean([0.005, 0.1, 0.03]), atol=1e-6)


def test_intent_reward_is_the_bonus_weighted_by_sad():
  f = jax.jit(rewards.intent_reward)
  for bonus, sad, scale in [(0.0, 0.0, 0.02), (0.8, 0.01, 0.02),
                            (1.0, 0.04, 0.02), (0.5, 0.3, 0.05)]:
    np.testing.assert_allclose(f(jnp.float32(bonus), jnp.float32(sad), scale),
                               bonus * np.exp(-sad / scale), rtol=1e-6, atol=1e-9)
  # closer to the intended region pays more, and nothing without the bonus
  assert f(1.0, 0.01) > f(1.0, 0.04) > 0.0 == f(0.0, 0.0)


def test_intent_gate_is_one_at_zero_strength_and_the_sad_weight_at_one():
  f = jax.jit(rewards.intent_gate)
  for sad, strength, scale in [(0.0, 1.0, 0.02), (0.04, 1.0, 0.02),
                               (0.04, 0.5, 0.02), (0.3, 0.25, 0.05), (0.1, 0.0, 0.02)]:
    np.testing.assert_allclose(f(jnp.float32(sad), jnp.float32(strength), scale),
                               1 - strength + strength * np.exp(-sad / scale),
                               rtol=1e-6, atol=1e-9)
  assert float(f(0.04, 0.0)) == 1.0          # off: the paper's task terms
  assert float(f(0.0, 1.0)) == 1.0           # on the requested part: all of it
  assert 0.13 < float(f(0.04, 1.0)) < 0.14   # ISR's 4 cm away: 14 %


def _run_success(dists, required=20):
  hold = succ = latch = jnp.zeros(())
  out = []
  for d in dists:
    hold, succ, latch = rewards.success_update(hold, succ, latch, jnp.float32(d),
                                               0.05, required)
    out.append((float(hold), float(succ), float(latch)))
  return out


def test_success_needs_20_consecutive_steps_latched_needs_one():
  near, far = 0.01, 0.2
  # 19 near steps, one far, then 19 near: never 20 in a row.
  traj = [near] * 19 + [far] + [near] * 19
  out = _run_success(traj)
  assert out[-1][1] == 0.0 and out[0][2] == 1.0
  # 20 in a row: success at exactly the 20th step and it stays after leaving.
  out = _run_success([far] * 5 + [near] * 20 + [far] * 5)
  assert [o[1] for o in out].index(1.0) == 24
  assert out[-1][1] == 1.0 and out[-1][0] == 0.0
  # A single touch latches the baselines' rule only.
  out = _run_success([far, near, far, far])
  assert out[-1] == (0.0, 0.0, 1.0)
  # Exactly on the radius counts (<=), beyond it does not.
  assert _run_success([0.05])[0][2] == 1.0
  assert _run_success([0.0501])[0][2] == 0.0


def test_principal_inertia_and_invweight():
  rng = np.random.default_rng(3)
  a = rng.normal(size=(3, 3))
  inertia = a @ a.T + 0.1 * np.eye(3)
  diag, quat = object_bank.principal_inertia(inertia)
  rot = Rotation.from_quat(np.r_[quat[1:], quat[0]]).as_matrix()
  np.testing.assert_allclose(rot @ np.diag(diag) @ rot.T, inertia, atol=1e-10)
  inv = object_bank.free_body_invweight(2.0, diag)
  np.testing.assert_allclose(inv, [0.5, np.mean(1 / diag)])


def test_invweight_matches_mujoco():
  """The bank's body_invweight0 for a lone free body equals MuJoCo's."""
  import mujoco  # pylint: disable=g-import-not-at-top
  xml = """<mujoco><worldbody><body name="o"><freejoint/>
    <inertial pos="0.01 0 0" mass="0.3" diaginertia="0.002 0.003 0.004"/>
    <geom type="box" size="0.02 0.02 0.02" mass="0"/></body></worldbody></mujoco>"""
  m = mujoco.MjModel.from_xml_string(xml)
  want = m.body_invweight0[1]
  got = object_bank.free_body_invweight(0.3, np.array([0.002, 0.003, 0.004]))
  np.testing.assert_allclose(got, want, rtol=1e-6)
  dof = object_bank.free_joint_dof_invweight(0.3, np.array([0.01, 0, 0]),
                                             np.diag([0.002, 0.003, 0.004]))
  np.testing.assert_allclose(np.repeat(dof, 3), m.dof_invweight0, rtol=1e-6)


def test_make_row_parks_unused_slots_and_rejects_bad_input():
  coll = dict(box_center=np.zeros((1, 3)), box_quat=np.array([[1.0, 0, 0, 0]]),
              box_half=np.array([[0.02, 0.03, 0.04]]))
  pts, valid = np.zeros((4, 3)), np.array([1.0, 1, 0, 0])
  row = object_bank.make_row("cube", coll, pts, valid, np.zeros(8), np.zeros((2, 3)),
                             max_boxes=3)
  assert row["box_valid"].tolist() == [1.0, 0.0, 0.0]
  np.testing.assert_allclose(row["box_half"][1:], object_bank.PARKED_HALF)
  np.testing.assert_allclose(row["bottom"], -0.04)
  assert row["mass"] > 0 and np.all(row["inertia_diag"] > 0)
  with pytest.raises(ValueError, match="cube"):
    object_bank.make_row("cube", coll, pts, np.zeros(4), np.zeros(8),
                         np.zeros((2, 3)), max_boxes=3)
  with pytest.raises(ValueError, match="cube"):
    object_bank.make_row("cube", coll, pts, valid, np.full(8, np.nan),
                         np.zeros((2, 3)), max_boxes=3)


def test_subsample_points_keeps_spread():
  pts = np.concatenate([np.zeros((50, 3)), np.ones((1, 3))])
  out, v = object_bank.subsample_points(pts, np.ones(51), 2)
  assert v.tolist() == [1.0, 1.0]
  np.testing.assert_allclose(sorted(out[:, 0]), [0.0, 1.0])
