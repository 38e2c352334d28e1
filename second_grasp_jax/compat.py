"""Compatibility shims, kept in one place.

brax 0.14.2 calls `jax.device_put_replicated`, which jax 0.10 removed. `install()`
defines it (stack the leaves along a new leading device axis, then shard that axis
over the given devices) when it is absent. Call it before `brax.training` runs;
`second_grasp_jax.train.ppo` and the env wrappers do.
"""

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
