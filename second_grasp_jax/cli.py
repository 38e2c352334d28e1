"""`second-grasp`: one command line, a subcommand per pipeline stage.

Each stage owns a small CLI module exposing `register(subparsers)`, which adds its
subcommand(s) and sets `func(args) -> int`. Those modules import only argparse at
module level (heavy imports happen inside `func`), so `--help` stays instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# (module, what it provides); order is the order shown in --help.
STAGE_CLI_MODULES = (
    "second_grasp_jax.objects.cli",   # objects make | objects import
    "second_grasp_jax.contact.cli",   # render, contact, show-contacts
    "second_grasp_jax.ik.cli",        # ik
    "second_grasp_jax.envs.cli",      # env-check
    "second_grasp_jax.train.cli",     # pipeline, train, eval, ablate
)


def build_parser() -> argparse.ArgumentParser:
  parser = argparse.ArgumentParser(
      prog="second-grasp",
      description="SECOND-Grasp in JAX: objects -> renders -> contact maps (SGCR) "
      "-> pseudo poses (IK) -> MJX lifting envs -> Brax PPO -> evaluation.")
  parser.add_argument("--version", action="version", version="%(prog)s 0.1.0")
  sub = parser.add_subparsers(dest="command", metavar="COMMAND")
  for name in STAGE_CLI_MODULES:
    try:
      module = importlib.import_module(name)
    except ModuleNotFoundError as e:
      if e.name == name:  # stage not installed in this checkout
        continue
      raise
    module.register(sub)
  return parser


def main(argv: list[str] | None = None) -> int:
  parser = build_parser()
  args = parser.parse_args(argv)
  if not getattr(args, "func", None):
    parser.print_help()
    return 2
  try:
    return int(args.func(args) or 0)
  except KeyboardInterrupt:
    print("interrupted; finished outputs are kept and the next run resumes",
          file=sys.stderr)
    return 130
  except Exception as e:
    # Errors that name a setup problem (a bad config, missing model weights)
    # carry `user_facing`; a traceback would only hide the message.
    if getattr(e, "user_facing", False):
      print(f"error: {e}", file=sys.stderr)
      return 2
    raise


if __name__ == "__main__":
  sys.exit(main())
