"""Compatibility shims, kept in one place.

brax 0.14.2 calls `jax.device_put_replicated`, which jax 0.10 removed. `install()`
defines it (stack the leaves along a new leading device axis, then shard that axis
over the given devices) when it is absent. Call it before `brax.training` runs;
`second_grasp_jax.train.ppo` and the env wrappers do.

`install_serial_episode_logging()`: with several devices, brax 0.14.2's PPO step
calls its episode-metrics logger through `jax.debug.callback` once per device,
and jax runs those calls concurrently. Both see the step count past the logging
threshold, so every log came twice at the same step, the second with a
steps-per-second over a near-zero interval (2 forced CPU devices: 150,510
against 4). A lock makes the calls one at a time, so each log counts every
device's steps once. `train.ppo` installs it.
"""

import functools
import threading

import jax
import jax.numpy as jnp
import numpy as np


def _device_put_replicated(x, devices):
  """Replicates pytree `x` along a new leading axis of size len(devices)."""
  devices = list(devices)
  n = len(devices)

  # The same sharding as the outputs of brax's pmapped step (axis "i"), also for
  # one device: any other sharding makes the second epoch recompile the step.
  sharding = jax.sharding.NamedSharding(jax.sharding.Mesh(np.array(devices), ("i",)),
                                        jax.sharding.PartitionSpec("i"))

  def stack(leaf):
    leaf = jnp.asarray(leaf)
    return jax.device_put(jnp.broadcast_to(leaf[None], (n,) + leaf.shape), sharding)

  return jax.tree_util.tree_map(stack, x)


def install() -> None:
  """Defines missing JAX APIs that pinned dependencies still call. Idempotent."""
  if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = _device_put_replicated


def install_serial_episode_logging() -> None:
  """Serialises brax's `EpisodeMetricsLogger.update_episode_metrics` (see the
  module docstring). Idempotent."""
  from brax.training import logger  # pylint: disable=import-outside-toplevel
  cls = logger.EpisodeMetricsLogger
  if getattr(cls.update_episode_metrics, "_second_grasp_serial", False):
    return
  update = cls.update_episode_metrics
  lock = threading.Lock()

  @functools.wraps(update)
  def serial_update(self, *args, **kwargs):
    with lock:
      return update(self, *args, **kwargs)

  serial_update._second_grasp_serial = True  # pylint: disable=protected-access
  cls.update_episode_metrics = serial_update


def install_legacy_clip() -> None:
  """Lets `jnp.clip` take the `a_min`/`a_max` keywords that jax 0.10 removed.

  MuJoCo Playground 0.2.0 (the peer in `make bench-env`) still passes them. Only
  the benchmark installs this; our own code uses `min`/`max`. Idempotent.
  """
  if getattr(jnp.clip, "_second_grasp_legacy", False):
    return
  clip = jnp.clip

  def legacy_clip(x, min=None, max=None, *, a_min=None, a_max=None, **kw):  # pylint: disable=redefined-builtin
    return clip(x, a_min if min is None else min, a_max if max is None else max,
                **kw)

  legacy_clip._second_grasp_legacy = True  # pylint: disable=protected-access
  jnp.clip = legacy_clip
