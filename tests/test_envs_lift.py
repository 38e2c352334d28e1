"""LiftEnv on the CPU: shapes, stability, per-world objects, rewards on recorded
states vs NumPy/MuJoCo, NaN resets, auto-reset, config errors.

One small env is built and its wrapped reset/step jitted once per module (MJX
compile dominates); every MJX test reuses them.
"""

import copy
import json
import os
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from second_grasp_jax import config as cfglib
from second_grasp_jax import envs
from second_grasp_jax.envs import lift, object_bank, rewards, scene

sys.path.insert(0, os.path.dirname(__file__))
from test_envs_rewards import np_box_sdf, np_task  # noqa: E402  float64 references

WORLDS = 3
EPISODE = 20
SMALL = {
    "max_boxes": 2, "data.synthetic_objects": 6, "hand_table_collision": False,
    "solver_iterations": 2, "ls_iterations": 3, "max_contact_points": 8,
    "max_geom_pairs": 4, "spawn_xy_noise": 0.0,
}


@pytest.fixture(scope="module")
def env():
  return envs.load("ShadowLift", config_overrides=SMALL)


@pytest.fixture(scope="module")
def fns(env):
  wrapped = envs.wrap_for_brax_training(env, episode_length=EPISODE)
  return wrapped, jax.jit(wrapped.reset), jax.jit(wrapped.step)


@pytest.fixture(scope="module")
def first(fns):
  _, reset, _ = fns
  return reset(jax.random.split(jax.random.PRNGKey(3), WORLDS))


@pytest.fixture(scope="module")
def settle(env, fns, first):
  """EPISODE zero-action steps: the objects fall, rest, then auto-reset."""
  _, _, step = fns
  states = [first]
  a = jnp.zeros((WORLDS, env.action_size))
  for _ in range(EPISODE):
    states.append(step(states[-1], a))
  return states


@pytest.fixture(scope="module")
def random_rollout(env, fns, first):
  _, _, step = fns
  rng = np.random.default_rng(0)
  states, actions = [first], []
  for _ in range(12):
    a = jnp.asarray(rng.uniform(-1, 1, (WORLDS, env.action_size)), jnp.float32)
    actions.append(a)
    states.append(step(states[-1], a))
  return states, actions


def _finite(tree):
  return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree)
             if jnp.issubdtype(x.dtype, jnp.floating))


def test_shapes_and_keys(env, first, random_rollout):
  size = env.observation_size
  assert set(size) == {"state", "privileged_state"}
  assert env.action_size == 6 + len(env.index.finger_qpos)
  for k, shape in size.items():
    assert first.obs[k].shape == (WORLDS,) + shape
  assert size["privileged_state"][0] > size["state"][0]
  last = random_rollout[0][-1]
  assert first.reward.shape == first.done.shape == (WORLDS,)
  assert (jax.tree_util.tree_structure(first) ==
          jax.tree_util.tree_structure(last))
  for k in lift.REWARD_TERMS:
    assert f"reward/{k}" in first.metrics
  for k in ("success", "success_latched", "sad", "sad_at_success", "theta",
            "theta_at_success", "object_id", "nan_resets"):
    assert k in first.info


def test_no_nan_over_random_episode(random_rollout):
  states, _ = random_rollout
  for s in states:
    assert _finite(s.obs) and _finite(s.reward) and _finite(s.metrics)
    assert float(jnp.sum(s.metrics["nan_resets"])) == 0.0


def test_worlds_hold_different_objects(env, first):
  rows = np.asarray(first.info["object_id"])
  assert len(set(rows.tolist())) == WORLDS, rows
  models = jax.vmap(env.world_model)(jnp.asarray(rows))
  g, b = env.index.object_geoms, env.index.object_body
  sizes = np.asarray(models.geom_size)[:, g]
  np.testing.assert_allclose(sizes, np.asarray(env.bank.box_half)[rows], rtol=1e-6)
  assert not np.allclose(sizes[0], sizes[1]) and not np.allclose(sizes[1], sizes[2])
  mass = np.asarray(models.body_mass)[:, b]
  np.testing.assert_allclose(mass, np.asarray(env.bank.mass)[rows], rtol=1e-6)
  assert len(set(np.round(mass, 6).tolist())) == WORLDS
  np.testing.assert_allclose(np.asarray(models.geom_rbound)[:, g],
                             np.linalg.norm(sizes, axis=-1), rtol=1e-6)


def test_a_new_reset_key_redraws_the_worlds_objects(env, fns, first):
  # ppo.num_resets_per_eval > 0 relies on this: Brax resets every world with
  # fresh keys between epochs, and only then do worlds change object.
  _, reset, _ = fns
  draws = [np.asarray(first.info["object_id"]).tolist()]
  for seed in (4, 5, 6, 7):
    draws.append(np.asarray(
        reset(jax.random.split(jax.random.PRNGKey(seed), WORLDS)).info["object_id"]).tolist())
  assert all(len(set(d)) == WORLDS for d in draws), draws
  assert len({tuple(d) for d in draws}) > 1, draws
  seen = {r for d in draws for r in d}
  assert len(seen) > WORLDS and seen <= set(range(env.bank.size)), draws


