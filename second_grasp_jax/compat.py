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

`avoid_cpu_lapack_deadlock()`: jaxlib 0.10's CPU LAPACK kernels split a batched
Cholesky (`lapack_spotrf_ffi`) over XLA's intra-op thread pool and wait for the
pieces. When as many Choleskies run at once as the pool has threads, every
worker waits for pieces that no thread is left to run, and the program stops
with no CPU load (gdb: each worker in `jax::ParallelBatchMap` ->
`absl::BlockingCounter::Wait`). MJX's `impl="jax"` step has three Choleskies
(`factor_m`, the implicitfast integrator, the Newton solver), so a 2-core box
stopped at 32 or 64 worlds. With XLA's concurrency-optimised scheduler off, the
hang did not come back in any run (`scripts/cpu_cholesky_deadlock.py`; counts in
docs/results/cpu-2026-12-18e-cholesky-deadlock/). `import second_grasp_jax`
applies it, so this project's entry points get it before JAX starts its CPU
backend; a user's own setting of the flag, or a flag file, is kept.
"""

from collections.abc import MutableMapping
import functools
import importlib.metadata
import os
import sys
import threading
import warnings

CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"


def _jaxlib_version() -> str:
  try:
    return importlib.metadata.version("jaxlib")
  except importlib.metadata.PackageNotFoundError:
    return ""


def avoid_cpu_lapack_deadlock(environ: MutableMapping[str, str] | None = None,
                              jaxlib_version: str | None = None) -> bool:
  """Adds `CPU_SCHEDULER_FLAG` to `XLA_FLAGS` under jaxlib 0.10 (module docstring).

  Only 0.10 was checked for both the hang and the flag (XLA aborts at start-up
  on a flag it does not know). Left alone: a setting of the flag by the user
  (either value), and an `XLA_FLAGS` that names a flag file (XLA reads it as a
  path when it does not start with "-"). XLA reads `XLA_FLAGS` once, when JAX
  starts its backend; called after that, it warns that the flag comes too late.
  Idempotent.

  Args:
    environ: the environment to change (default `os.environ`).
    jaxlib_version: the installed jaxlib's version (default: looked up).

  Returns:
    whether the flag was added.
  """
  environ = os.environ if environ is None else environ
  version = _jaxlib_version() if jaxlib_version is None else jaxlib_version
  if not version.startswith("0.10."):
    return False
  flags = environ.get("XLA_FLAGS", "").strip()
  if flags and not flags.startswith("-"):
    return False  # a flag file
  if CPU_SCHEDULER_FLAG.split("=")[0] in flags:
    return False
  environ["XLA_FLAGS"] = f"{flags} {CPU_SCHEDULER_FLAG}".strip()
  bridge = sys.modules.get("jax._src.xla_bridge")  # only if JAX is imported already
  if environ is os.environ and bridge is not None and bridge.backends_are_initialized():
    warnings.warn(
        "second_grasp_jax was imported after JAX started its backend, so XLA did "
        f"not see {CPU_SCHEDULER_FLAG}: batched Choleskies on the CPU (MJX impl='jax') "
        "can deadlock under jaxlib 0.10. Import second_grasp_jax before the first JAX "
        "computation, or set the flag in XLA_FLAGS yourself (envs/README.md).",
        RuntimeWarning, stacklevel=2)
  return True


def _device_put_replicated(x, devices):
  """Replicates pytree `x` along a new leading axis of size len(devices)."""
  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  import numpy as np  # pylint: disable=import-outside-toplevel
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
  import jax  # pylint: disable=import-outside-toplevel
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
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  if getattr(jnp.clip, "_second_grasp_legacy", False):
    return
  clip = jnp.clip

  def legacy_clip(x, min=None, max=None, *, a_min=None, a_max=None, **kw):  # pylint: disable=redefined-builtin
    return clip(x, a_min if min is None else min, a_max if max is None else max,
                **kw)

  legacy_clip._second_grasp_legacy = True  # pylint: disable=protected-access
  jnp.clip = legacy_clip
