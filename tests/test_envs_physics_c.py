"""env.impl="c" (MuJoCo's C engine through a host callback) and MJX's jax impl
against it on a contact-rich step (envs/physics_c.py)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import physics_reference as ref


@pytest.fixture(scope="module")
def big_box_envs():
  bank = ref.big_box_bank(ref.load_env("jax"))
  return {impl: ref.load_env(impl, bank) for impl in ("c", "jax")}


@pytest.fixture(scope="module")
def pressed_c(big_box_envs):
  env = big_box_envs["c"]
  state, touching = ref.pressed_state(env)
  return state, touching, ref.one_step(env, state), ref.free_step(env, state)


def test_c_impl_steps_like_mj_step(big_box_envs):
  """The env's C path is mj_step: three control steps of random actions
  match MuJoCo C stepped by hand with the same controls."""
  env = big_box_envs["c"]
  state = jax.jit(env.reset_with_object)(jax.random.PRNGKey(1), jnp.int32(0))
  m = env.mj_model_for_row(0)
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(state.data.qpos)
  step = jax.jit(env.step)
  actions = jax.random.uniform(jax.random.PRNGKey(2), (3, env.action_size), minval=-1)
  for a in actions:
    state = step(state, a)
    d.ctrl[:] = np.asarray(state.data.ctrl)
    for _ in range(2):
      mujoco.mj_step(m, d)
  np.testing.assert_allclose(np.asarray(state.data.qpos), d.qpos, atol=1e-5)
  np.testing.assert_allclose(np.asarray(state.data.qvel), d.qvel, atol=1e-3)
  assert float(state.info["t"]) == 3.0


def test_jax_impl_pushes_the_object_like_c(big_box_envs, pressed_c):
  _, touching, qvel_c, qvel_free = pressed_c
  env = big_box_envs["jax"]
  assert touching >= 6
  state, _ = ref.pressed_state(env)
  qvel = ref.one_step(env, state)
  # MJX's jax collision functions place contacts a little differently from C's,
  # so the push agrees to about 15 % (0.14 when written); no contact would be 1.
  assert ref.object_push_error(env, qvel, qvel_c, qvel_free) < 0.3


def test_c_impl_needs_one_mass_factor():
  with pytest.raises(ValueError, match="randomize.mass_scale"):
    ref.load_env("c", **{"randomize.mass_scale": (0.5, 2.0)})


@pytest.mark.parametrize("layout", [(6,), (2, 3)])
def test_write_object_sets_the_collision_bounds_in_either_layout(big_box_envs, layout):
  """MJX's jax impl keeps geom_aabb as (ngeom, 6), MuJoCo Warp as (ngeom, 2, 3);
  the row's boxes must land in both (a stale bound culls contacts under Warp)."""
  from second_grasp_jax.envs import object_bank
  env = big_box_envs["jax"]
  model = env.mjx_model
  model = model.tree_replace({"geom_aabb": model.geom_aabb.reshape((-1,) + layout)})
  geoms = env.index.object_geoms
  out = object_bank.write_object(model, env.bank, jnp.int32(0), geoms,
                                 env.index.object_body, env.index.object_dof)
  aabb = np.asarray(out.geom_aabb).reshape(-1, 6)
  np.testing.assert_allclose(aabb[geoms[0]], [0, 0, 0, *ref.BOX_HALF], atol=1e-6)
  assert out.geom_aabb.shape == model.geom_aabb.shape


def test_elliptic_cones_push_like_c_and_differ_from_pyramidal(big_box_envs, pressed_c):
  """env.cone="elliptic": the jax impl pushes the object like MuJoCo C with the
  same cones, and the push is not the pyramidal one (the option is applied)."""
  bank = big_box_envs["jax"].bank
  ell = {impl: ref.load_env(impl, bank, cone="elliptic") for impl in ("c", "jax")}
  assert ell["jax"].mj_model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
  assert int(ell["jax"].mjx_model.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)
  state_c, touching = ref.pressed_state(ell["c"])
  qvel_c = ref.one_step(ell["c"], state_c)
  qvel_free = ref.free_step(ell["c"], state_c)
  state, _ = ref.pressed_state(ell["jax"])
  qvel = ref.one_step(ell["jax"], state)
  assert touching >= 6
  assert ref.object_push_error(ell["jax"], qvel, qvel_c, qvel_free) < 0.3
  _, _, qvel_pyramidal_c, _ = pressed_c
  assert ref.object_push_error(ell["c"], qvel_pyramidal_c, qvel_c, qvel_free) > 0.01


def test_cone_and_impratio_are_checked():
  for bad in ({"cone": "round"}, {"impratio": 0.5}):
    with pytest.raises(ValueError, match=next(iter(bad))):
      ref.load_env("jax", **bad)