def test_objects_rest_on_their_own_geometry(env, settle):
  """After the fall each object rests with its own lowest proxy on the table,
  and the table contacts are on different geometry per world."""
  s = settle[EPISODE - 1]
  rows = np.asarray(s.info["object_id"])
  z = np.asarray(s.data.xpos[:, env.index.object_body, 2])
  bottom = np.asarray(env.bank.bottom)[rows]
  yaw_free = np.abs(np.asarray(s.data.xquat[:, env.index.object_body, 1:3])).max()
  assert yaw_free < 0.05  # still upright
  np.testing.assert_allclose(z + bottom, 0.6, atol=4e-3)
  assert np.ptp(z) > 0.005  # different heights: different objects
  contact = s.data._impl.contact
  geom = np.asarray(contact.geom)
  dist = np.asarray(contact.dist)
  obj_geoms = set(env.index.object_geoms.tolist())
  table = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
  heights = []
  for w in range(WORLDS):
    on_table = [(geom[w, c, 0] == table and geom[w, c, 1] in obj_geoms) or
                (geom[w, c, 1] == table and geom[w, c, 0] in obj_geoms)
                for c in range(geom.shape[1])]
    active = np.array(on_table) & (dist[w] < 1e-3)
    assert active.any(), f"world {w}: no object-table contact"
    heights.append(z[w])
  assert len(set(np.round(heights, 4).tolist())) == WORLDS


def test_episode_end_auto_resets_to_first_state(env, first, settle):
  last = settle[EPISODE]
  assert np.all(np.asarray(last.done) == 1.0)
  np.testing.assert_allclose(last.data.qpos, first.data.qpos, atol=1e-6)
  np.testing.assert_array_equal(last.info["object_id"], first.info["object_id"])
  assert float(jnp.max(last.info["t"])) == 0.0
  assert float(jnp.max(settle[EPISODE - 1].info["t"])) == EPISODE - 1


def _np_reference(env, before, action, after, w):
  """Float64 reward terms of world `w` from a recorded state (MuJoCo C for FK)."""
  cfg, idx, bank = env.config, env.index, env.bank
  row = int(after.info["object_id"][w])
  f64 = lambda x: np.asarray(x, np.float64)
  xpos, xquat = f64(after.data.xpos[w]), f64(after.data.xquat[w])
  obj_p, obj_q = xpos[idx.object_body], xquat[idx.object_body]
  rot = np.zeros(9)
  mujoco.mju_quat2Mat(rot, obj_q)
  rot = rot.reshape(3, 3)
  h = f64(bank.pseudo_h[row])
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[idx.wrist_qpos] = h[:6]
  mujoco.mj_kinematics(m, d)
  ref_p = obj_p + rot @ d.xpos[idx.wrist_body]
  ref_q = np.zeros(4)
  mujoco.mju_mulQuat(ref_q, obj_q, d.xquat[idx.wrist_body])
  wp, wq = xpos[idx.wrist_body], xquat[idx.wrist_body]
  theta = f64(after.data.qpos[w])[idx.finger_qpos]
  dw = np.linalg.norm(wp - ref_p)
  rel = np.zeros(4)
  mujoco.mju_mulQuat(rel, np.r_[wq[0], -wq[1:]], ref_q)
  dphi = 2 * np.arctan2(np.linalg.norm(rel[1:]), abs(rel[0]))
  dth = np.abs(theta - h[6:]).sum()
  track = np.exp(-7 * dw - 2 * dphi - 0.12 * dth)
  t = float(before.info["t"][w])
  kappa = max(0.15, 1 - 0.85 * t / 80)
  tips = f64(after.data.site_xpos[w])[idx.fingertip_sites]
  tips_obj = (tips - obj_p) @ rot
  pts, valid = f64(bank.contact_points[row]), f64(bank.contact_valid[row]) > 0
  region = np.linalg.norm(tips_obj[:, None] - pts[None], axis=-1)[:, valid].min(1)
  sdf = [np_box_sdf(p, f64(bank.box_center[row]), f64(bank.box_quat[row]),
                    f64(bank.box_half[row]), f64(bank.box_valid[row]) > 0)
         for p in tips_obj]
  on = (np.array(sdf) < cfg.reward.touch_threshold) & (region < cfg.reward.region_threshold)
  b = float(on.sum() >= cfg.reward.min_fingertips)
  palm = f64(after.data.site_xpos[w])[idx.palm_site]
  goal = f64(after.info["goal"][w])
  task = np_task(tips, palm, obj_p, goal, float(action[w, 2]))
  touching = np.array(sdf) < cfg.reward.touch_threshold
  sad = region[touching].mean() if touching.any() else region.mean()
  task["intent"] = (cfg.reward.intent * task["bonus"]
                    * np.exp(-sad / cfg.reward.intent_scale))
  g = cfg.reward.intent_gate
  for term in ("lift", "goal", "bonus"):
    task[term] *= 1 - g + g * np.exp(-sad / cfg.reward.intent_scale)
  return {"pose": 0.55 * kappa * track, "contact": 0.25 * b * track, **task}, track


def test_reward_terms_match_numpy_on_recorded_states(env, random_rollout):
  states, actions = random_rollout
  checked = 0
  for k in (1, 6, 12):
    before, after, a = states[k - 1], states[k], actions[k - 1]
    for w in range(WORLDS):
      want, track = _np_reference(env, before, np.asarray(a), after, w)
      np.testing.assert_allclose(after.metrics["reward/track"][w], track,
                                 rtol=2e-3, atol=1e-6)
      for term, value in want.items():
        np.testing.assert_allclose(after.metrics[f"reward/{term}"][w], value,
                                   rtol=2e-3, atol=2e-5, err_msg=f"{term} w{w}")
      total = sum(want.values())
      np.testing.assert_allclose(after.reward[w], total, rtol=2e-3, atol=5e-5)
      checked += 1
  assert checked == 9


