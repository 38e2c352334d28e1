"""`second-grasp pipeline | train | eval | ablate` (stage 6 commands).

Only argparse is imported here; the work is imported inside the commands so
`second-grasp --help` stays instant.
"""

from __future__ import annotations

import argparse

STAGES = ("objects", "render", "contact", "ik", "train", "eval")


def _common(p: argparse.ArgumentParser) -> None:
  p.add_argument("--config", default="cpu-smoke",
                 help="preset (cpu-smoke | gpu) or a saved config.json "
                 "(default: cpu-smoke)")
  p.add_argument("--run-dir", default=None,
                 help="run folder (default: runs/<config>)")
  p.add_argument("--set", dest="overrides", action="append", default=[],
                 metavar="KEY=VALUE",
                 help="config override by dotted key (repeatable), e.g. "
                 "--set ppo.num_envs=4096")


def _resume_flag(p: argparse.ArgumentParser) -> None:
  p.add_argument("--resume", action=argparse.BooleanOptionalAction, default=True,
                 help="continue an interrupted run from its newest checkpoint "
                 "(default); --no-resume starts training afresh (the old "
                 "checkpoints are moved to train/previous/)")


def _run_dir(args) -> str:
  import os
  name = os.path.splitext(os.path.basename(args.config))[0]
  return args.run_dir or os.path.join("runs", name)


def _compile_cache() -> None:
  """Persistent XLA cache (before JAX is imported): a resumed or repeated run
  skips the minutes of MJX + PPO compilation. JAX_COMPILATION_CACHE_DIR wins."""
  import os
  os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                        os.path.abspath(".jax_cache"))


def _load_cfg(args):
  from second_grasp_jax.train import config
  try:
    return config.load(args.config, args.overrides)
  except ValueError as e:  # a bad --config / --set: the message names it
    raise SystemExit(f"error: {e}") from None


def _pipeline(args: argparse.Namespace) -> int:
  _compile_cache()
  from second_grasp_jax.train import pipeline
  cfg = _load_cfg(args)
  status = pipeline.run(cfg, _run_dir(args), until=args.until, resume=args.resume)
  print("pipeline: " + ", ".join(f"{k} {v}" for k, v in status.items()))
  return 0


def _train(args: argparse.Namespace) -> int:
  args.until = "train"
  return _pipeline(args)


def _eval(args: argparse.Namespace) -> int:
  _compile_cache()
  from second_grasp_jax.train import evaluate_cli
  return evaluate_cli.run(args.config, _run_dir(args), args.overrides,
                          objects_dir=args.objects, policy=args.policy)


def _ablate(args: argparse.Namespace) -> int:
  _compile_cache()
  from second_grasp_jax.train import ablate
  cfg = _load_cfg(args)
  table = ablate.run(cfg, _run_dir(args), variants=args.variants,
                     resume=args.resume)
  print(table)
  return 0


def register(subparsers) -> None:
  """Adds `pipeline`, `train`, `eval` and `ablate` to the `second-grasp` CLI."""
  p = subparsers.add_parser(
      "pipeline", help="every stage: objects, renders, contact, IK, PPO, eval",
      description="Runs objects -> renders -> contact maps -> pseudo poses -> "
      "PPO training -> evaluation into the run folder. Each stage is cached by a "
      "fingerprint of its inputs and config (stamp.json) and skipped when "
      "unchanged; training resumes from its newest checkpoint.")
  _common(p)
  _resume_flag(p)
  p.add_argument("--until", choices=STAGES, default=None,
                 help="stop after this stage")
  p.set_defaults(func=_pipeline)

  p = subparsers.add_parser(
      "train", help="the pipeline up to and including PPO training",
      description="Same as `pipeline --until train`: writes train/ (config.json, "
      "checkpoints/, tb/, metrics.jsonl, curves.png, policy/).")
  _common(p)
  _resume_flag(p)
  p.set_defaults(func=_train)

  p = subparsers.add_parser(
      "eval", help="evaluate the exported policy (GSR, mSAD, ISR, SD)",
      description="Deterministic rollouts of <run-dir>/train/policy over the "
      "train, test_seen and test_unseen splits; writes <run-dir>/eval/eval.json, "
      "eval.md and videos/. With --objects DIR, the meshes of DIR are imported, "
      "rendered, given contact maps and pseudo poses, and evaluated instead "
      "(into <run-dir>/user/<name>-<hash8>/; with --policy, into eval_policy-<hash8>/ "
      "beside eval/).")
  _common(p)
  p.add_argument("--objects", default=None, metavar="DIR",
                 help="a folder of user meshes (OBJ/STL/PLY/GLB/GLTF) to evaluate")
  p.add_argument("--policy", default=None, metavar="DIR",
                 help="an exported policy folder (policy.json + policy.npz) to "
                 "evaluate instead of the run's own, with the config it was "
                 "trained with; writes <run-dir>/eval_policy-<sha8>/")
  p.set_defaults(func=_eval)

  p = subparsers.add_parser(
      "ablate", help="the paper's ablation table (task only, +pose, +contact, +SGCR)",
      description="Trains and evaluates each ablation variant (config "
      "ablate.variants, budget ablate.num_timesteps) in <run-dir>/ablate/<name>/, "
      "sharing unchanged stages with the main run, and writes the table to "
      "<run-dir>/eval/ablation.md and docs/benchmarks/train_ablation.md.")
  _common(p)
  _resume_flag(p)
  p.add_argument("--variants", nargs="*", default=None, metavar="NAME",
                 help="run only these variants")
  p.set_defaults(func=_ablate)
