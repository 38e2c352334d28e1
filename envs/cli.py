"""`second-grasp env-check`: build the lift env from a run's data, step it, report.

Only argparse is imported at module level; jax/mujoco load inside the command.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
  p = subparsers.add_parser(
      "env-check",
      help="build the MJX lift env from a run's data dirs and run a few random steps",
      description="Builds the lift env (objects, contact maps and pseudo poses "
      "of RUN_DIR, or synthetic objects without --run-dir), runs random actions "
      "and prints observation shapes, every reward term and control steps/s.")
  p.add_argument("--env", default="ShadowLift",
                 help="ShadowLift | AllegroLift | LeapLift (default ShadowLift)")
  p.add_argument("--run-dir", default=None,
                 help="run directory with objects/, contact/, ik/<hand>/")
  p.add_argument("--worlds", type=int, default=8, help="parallel worlds (default 8)")
  p.add_argument("--steps", type=int, default=10, help="control steps (default 10)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="env config override, repeatable (e.g. --set impl=warp)")
  p.add_argument("--budget", action="store_true",
                 help="also replay a scripted grasp of every bank row in MuJoCo C "
                 "and compare its contact / constraint-row counts with "
                 "warp.contacts_per_world / warp.njmax")
  p.set_defaults(func=_env_check)


def _env_check(args) -> int:
  import pathlib  # pylint: disable=g-import-not-at-top
  import time  # pylint: disable=g-import-not-at-top

  import jax  # pylint: disable=g-import-not-at-top
  import numpy as np  # pylint: disable=g-import-not-at-top

  from second_grasp_jax import config as config_lib  # pylint: disable=g-import-not-at-top
  from second_grasp_jax import envs  # pylint: disable=g-import-not-at-top

  cfg = envs.default_config(args.env)
  if args.run_dir:
    run = pathlib.Path(args.run_dir)
    cfg = config_lib.apply_overrides(cfg, {
        "data.objects_dir": str(run / "objects"),
        "data.contact_dir": str(run / "contact"),
        "data.pseudo_pose_dir": str(run / "ik" / cfg.hand)})
  try:
    cfg = config_lib.apply_overrides(cfg, args.set)
    t0 = time.perf_counter()
    env = envs.load(args.env, config=cfg)
  except ValueError as e:
    print(f"env-check: {e}")
    return 2
  print(f"{args.env}: hand={cfg.hand} impl={cfg.impl} bank rows={env.bank.size} "
        f"skipped={len(env.skipped)} (built in {time.perf_counter() - t0:.1f} s)")
  for s in env.skipped:
    print(f"  skipped {s}")
  if args.budget:
    from second_grasp_jax.envs import budget  # pylint: disable=g-import-not-at-top
    counts = budget.squeeze_counts(env, range(env.bank.size))
    w = cfg.warp
    print(f"scripted grasp, {env.bank.size} rows: max contacts {counts['max_ncon']} "
          f"(warp.contacts_per_world {w.contacts_per_world}), max constraint rows "
          f"{counts['max_nefc']} (warp.njmax {w.njmax})")
    if counts["max_ncon"] > w.contacts_per_world or counts["max_nefc"] > w.njmax:
      print("  over budget: raise warp.contacts_per_world / warp.njmax, or rows "
            "are dropped under impl=warp")
  wrapped = envs.wrap_for_brax_training(env, episode_length=cfg.episode_length)
  reset, step = jax.jit(wrapped.reset), jax.jit(wrapped.step)
  t0 = time.perf_counter()
  state = reset(jax.random.split(jax.random.PRNGKey(args.seed), args.worlds))
  rng = np.random.default_rng(args.seed)
  action = lambda: rng.uniform(-1, 1, (args.worlds, env.action_size)).astype(np.float32)
  state = step(state, action())
  jax.block_until_ready(state)
  print(f"compiled reset + step in {time.perf_counter() - t0:.1f} s")
  print(f"action size {env.action_size}; observations: " + ", ".join(
      f"{k} {tuple(v.shape)}" for k, v in state.obs.items()))
  sums = {k: 0.0 for k in state.metrics}
  t0 = time.perf_counter()
  for _ in range(args.steps):
    state = step(state, action())
    for k, v in state.metrics.items():
      sums[k] += float(np.mean(v))
  jax.block_until_ready(state)
  dt = time.perf_counter() - t0
  print(f"{args.steps} steps x {args.worlds} worlds: "
        f"{args.steps * args.worlds / dt:,.0f} control steps/s (this machine, "
        f"{jax.devices()[0].platform})")
  print("mean per step over worlds:")
  for k in sorted(sums):
    print(f"  {k:24s} {sums[k] / max(args.steps, 1): .5f}")
  finite = all(bool(np.all(np.isfinite(np.asarray(x))))
               for x in jax.tree_util.tree_leaves(state.obs))
  distinct = len(np.unique(np.asarray(state.info["object_id"])))
  print(f"distinct objects in the batch: {distinct}; observations finite: {finite}")
  return 0 if finite else 1