def test_nan_world_is_reset_and_counted(env, fns, random_rollout):
  _, _, step = fns
  state = random_rollout[0][4]
  a = jnp.zeros((WORLDS, env.action_size))
  clean = step(state, a)
  poisoned = state.replace(data=state.data.replace(
      qvel=state.data.qvel.at[0].set(jnp.nan)))
  out = step(poisoned, a)
  np.testing.assert_array_equal(out.metrics["nan_resets"], [1.0, 0.0, 0.0])
  assert float(out.done[0]) == 1.0
  assert _finite(out.obs) and _finite(out.reward) and _finite(out.data.qpos)
  np.testing.assert_allclose(out.data.qpos[0], state.info["first_state"].qpos[0],
                             atol=1e-6)
  np.testing.assert_allclose(out.data.qpos[1:], clean.data.qpos[1:], atol=1e-6)
  np.testing.assert_allclose(out.reward[1:], clean.reward[1:], atol=1e-6)


def test_wrist_fk_matches_mujoco(env):
  m, idx = env.mj_model, env.index
  chain = scene.wrist_chain(m, idx)
  d = mujoco.MjData(m)
  rng = np.random.default_rng(5)
  fk = jax.jit(lambda q: lift.wrist_fk(chain, q))
  for _ in range(5):
    q = rng.uniform(-2, 2, 6) * np.r_[0.2, 0.2, 0.2, 1, 1, 1]
    d.qpos[:] = m.qpos0
    d.qpos[idx.wrist_qpos] = q
    mujoco.mj_kinematics(m, d)
    pos, quat = fk(jnp.asarray(q, jnp.float32))
    np.testing.assert_allclose(pos, d.xpos[idx.wrist_body], atol=1e-5)
    sign = np.sign(np.dot(quat, d.xquat[idx.wrist_body]))
    np.testing.assert_allclose(sign * np.asarray(quat), d.xquat[idx.wrist_body],
                               atol=1e-5)


def test_initial_hand_is_palm_down_above_the_object(env, first):
  idx = env.index
  palm_rot = np.asarray(first.data.site_xmat[0, idx.palm_site]).reshape(3, 3)
  np.testing.assert_allclose(palm_rot[:, 2], [0, 0, -1], atol=1e-4)
  palm = np.asarray(first.data.site_xpos[:, idx.palm_site])
  obj = np.asarray(first.data.xpos[:, idx.object_body])
  np.testing.assert_allclose(palm[:, :2], obj[:, :2], atol=1e-4)
  assert np.all(palm[:, 2] > obj[:, 2])


def test_bad_config_names_the_key():
  with pytest.raises(ValueError, match="no_such_key"):
    envs.load("ShadowLift", config_overrides={"no_such_key": 1})
  with pytest.raises(ValueError, match="impl"):
    envs.load("ShadowLift", config_overrides={"impl": "cuda"})
  with pytest.raises(ValueError, match="ctrl_dt"):
    envs.load("ShadowLift", config_overrides={"sim_dt": 0.007})
  with pytest.raises(ValueError, match="warp.graph_mode"):
    envs.load("ShadowLift", config_overrides={"warp.graph_mode": "fast"})
  with pytest.raises(ValueError, match="Nope"):
    envs.load("NopeLift")


def test_impl_warp_without_warp_says_what_to_install(monkeypatch):
  import sys  # pylint: disable=g-import-not-at-top
  monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # import fails as if absent
  with pytest.raises(ValueError, match="warp-lang"):
    envs.load("ShadowLift", config_overrides={"impl": "warp", **SMALL})


def _write_run(tmp_path, nq_hand, num_tips):
  """Two good objects and one without collision.npz, in the documented layout."""
  objects = tmp_path / "objects"
  ids = ["cube", "bar", "ghost"]
  records = [dict(id=i, category="test", split="train", scale=0.1,
                  scale_extent="max", part_names=["body"], mesh_path=f"{i}/mesh.ply",
                  face_part_path=f"{i}/face_part.npy",
                  collision_path=f"{i}/collision.npz", source="test", hashes={},
                  mass=0.1, n_faces=0, n_vertices=0, collision_method="box")
             for i in ids]
  objects.mkdir()
  (objects / "manifest.json").write_text(json.dumps(
      {"format": "second-grasp-objects/1", "objects": records}))
  halves = {"cube": [[0.03, 0.03, 0.03]], "bar": [[0.08, 0.015, 0.015],
                                                  [0.015, 0.03, 0.015]]}
  for oid, half in halves.items():
    (objects / oid).mkdir()
    p = len(half)
    np.savez(objects / oid / "collision.npz", box_center=np.zeros((p, 3)),
             box_quat=np.tile([1.0, 0, 0, 0], (p, 1)), box_half=np.array(half),
             mass=np.float64(0.1 * p), com=np.zeros(3),
             inertia=np.eye(3) * 1e-4 * p, density=np.float64(500))
  n = 8
  contact = tmp_path / "contact"
  contact.mkdir()
  m = 4  # cube#0, bar#0, bar#1, ghost#0
  np.savez(contact / "contact_maps.npz", points=np.random.default_rng(0).normal(
      size=(m, n, 3)) * 0.02, normals=np.zeros((m, n, 3)), scores=np.ones((m, n)),
           valid=np.ones((m, n), bool), object_index=np.array([0, 1, 1, 2]),
           intent_index=np.array([0, 0, 1, 0]))
  ik = tmp_path / "ik" / "shadow"
  ik.mkdir(parents=True)
  np.savez(ik / "pseudo_poses.npz", h=np.zeros((m, nq_hand)),
           theta=np.zeros((m, nq_hand - 6)), wrist_pos=np.zeros((m, 3)),
           wrist_rot=np.zeros((m, 3)), residual=np.zeros(m),
           fingertip_targets=np.zeros((m, num_tips, 3)))
  return objects, contact, ik


