"""Stage 5: MJX tabletop lifting environments, a different object per world.

    from second_grasp_jax import envs
    env = envs.load("ShadowLift", config_overrides={"data.objects_dir": ...})
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, 1024))
    train_env = envs.wrap_for_brax_training(env, episode_length=200)

See envs/README.md for the arrays that go in and come out.
"""

from __future__ import annotations

from typing import Any, Mapping

from second_grasp_jax import config as config_lib

ENV_NAMES = ("ShadowLift", "AllegroLift", "LeapLift")


def default_config(name: str = "ShadowLift") -> config_lib.ConfigDict:
  """The default (locked) config of env `name`."""
  from second_grasp_jax.envs import lift  # pylint: disable=g-import-not-at-top
  return lift.default_config(name)


def load(name: str = "ShadowLift",
         config_overrides: Mapping[str, Any] | None = None,
         config: config_lib.ConfigDict | None = None,
         bank: Any = None):
  """Builds env `name` (a `LiftEnv`).

  Args:
    name: one of ENV_NAMES.
    config_overrides: dotted-key overrides, e.g. {"data.objects_dir": "runs/x/objects"}.
    config: a full config to start from instead of `default_config(name)`.
    bank: an `ObjectBank` to use instead of the config's data dirs.

  Raises:
    ValueError: naming an unknown env or a bad config key.
  """
  from second_grasp_jax.envs import lift  # pylint: disable=g-import-not-at-top
  if name not in ENV_NAMES:
    raise ValueError(f"unknown env {name!r}; known: {ENV_NAMES}")
  cfg = config if config is not None else lift.default_config(name)
  cfg = config_lib.apply_overrides(cfg, config_overrides)
  return lift.LiftEnv(cfg, bank=bank)


def wrap_for_brax_training(env, episode_length: int = 200, action_repeat: int = 1,
                           **kwargs):
  """See `envs.wrapper.wrap_for_brax_training`."""
  from second_grasp_jax.envs import wrapper  # pylint: disable=g-import-not-at-top
  return wrapper.wrap_for_brax_training(env, episode_length, action_repeat,
                                        **kwargs)


def __getattr__(name):  # lazy: `envs.ObjectBank`, `envs.LiftEnv`, `envs.State`
  if name in ("ObjectBank",):
    from second_grasp_jax.envs import object_bank  # pylint: disable=g-import-not-at-top
    return getattr(object_bank, name)
  if name in ("LiftEnv", "State"):
    from second_grasp_jax.envs import lift  # pylint: disable=g-import-not-at-top
    return getattr(lift, name)
  raise AttributeError(name)
