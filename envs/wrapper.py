"""Brax training wrappers for `LiftEnv` (whose state holds `data`, not
`pipeline_state`, so Brax's own AutoResetWrapper does not fit).

`wrap_for_brax_training(env, episode_length, action_repeat)` = vmap (objects
spread evenly over the worlds: every bank row is used once B >= K), Brax's
EpisodeWrapper (step count, truncation, summed episode metrics), then our
AutoResetWrapper: a finished world goes back to its first state (data, obs and
the env's own info: counters, success flags), as MuJoCo Playground does. A
world therefore keeps its object across episodes; every `reset` call (e.g. a new
training run or an evaluation) draws new objects.
"""

from __future__ import annotations

from typing import Any, Callable, Optional

from brax.envs.wrappers import training as brax_training
import jax
import jax.numpy as jnp

from second_grasp_jax import compat

# The per-world info keys owned by the env (restored on auto-reset); the Brax
# EpisodeWrapper keys ("steps", "truncation", ...) are managed by that wrapper.
_WRAPPER_KEYS = ("steps", "truncation", "episode_done", "episode_metrics",
                 "first_state", "first_obs", "first_info")


def reset_where(done: jax.Array, first: jax.Array, now: jax.Array) -> jax.Array:
  """`first` in the worlds where `done`, else `now`.

  Args:
    done: (B,) or () episode-end flags.
    first, now: (B, ...) a leaf of the first and of the current state. Leaves
      without a leading world axis of size B (MJX's warp Data carries shared and
      zero-size buffers, e.g. shape (0,)) are returned as `now`: there is
      nothing per world to reset.
  """
  if done.shape:
    if now.ndim == 0 or now.shape[0] != done.shape[0]:
      return now
    done = jnp.reshape(done, [now.shape[0]] + [1] * (now.ndim - 1))
  return jnp.where(done > 0, first, now)


class Wrapper:
  """Delegates everything to the wrapped env."""

  def __init__(self, env: Any):
    self.env = env

  def reset(self, rng: jax.Array):
    return self.env.reset(rng)

  def step(self, state, action: jax.Array):
    return self.env.step(state, action)

  @property
  def observation_size(self):
    return self.env.observation_size

  @property
  def action_size(self) -> int:
    return self.env.action_size

  @property
  def unwrapped(self):
    return self.env.unwrapped

  @property
  def backend(self) -> str:
    return "mjx"

  def __getattr__(self, name):
    if name == "__setstate__":
      raise AttributeError(name)
    return getattr(self.env, name)


def spread_rows(key: jax.Array, num_worlds: int, size: int,
                weights=None) -> jax.Array:
  """(num_worlds,) int32 bank rows for the worlds of one reset.

  Unweighted: world b gets perm[b % size] for a random permutation perm, so
  B >= K worlds hold every row and B < K worlds hold B distinct rows.
  Weighted ((size,) weights > 0): systematic sampling over the permuted rows,
  so row k gets floor or ceil of B w_k / sum(w) worlds (at least one where that
  is >= 1), and the rows of equal weight still share the worlds evenly.
  """
  perm = jax.random.permutation(jax.random.fold_in(key, 7), size)
  if weights is None:
    return perm[jnp.arange(num_worlds) % size]
  w = jnp.asarray(weights, jnp.float32)[perm]
  edges = jnp.cumsum(w) / jnp.sum(w)
  offset = jax.random.uniform(jax.random.fold_in(key, 8), ())
  u = (jnp.arange(num_worlds) + offset) / num_worlds
  slot = jnp.minimum(jnp.searchsorted(edges, u, side="right"), size - 1)
  return perm[slot]


class ObjectVmapWrapper(Wrapper):
  """Vectorises the env and spreads the bank's objects over the worlds.

  reset(rng (B, 2)): the worlds' rows are `spread_rows(rng[0], B, K, w)`, w the
  env's `row_weights` (`randomize.part_weights`; None: every row alike).
  """

  def reset(self, rng: jax.Array):
    env = self.env.unwrapped
    rows = spread_rows(rng[0], rng.shape[0], env.bank.size,
                       getattr(env, "row_weights", None))
    return jax.vmap(self.env.reset_with_object)(rng, rows)

  def step(self, state, action: jax.Array):
    return jax.vmap(self.env.step)(state, action)


class AutoResetWrapper(Wrapper):
  """Resets finished worlds to their first state (data, obs and env info)."""

  def reset(self, rng: jax.Array):
    state = self.env.reset(rng)
    state.info["first_state"] = state.data
    state.info["first_obs"] = state.obs
    state.info["first_info"] = {k: v for k, v in state.info.items()
                                if k not in _WRAPPER_KEYS}
    return state

  def step(self, state, action: jax.Array):
    if "steps" in state.info:
      steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]),
                        state.info["steps"])
      state.info.update(steps=steps)
    state = state.replace(done=jnp.zeros_like(state.done))
    state = self.env.step(state, action)

    def where_done(first, now):
      return reset_where(state.done, first, now)

    data = jax.tree_util.tree_map(where_done, state.info["first_state"], state.data)
    obs = jax.tree_util.tree_map(where_done, state.info["first_obs"], state.obs)
    first_info = state.info["first_info"]
    info = dict(state.info)
    for k, first in first_info.items():
      if k == "rng":
        continue  # keep the random stream moving
      info[k] = jax.tree_util.tree_map(where_done, first, state.info[k])
    return state.replace(data=data, obs=obs, info=info)


def wrap_for_brax_training(
    env: Any,
    episode_length: int = 200,
    action_repeat: int = 1,
    randomization_fn: Optional[Callable[..., Any]] = None,
    **unused: Any,
) -> Wrapper:
  """Vmap + EpisodeWrapper + AutoResetWrapper, for `brax...ppo.train(wrap_env_fn=)`.

  Args:
    env: a `LiftEnv` (one world).
    episode_length: control steps per episode (the paper: 200).
    action_repeat: control steps per policy step.
    randomization_fn: not supported (objects already differ per world);
      passing one raises ValueError.

  Returns:
    The wrapped env: `reset(keys (B, 2))`, `step(state, actions (B, A))`.
  """
  del unused
  if randomization_fn is not None:
    raise ValueError("randomization_fn is not supported by LiftEnv: each world "
                     "already holds its own object (see envs/README.md)")
  compat.install()  # brax 0.14.2 needs jax.device_put_replicated
  env = ObjectVmapWrapper(env)
  env = brax_training.EpisodeWrapper(env, episode_length, action_repeat)
  return AutoResetWrapper(env)