def test_env_from_run_dirs_skips_bad_objects(tmp_path, env):
  nq, tips = len(env.index.hand_qpos), len(env.index.fingertip_sites)
  objects, contact, ik = _write_run(tmp_path, nq, tips)
  e = envs.load("ShadowLift", config_overrides={
      **SMALL, "data.objects_dir": str(objects), "data.contact_dir": str(contact),
      "data.pseudo_pose_dir": str(ik)})
  assert e.bank.size == 3
  assert e.row_names == ["cube#0", "bar#0", "bar#1"]
  assert len(e.skipped) == 1 and "ghost" in e.skipped[0]
  np.testing.assert_allclose(e.bank.box_half[1], [[0.08, 0.015, 0.015],
                                                  [0.015, 0.03, 0.015]])
  np.testing.assert_allclose(e.bank.mass, [0.1, 0.2, 0.2], rtol=1e-6)
  with pytest.raises(ValueError, match="contact_dir"):
    envs.load("ShadowLift", config_overrides={
        **SMALL, "data.objects_dir": str(objects),
        "data.contact_dir": str(tmp_path / "missing"),
        "data.pseudo_pose_dir": str(ik)})


def test_bank_geometry_features_are_fixed_size(env):
  bank = object_bank.synthetic(5, 3, len(env.index.hand_qpos),
                               len(env.index.fingertip_sites), seed=1)
  assert bank.geo.shape == (5, 3 * object_bank.GEO_PER_BOX)
  assert bank.region.shape == (5, 9)
  assert np.all(np.isfinite(np.asarray(bank.geo)))
  axis = np.asarray(bank.region[:, 3:6])
  np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, atol=1e-5)


def test_cli_registers_env_check():
  import argparse  # pylint: disable=g-import-not-at-top
  from second_grasp_jax.envs import cli  # pylint: disable=g-import-not-at-top
  parser = argparse.ArgumentParser()
  cli.register(parser.add_subparsers(dest="command"))
  args = parser.parse_args(["env-check", "--worlds", "2", "--set", "max_boxes=2"])
  assert args.func is not None and args.worlds == 2 and args.set == ["max_boxes=2"]
  assert "env-check" in parser.format_help()


def test_reset_where_resets_per_world_leaves_and_keeps_shared_buffers():
  from second_grasp_jax.envs import wrapper
  done = jnp.array([1.0, 0.0, 1.0])
  first = jnp.zeros((3, 2))
  now = jnp.ones((3, 2))
  np.testing.assert_array_equal(wrapper.reset_where(done, first, now),
                                [[0, 0], [1, 1], [0, 0]])
  # warp Data holds zero-size and shared (not per world) buffers: left as they are.
  empty = jnp.zeros((0,))
  assert wrapper.reset_where(done, empty, empty).shape == (0,)
  shared = jnp.arange(5.0)
  np.testing.assert_array_equal(wrapper.reset_where(done, -shared, shared), shared)
  assert wrapper.reset_where(jnp.array(1.0), jnp.zeros(()), jnp.ones(())) == 0.0


def test_warp_buffer_defaults_cover_a_scripted_grasp():
  """envs.budget replays palm-down, close, lift in MuJoCo C (no buffer limits):
  the default warp budget must hold its contacts and constraint rows (the old
  48 / 192 did not: rows were dropped under impl=warp)."""
  from second_grasp_jax.envs import budget
  big = envs.load("ShadowLift", config_overrides={"data.synthetic_objects": 16})
  counts = budget.squeeze_counts(big, range(16))  # 52 contacts / 268 rows
  cfg = big.config.warp
  assert counts["max_ncon"] > 8 and counts["max_nefc"] > 40  # the hand touched
  assert counts["max_ncon"] <= cfg.contacts_per_world, counts
  assert counts["max_nefc"] <= cfg.njmax, counts


def test_the_hand_starts_clear_of_tall_objects(env):
  """Worlds whose object reaches up to the open hand get the hand raised by the
  difference (plus hand_init.object_clearance); short objects keep it."""
  # 25 cm taller, same boxes: the hand must rise past the hands package's 1 m
  # wrist z limit (env wrist_z_max)
  tall = env.bank.replace(top=env.bank.top + 0.25)
  env_tall = lift.LiftEnv(env.config, bank=tall)
  rows = jnp.arange(2)
  keys = jax.random.split(jax.random.PRNGKey(0), 2)
  reset = jax.jit(jax.vmap(env_tall.reset_with_object))
  s = reset(keys, rows)
  g = np.asarray(env.index.hand_geoms)
  rbound = env.mj_model.geom_rbound[g]
  hand_low = (np.asarray(s.data.geom_xpos)[:, g, 2] - rbound).min(axis=1)
  obj_top = np.asarray(s.data.xpos[:, env.index.object_body, 2]) + np.asarray(tall.top)[:2]
  np.testing.assert_allclose(hand_low, obj_top + env.config.hand_init.object_clearance,
                             atol=2e-3)
  wz = int(env.index.wrist_qpos[2])
  np.testing.assert_allclose(np.asarray(s.data.ctrl)[:, env.index.wrist_ctrl[2]],
                             np.asarray(s.data.qpos)[:, wz], atol=1e-6)
  short = jax.jit(jax.vmap(env.reset_with_object))(keys, rows)
  np.testing.assert_allclose(np.asarray(short.data.qpos)[:, wz],
                             float(env._qpos0[wz]), atol=1e-6)  # pylint: disable=protected-access


