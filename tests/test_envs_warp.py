"""impl="warp" (MuJoCo Warp through MJX) agrees with impl="jax" and with
MuJoCo C (impl="c") on the lift env.

MuJoCo Warp also runs on the CPU, slowly; `make test` installs it (the `warp`
extra), and these tests are skipped where `warp-lang` is missing.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("warp")

from second_grasp_jax import envs  # pylint: disable=g-import-not-at-top
from second_grasp_jax.envs import lift  # pylint: disable=g-import-not-at-top
import physics_reference as ref  # pylint: disable=g-import-not-at-top

ROWS = np.array([0, 1, 2], np.int32)


def _rollout(impl: str, steps: int = 30):
  env = envs.load("ShadowLift", config_overrides={
      "impl": impl, "data.synthetic_objects": 3, "warp.max_worlds": len(ROWS)})
  keys = jax.random.split(jax.random.PRNGKey(0), len(ROWS))
  state = jax.jit(jax.vmap(env.reset_with_object))(keys, jnp.asarray(ROWS))
  step = jax.jit(jax.vmap(env.step))
  action = jnp.zeros((len(ROWS), env.action_size))
  for _ in range(steps):
    state = step(state, action)
  return env, state


def test_warp_matches_jax_per_world_objects():
  env, s_jax = _rollout("jax")
  _, s_warp = _rollout("warp")
  z = env.index.object_qpos + 2
  z_jax = np.asarray(s_jax.data.qpos[:, z])
  z_warp = np.asarray(s_warp.data.qpos[:, z])
  # Each world settles its own object on the table (different heights), and the
  # two implementations agree on where.
  assert np.ptp(z_jax) > 1e-3
  np.testing.assert_allclose(z_warp, z_jax, atol=5e-3)
  assert np.isfinite(np.asarray(s_warp.obs["state"])).all()
  assert float(jnp.sum(s_warp.metrics["nan_resets"])) == 0.0
  np.testing.assert_allclose(np.asarray(s_warp.metrics["reward/approach"]),
                             np.asarray(s_jax.metrics["reward/approach"]), atol=0.05)


def test_warp_pushes_the_object_like_c():
  """Hand-object contacts far from an object box's centre: MJX's warp impl
  matches MuJoCo C. Until geom_aabb was written in Warp's (ngeom, 2, 3) layout
  the template's 2 cm bounds culled them (error 1.0: no push at all)."""
  bank = ref.big_box_bank(ref.load_env("jax"))
  env_c, env_w = ref.load_env("c", bank), ref.load_env("warp", bank)
  state_c, _ = ref.pressed_state(env_c)
  state_w, _ = ref.pressed_state(env_w)
  qvel_c = ref.one_step(env_c, state_c)
  qvel_w = ref.one_step(env_w, state_w)
  # 0.16 when written (37 contacts, 1 cm deep; at 4 mm deep 1e-6), the jax
  # impl 0.14: contact placement differs a little between the engines.
  assert ref.object_push_error(env_w, qvel_w, qvel_c, ref.free_step(env_c, state_c)) < 0.3


def _graph_mode_env(name: str):
  return envs.load("ShadowLift", config_overrides={
      "impl": "warp", "data.synthetic_objects": 2, "warp.max_worlds": 2,
      "warp.graph_mode": name})


@pytest.mark.parametrize("name,mode", [("", "JAX"), ("none", "NONE")])
def test_graph_mode_reaches_the_model(name, mode):
  """`warp.graph_mode` picks Warp's CUDA-graph capture; "" is MJX's own
  choice, "jax", on the CPU (this machine)."""
  import warp  # pylint: disable=g-import-not-at-top
  env = _graph_mode_env(name)
  assert env.mjx_model.opt._impl.graph_mode == warp.JaxCallableGraphMode[mode]


@pytest.mark.parametrize("name,backend,mode", [
    ("", "gpu", "WARP_STAGED"), ("", "cpu", None), ("warp", "gpu", "WARP"),
    ("jax", "cpu", "JAX")])
def test_graph_mode_names(name, backend, mode):
  """"" is warp_staged on a GPU: MJX's "warp" ran out of memory in a long run
  (envs.lift's config comment); other names map to the mode of that name."""
  import warp  # pylint: disable=g-import-not-at-top
  expected = None if mode is None else warp.JaxCallableGraphMode[mode]
  assert lift.warp_graph_mode(name, backend) == expected


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the CPU's refusal")
def test_gpu_graph_modes_are_refused_on_the_cpu():
  # Warp's CPU FFI calls refuse them only at the first step, inside XLA.
  with pytest.raises(ValueError, match="warp.graph_mode='warp_staged'.*GPU"):
    _graph_mode_env("warp_staged")
