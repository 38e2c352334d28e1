"""`second-grasp ik`: contact maps -> pseudo hand poses (stage 4 command).

Only argparse is imported here; the solver is imported inside the command so
`second-grasp --help` stays instant.
"""

from __future__ import annotations

import argparse
import pathlib


def _ik(args: argparse.Namespace) -> int:
  from second_grasp_jax import config as config_lib
  from second_grasp_jax import io
  from second_grasp_jax.ik import pipeline
  try:
    cfg = config_lib.apply_overrides(pipeline.default_config(), args.overrides)
    objects_dir = args.objects_dir
    if objects_dir is None:
      guess = pathlib.Path(args.maps).parent / "objects"
      objects_dir = guess if guess.exists() else None
    out = pipeline.run_ik(args.maps, args.hand, args.out, cfg, objects_dir)
  except ValueError as e:
    print(f"error: {e}")
    return 2
  man = io.read_json(out.parent / "manifest.json")
  print(f"pseudo poses: {out} ({man['rows']} rows, mean residual "
        f"{man['residual_mm']['mean']:.2f} mm, status {man['status_counts']})")
  return 0


def register(subparsers) -> None:
  """Adds `ik` to the `second-grasp` CLI."""
  p = subparsers.add_parser(
      "ik", help="pseudo hand poses from contact maps (batched JAX DLS IK)",
      description="Assigns each finger a target region of every contact map "
      "(PCA, thumb opposite the other fingers), places the open hand over it and "
      "runs damped least-squares IK on MJX kinematics. Writes pseudo_poses.npz "
      "(h, theta, wrist_pos, wrist_rot, residual, fingertip_targets, ...) and "
      "manifest.json, rows aligned with contact_maps.npz. Resumes interrupted "
      "runs; a finished output with the same inputs and config is kept.")
  p.add_argument("--maps", required=True,
                 help="folder with contact_maps.npz (and manifest.json)")
  p.add_argument("--hand", default="shadow", help="shadow | allegro | leap")
  p.add_argument("--out", default=None,
                 help="output folder (default: <maps>/../ik/<hand>)")
  p.add_argument("--objects-dir", default=None,
                 help="objects folder the maps refer to (read only with --set "
                 "object_sdf=true, proxy_surface=true or clearance_weight>0; default: "
                 "<maps>/../objects when it exists)")
  p.add_argument("--set", dest="overrides", action="append", default=[],
                 metavar="KEY=VALUE",
                 help="config override (repeatable), e.g. --set iterations=50 "
                 "--set batch_size=4096")
  p.set_defaults(func=_ik)