def test_rows_the_wrist_limit_keeps_inside_are_named(env, capsys):
  tall = env.bank.replace(top=env.bank.top + 0.25)
  lift.LiftEnv(env.config, bank=tall)
  assert "short of clearing" not in capsys.readouterr().err
  from second_grasp_jax import config as cfglib
  low = cfglib.apply_overrides(env.config, {"wrist_z_max": 1.0})
  lift.LiftEnv(low, bank=tall)
  err = capsys.readouterr().err
  assert "bank rows start with the hand" in err and "row0" in err


def test_mass_scale_matches_mujoco_on_the_scaled_body(env):
  """world_model(row, s) equals MuJoCo C's own constants for mass/inertia x s."""
  row, s = 1, 2.5
  b, dof = int(env._idx.object_body), int(env._idx.object_dof)
  m = env.mj_model_for_row(row)
  m.body_mass[b] *= s
  m.body_inertia[b] *= s
  mujoco.mj_setConst(m, mujoco.MjData(m))
  got = env.world_model(jnp.int32(row), s)
  np.testing.assert_allclose(np.asarray(got.body_mass)[b], m.body_mass[b], rtol=1e-6)
  np.testing.assert_allclose(np.asarray(got.body_inertia)[b], m.body_inertia[b],
                             rtol=1e-6)
  np.testing.assert_allclose(np.asarray(got.body_invweight0)[b],
                             m.body_invweight0[b], rtol=1e-4)
  np.testing.assert_allclose(np.asarray(got.dof_invweight0)[dof:dof + 6],
                             m.dof_invweight0[dof:dof + 6], rtol=1e-4)


def test_mass_scale_is_drawn_per_world_in_its_range():
  e = envs.load("ShadowLift", config_overrides={**SMALL,
                                                "randomize.mass_scale": (0.5, 3.0)})
  keys = jax.random.split(jax.random.PRNGKey(0), 256)
  s = np.asarray(jax.vmap(e._draw_mass_scale)(keys))
  assert 0.5 <= s.min() < 0.6 and 2.7 < s.max() <= 3.0
  assert abs(np.median(np.log(s)) - 0.5 * np.log(1.5)) < 0.15  # log-uniform
  with pytest.raises(ValueError, match="randomize.mass_scale"):
    envs.load("ShadowLift", config_overrides={**SMALL,
                                              "randomize.mass_scale": (2.0, 1.0)})


def test_object_scales_repeat_each_row_scaled_about_the_origin(tmp_path, env):
  """randomize.object_scales: K x len(scales) rows; geometry, points and targets
  x s, mass x s^3, inertia x s^5; the pseudo pose's wrist moves with the
  contact region (checked through the env's own wrist FK)."""
  nq, tips = len(env.index.hand_qpos), len(env.index.fingertip_sites)
  objects, contact, ik = _write_run(tmp_path, nq, tips)
  h = np.zeros((4, nq))
  h[:, :3] = [0.01, -0.02, 0.15]
  h[:, 3] = np.pi
  poses = dict(np.load(ik / "pseudo_poses.npz"))
  np.savez(ik / "pseudo_poses.npz", **{**poses, "h": h})
  dirs = {"data.objects_dir": str(objects), "data.contact_dir": str(contact),
          "data.pseudo_pose_dir": str(ik)}
  e = envs.load("ShadowLift", config_overrides={
      **SMALL, **dirs, "randomize.object_scales": (1.0, 1.25)})
  assert e.row_names == ["cube#0", "cube#0@x1.25", "bar#0", "bar#0@x1.25",
                         "bar#1", "bar#1@x1.25"]
  b = e.bank
  np.testing.assert_array_equal(b.object_index, [0, 0, 1, 1, 1, 1])
  s = 1.25
  np.testing.assert_allclose(b.box_half[3][b.box_valid[3] > 0],
                             s * b.box_half[2][b.box_valid[2] > 0], rtol=1e-6)
  np.testing.assert_allclose(b.contact_points[3], s * b.contact_points[2],
                             rtol=1e-5, atol=1e-7)
  np.testing.assert_allclose(b.mass[1::2], s ** 3 * b.mass[::2], rtol=1e-5)
  np.testing.assert_allclose(b.inertia_diag[1::2], s ** 5 * b.inertia_diag[::2],
                             rtol=1e-5)
  np.testing.assert_allclose(b.top[1::2], s * b.top[::2], rtol=1e-5)
  maps = np.load(contact / "contact_maps.npz")
  centroid = maps["points"][1].mean(0)  # bar#0's valid points (all valid)
  wrist = [np.asarray(lift.wrist_fk(e._chain, jnp.asarray(b.pseudo_h[k, :6]))[0])  # pylint: disable=protected-access
           for k in (2, 3)]
  np.testing.assert_allclose(wrist[1] - wrist[0], (s - 1) * centroid, atol=1e-6)
  np.testing.assert_allclose(b.pseudo_h[3, 6:], b.pseudo_h[2, 6:])
  # max_scaled_extent: a copy whose half diagonal would pass it is left out;
  # the object as made (x1) always stays.
  extent = {name: object_bank.half_diagonal(dict(np.load(objects / name / "collision.npz")))
            for name in ("cube", "bar")}
  np.testing.assert_allclose(extent["cube"], 0.03 * np.sqrt(3), rtol=1e-9)
  np.testing.assert_allclose(extent["bar"], np.linalg.norm([0.08, 0.03, 0.015]),
                             rtol=1e-9)
  cap = 1.25 * 0.5 * (extent["cube"] + extent["bar"])
  capped = envs.load("ShadowLift", config_overrides={
      **SMALL, **dirs, "randomize.object_scales": (1.0, 1.25),
      "randomize.max_scaled_extent": cap})
  assert capped.row_names == ["cube#0", "cube#0@x1.25", "bar#0", "bar#1"]
  # data.max_extent: an object larger than it loads scaled down to it
  fitted = envs.load("ShadowLift", config_overrides={**SMALL, **dirs,
                                                     "data.max_extent": cap / 1.25})
  fb = fitted.bank
  s_bar = cap / 1.25 / extent["bar"]
  assert fitted.row_names == ["cube#0", f"bar#0@x{s_bar:g}", f"bar#1@x{s_bar:g}"]
  np.testing.assert_allclose(fb.box_half[0], e.bank.box_half[0])
  np.testing.assert_allclose(fb.box_half[1], s_bar * e.bank.box_half[2], rtol=1e-6)
  np.testing.assert_allclose(fb.mass[1], s_bar ** 3 * e.bank.mass[2], rtol=1e-5)
  with pytest.raises(ValueError, match="data.max_extent"):
    envs.load("ShadowLift", config_overrides={**SMALL, **dirs, "data.max_extent": -1.0})
  # data.fit_extent: every object loads at exactly that half diagonal, the
  # smaller one scaled up and the larger one down, at constant density
  target = 0.5 * (extent["cube"] + extent["bar"])
  sized = envs.load("ShadowLift", config_overrides={**SMALL, **dirs,
                                                    "data.fit_extent": target})
  s_cube, s_bar = target / extent["cube"], target / extent["bar"]
  assert s_cube > 1 > s_bar
  assert sized.row_names == [f"cube#0@x{s_cube:g}", f"bar#0@x{s_bar:g}",
                             f"bar#1@x{s_bar:g}"]
  real = e.bank.box_valid[0] > 0  # parked slots keep their size
  np.testing.assert_allclose(sized.bank.box_half[0][real],
                             s_cube * e.bank.box_half[0][real], rtol=1e-6)
  np.testing.assert_allclose(sized.bank.mass[1], s_bar ** 3 * e.bank.mass[2], rtol=1e-5)
  for bad_fit in ({"data.fit_extent": -0.1},
                  {"data.fit_extent": 0.1, "data.max_extent": 0.1}):
    with pytest.raises(ValueError, match="data.fit_extent"):
      envs.load("ShadowLift", config_overrides={**SMALL, **dirs, **bad_fit})
  with pytest.raises(ValueError, match="randomize.max_scaled_extent"):
    envs.load("ShadowLift", config_overrides={**SMALL, **dirs,
                                              "randomize.max_scaled_extent": -1.0})
  with pytest.raises(ValueError, match="randomize.object_scales"):
    envs.load("ShadowLift", config_overrides={**SMALL, **dirs,
                                              "randomize.object_scales": ()})


