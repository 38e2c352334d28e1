"""Stand-alone reproducer: jaxlib 0.10's CPU batched Cholesky deadlocks.

A jitted `fori_loop` whose body holds K independent batched float32 Cholesky
factorisations (`lapack_spotrf_ffi` custom calls). On the 2-core CPU box with
jaxlib 0.10.2 the first call never returns and the process uses no CPU: each
of XLA's intra-op workers runs one Cholesky, hands pieces of its batch to the
same pool and waits for them (`jax::ParallelBatchMap` ->
`absl::BlockingCounter::Wait`), so no thread is left to run the pieces. MJX's
`impl="jax"` step has the same pattern (envs/README.md, "Known issue").

Needs only jax and numpy, so it can go into an upstream report as it is.
`--apply-fix` first calls `second_grasp_jax.compat.avoid_cpu_lapack_deadlock()`
(what `import second_grasp_jax` does), which turns XLA's concurrency-optimised
CPU scheduler off.

Usage:
  python scripts/cpu_cholesky_deadlock.py [--apply-fix] [--cpus N] [--k 12]
      [--batch 32] [--n 34] [--calls 20]
Run it under `timeout`: without the fix it may never return.
"""

import argparse
import os
import time


def main() -> None:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--apply-fix", action="store_true",
                 help="apply second_grasp_jax's XLA flag before JAX starts")
  p.add_argument("--cpus", type=int, default=0,
                 help="run on this many of the allowed CPUs (0: all; Linux). XLA sizes "
                      "its pool by them; the hang needs a pool of at least 2 threads and "
                      "no larger than the number of Choleskies that run at once")
  p.add_argument("--k", type=int, default=12, help="independent Choleskies per loop body")
  p.add_argument("--batch", type=int, default=32, help="matrices per Cholesky")
  p.add_argument("--n", type=int, default=34, help="matrix size")
  p.add_argument("--calls", type=int, default=20, help="calls of the jitted function")
  args = p.parse_args()
  if args.cpus > 0 and hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:args.cpus])
  if args.apply_fix:
    from second_grasp_jax import compat  # pylint: disable=import-outside-toplevel
    compat.avoid_cpu_lapack_deadlock()

  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  import numpy as np  # pylint: disable=import-outside-toplevel

  print(f"jax {jax.__version__}, {jax.devices()}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, "
        f"k={args.k} batch={args.batch} n={args.n}", flush=True)

  def reduce_cholesky(m, s):
    m = 0.5 * (m + jnp.swapaxes(m, -1, -2)) * (1.0 + 0.01 * jnp.sin(s))
    return jnp.sum(jnp.linalg.cholesky(m), axis=(-1, -2))

  @jax.jit
  def f(s, *mats):
    # Inside a loop XLA runs the body's thunks on its pool; outside one they ran
    # on the calling thread and did not hang.
    def body(i, acc):
      return acc + sum(reduce_cholesky(m, s + i) for m in mats)
    return jax.lax.fori_loop(0, 10, body, jnp.zeros(args.batch, jnp.float32))

  rng = np.random.default_rng(0)
  mats = []
  for _ in range(args.k):
    a = rng.standard_normal((args.batch, args.n, args.n)).astype(np.float32)
    mats.append(jnp.asarray(a @ a.transpose(0, 2, 1) + args.n * np.eye(args.n, dtype=np.float32)))
  t0 = time.time()
  for call in range(args.calls):
    jax.block_until_ready(f(jnp.float32(call), *mats))
  print(f"done: {args.calls} calls in {time.time() - t0:.1f} s", flush=True)


if __name__ == "__main__":
  main()