def test_pseudo_pose_reset_starts_at_the_pseudo_wrist_clear_of_the_object(env):
  """randomize.pseudo_pose_reset=1: the wrist starts at the row's pseudo pose
  turned with the object's spawn yaw (the pose reward's reference frame),
  fingers open, raised until the open hand's lowest geom clears the object's
  top; ctrl holds the start; a share of 0.5 mixes both starts."""
  from second_grasp_jax import config as cfglib
  nq = len(env.index.hand_qpos)
  h = np.zeros((env.bank.size, nq), np.float32)
  h[:, 3] = np.pi                        # palm down (the hands package's rx)
  h[0, :3], h[0, 5] = (0.02, -0.01, 0.12), 1.0     # down, turned
  h[1, :3], h[1, 4] = (-0.03, 0.02, 0.02), 1.2     # tilted towards the side
  bank = env.bank.replace(pseudo_h=jnp.asarray(h))
  cfg = cfglib.apply_overrides(env.config, {"randomize.pseudo_pose_reset": 1.0,
                                            "spawn_xy_noise": 0.02,
                                            "spawn_yaw_noise": 3.0})
  e = lift.LiftEnv(cfg, bank=bank)
  rows = jnp.arange(2)
  s = jax.jit(jax.vmap(e.reset_with_object))(jax.random.split(jax.random.PRNGKey(1), 2), rows)
  idx = env.index
  obj = np.asarray(s.data.qpos)[:, idx.object_qpos:idx.object_qpos + 7]
  yaw = 2 * np.arctan2(obj[:, 6], obj[:, 3])
  assert np.all(np.abs(obj[:, :2]) > 1e-4) and np.all(np.abs(yaw) > 1e-3)
  wrist = np.asarray(s.data.qpos)[:, idx.wrist_qpos]
  for k in range(2):
    c, sn = np.cos(yaw[k]), np.sin(yaw[k])
    xy = obj[k, :2] + np.array([[c, -sn], [sn, c]]) @ h[k, :2]
    np.testing.assert_allclose(wrist[k, :2], xy, atol=1e-5)
    assert wrist[k, 2] >= h[k, 2] + obj[k, 2] - 1e-6
    # the orientation the pose reward compares against: object quat x pseudo's
    _, ref_quat = lift.wrist_fk(e._chain, jnp.asarray(h[k, :6]))  # pylint: disable=protected-access
    ref_quat = rewards.quat_mul(jnp.asarray(obj[k, 3:]), ref_quat)
    angle = rewards.rotation_angle(s.data.xquat[k, idx.wrist_body], ref_quat)
    assert float(angle) < 1e-3
  g = np.asarray(idx.hand_geoms)
  low = (np.asarray(s.data.geom_xpos)[:, g, 2] - env.mj_model.geom_rbound[g]).min(1)
  top = obj[:, 2] + np.asarray(bank.top)[:2]
  clear = top + cfg.hand_init.object_clearance
  assert np.all(low >= clear - 2e-3)
  raised = wrist[:, 2] > h[:2, 2] + obj[:, 2] + 1e-4
  assert raised.any()
  np.testing.assert_allclose(low[raised], clear[raised], atol=2e-3)
  np.testing.assert_allclose(np.asarray(s.data.ctrl)[:, idx.wrist_ctrl], wrist, atol=1e-6)
  np.testing.assert_allclose(np.asarray(s.data.qpos)[:, idx.finger_qpos],
                             np.asarray(e._qpos0)[idx.finger_qpos][None].repeat(2, 0))  # pylint: disable=protected-access

  half = lift.LiftEnv(cfglib.apply_overrides(env.config, {
      "randomize.pseudo_pose_reset": 0.5}), bank=bank)
  keys = jax.random.split(jax.random.PRNGKey(2), 64)
  q = np.asarray(jax.jit(jax.vmap(half.reset_with_object))(keys, jnp.zeros(64, jnp.int32)).data.qpos)
  hinges = q[:, idx.wrist_qpos[3:]]
  default = np.asarray(half._qpos0)[idx.wrist_qpos[3:]]  # pylint: disable=protected-access
  from_pseudo = np.abs(hinges - default).max(1) > 1e-4
  assert 16 < from_pseudo.sum() < 48
  with pytest.raises(ValueError, match="randomize.pseudo_pose_reset"):
    envs.load("ShadowLift", config_overrides={**SMALL, "randomize.pseudo_pose_reset": 1.5})


def test_pseudo_pose_starts_the_wrist_limit_keeps_inside_are_named(env, capsys):
  from second_grasp_jax import config as cfglib
  cfg = cfglib.apply_overrides(env.config, {"randomize.pseudo_pose_reset": 1.0})
  lift.LiftEnv(cfg, bank=env.bank)
  assert "pseudo_pose_reset" not in capsys.readouterr().err
  tall = env.bank.replace(top=env.bank.top + 0.6)
  lift.LiftEnv(cfglib.apply_overrides(cfg, {"wrist_z_max": 1.0}), bank=tall)
  err = capsys.readouterr().err
  assert "randomize.pseudo_pose_reset" in err and "row0" in err


def test_region_in_world_observation_matches_numpy(env):
  """observation.region_in_world=True: the actor's region parts are the
  region's centroid and axis moved by the object's pose (MuJoCo's rotation),
  and the default layout is unchanged."""
  from second_grasp_jax import config as cfglib
  e = lift.LiftEnv(cfglib.apply_overrides(env.config, {
      "observation.region_in_world": True, "spawn_yaw_noise": 3.0}), bank=env.bank)
  rows = jnp.arange(2)
  s = jax.jit(jax.vmap(e.reset_with_object))(
      jax.random.split(jax.random.PRNGKey(4), 2), rows)
  layout = {n: (a, b) for n, a, b in e.obs_layout["state"]}
  base = {n for n, _, _ in env.obs_layout["state"]}
  assert set(layout) - base == {"region_rel_palm", "region_axis_world",
                                "fingertips_rel_region", "fingertip_region_dist"}
  assert e.observation_size["state"][0] == (env.observation_size["state"][0]
                                            + 3 + 3 + 4 * len(env.index.fingertip_sites))
  crit = [n for n, _, _ in e.obs_layout["privileged_state"]]
  assert len(crit) == len(set(crit))
  idx = env.index
  for k in range(2):
    obs = np.asarray(s.obs["state"][k], np.float64)
    part = lambda n: obs[layout[n][0]:layout[n][1]]  # noqa: E731
    region = np.asarray(env.bank.region[k], np.float64)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(s.data.xquat[k, idx.object_body], np.float64))
    rot = rot.reshape(3, 3)
    centroid = np.asarray(s.data.xpos[k, idx.object_body]) + rot @ region[:3]
    palm = np.asarray(s.data.site_xpos[k, idx.palm_site])
    tips = np.asarray(s.data.site_xpos[k, idx.fingertip_sites])
    np.testing.assert_allclose(part("region_rel_palm"), centroid - palm, atol=1e-5)
    np.testing.assert_allclose(part("region_axis_world"), rot @ region[3:6], atol=1e-5)
    np.testing.assert_allclose(part("fingertips_rel_region"),
                               (tips - centroid).ravel(), atol=1e-5)
    tips_obj = (tips - np.asarray(s.data.xpos[k, idx.object_body])) @ rot
    pts = np.asarray(env.bank.contact_points[k], np.float64)
    valid = np.asarray(env.bank.contact_valid[k]) > 0
    near = np.linalg.norm(tips_obj[:, None] - pts[None], axis=-1)[:, valid].min(1)
    np.testing.assert_allclose(part("fingertip_region_dist"), np.minimum(near, 1.0),
                               atol=1e-5)


def test_intent_term_is_the_bonus_weighted_by_the_steps_sad(env, first):
  """The env's intent term (weight 0 in the recorded rollouts, where no object
  reaches the goal) on one world's quantities with the object held at the
  goal: bonus x exp(-SAD / intent_scale), SAD over the touching fingertips."""
  info = jax.tree_util.tree_map(lambda x: x[0], first.info)
  data = jax.tree_util.tree_map(lambda x: x[0], first.data)
  q = dict(env._quantities(data, info))  # pylint: disable=protected-access
  f = len(env.index.fingertip_sites)
  q["tips"] = jnp.broadcast_to(q["object_pos"], (f, 3))   # holding: gate = 1
  q["palm"] = q["object_pos"]
  info["goal"] = q["object_pos"]                          # at the goal: bonus = 1
  region = np.linspace(0.005, 0.05, f)
  touching = np.arange(f) % 2 == 0
  q["region_dist"] = jnp.asarray(region, jnp.float32)
  q["surface_dist"] = jnp.asarray(np.where(touching, 0.0, 0.05), jnp.float32)
  terms, extras = env._reward_terms(q, info, jnp.zeros(env.action_size))  # pylint: disable=protected-access
  assert float(terms["bonus"]) == 1.0
  sad = region[touching].mean()
  weight = np.exp(-sad / env.config.reward.intent_scale)
  np.testing.assert_allclose(extras["sad"], sad, rtol=1e-6)
  np.testing.assert_allclose(terms["intent"], weight, rtol=1e-5)
  # reward.intent_gate = g scales the holding terms by 1 - g + g weight and
  # leaves the rest (the intent term included) as they were
  for g in (0.5, 1.0):
    gated = copy.copy(env)
    gated._config = cfglib.apply_overrides(env.config, {"reward.intent_gate": g})  # pylint: disable=protected-access
    gated_terms, _ = gated._reward_terms(q, info, jnp.zeros(env.action_size))  # pylint: disable=protected-access
    for term, value in terms.items():
      factor = 1 - g + g * weight if term in ("lift", "goal", "bonus") else 1.0
      np.testing.assert_allclose(gated_terms[term], factor * float(value),
                                 rtol=1e-5, atol=1e-7, err_msg=f"{term} g={g}")
  assert float(terms["lift"]) > 0 and float(terms["goal"]) > 0  # the test bites


def test_half_diagonal_spans_the_pieces_vertices_not_the_padding():
  """With convex pieces the extent is their vertices' (padding rows and
  vertices beyond piece_nverts ignored); without, the boxes' corners."""
  rng = np.random.default_rng(0)
  verts = np.zeros((3, 5, 3))
  verts[0, :4] = rng.uniform(-0.05, 0.05, (4, 3))
  verts[1, :2] = rng.uniform(-0.02, 0.08, (2, 3))
  verts[0, 4] = verts[2] = 9.0  # beyond the counts: never read
  col = {"piece_verts": verts, "piece_nverts": np.array([4, 2, 0]),
         "box_center": np.zeros((3, 3)), "box_quat": np.tile([1.0, 0, 0, 0], (3, 1)),
         "box_half": np.full((3, 3), 0.5)}
  used = np.concatenate([verts[0, :4], verts[1, :2]])
  np.testing.assert_allclose(object_bank.half_diagonal(col),
                             0.5 * np.linalg.norm(np.ptp(used, axis=0)), rtol=1e-12)
  del col["piece_verts"]
  np.testing.assert_allclose(object_bank.half_diagonal(col), 0.5 * np.sqrt(3), rtol=1e-12)


def test_spread_rows_weighted_gives_worlds_in_proportion():
  from second_grasp_jax.envs import wrapper
  key = jax.random.PRNGKey(2)
  perm = jax.random.permutation(jax.random.fold_in(key, 7), 5)
  np.testing.assert_array_equal(wrapper.spread_rows(key, 12, 5),
                                np.asarray(perm)[np.arange(12) % 5])
  for b, w in ((100, [1, 2, 3, 4]), (7, [1, 1, 1, 1, 3]), (10, [1, 1, 1])):
    for seed in range(4):
      rows = np.asarray(wrapper.spread_rows(jax.random.PRNGKey(seed), b, len(w),
                                            np.array(w, float)))
      counts = np.bincount(rows, minlength=len(w))
      share = b * np.array(w, float) / sum(w)
      assert counts.sum() == b and np.all(counts >= np.floor(share - 1e-6)), (counts, share)
      assert np.all(counts <= np.ceil(share + 1e-6)), (counts, share)
  # equal weights: every row once when B == K, as unweighted
  rows = np.asarray(wrapper.spread_rows(key, 6, 6, np.ones(6)))
  assert sorted(rows.tolist()) == list(range(6))


def test_part_weights_weigh_the_rows_of_a_part(tmp_path, env):
  from second_grasp_jax.envs import wrapper
  nq, tips = len(env.index.hand_qpos), len(env.index.fingertip_sites)
  objects, contact, ik = _write_run(tmp_path, nq, tips)
  parts = [("cube", 0, "body"), ("bar", 0, "body"), ("bar", 1, "handle"),
           ("ghost", 0, "body")]
  (contact / "manifest.json").write_text(json.dumps({"rows": [
      {"object_id": o, "intent_index": k, "part": p} for o, k, p in parts]}))
  dirs = {"data.objects_dir": str(objects), "data.contact_dir": str(contact),
          "data.pseudo_pose_dir": str(ik)}
  e = envs.load("ShadowLift", config_overrides={
      **SMALL, **dirs, "randomize.part_weights": (("handle", 3.0),)})
  assert e.row_names == ["cube#0", "bar#0", "bar#1"]
  np.testing.assert_array_equal(e.row_weights, [1.0, 1.0, 3.0])
  rows = np.asarray(wrapper.spread_rows(jax.random.PRNGKey(0), 50, 3, e.row_weights))
  np.testing.assert_array_equal(np.bincount(rows, minlength=3), [10, 10, 30])
  assert envs.load("ShadowLift", config_overrides={**SMALL, **dirs}).row_weights is None
  with pytest.raises(ValueError, match=r"no row requests \['lid'\].*'body', 'handle'"):
    envs.load("ShadowLift", config_overrides={
        **SMALL, **dirs, "randomize.part_weights": (("lid", 2.0),)})
  for bad in ((("handle", 0.0),), ("handle",), ((3, 1.0),)):
    with pytest.raises(ValueError, match="randomize.part_weights"):
      envs.load("ShadowLift", config_overrides={
          **SMALL, **dirs, "randomize.part_weights": bad})
