"""`second-grasp objects make | import`: build an object dataset directory."""

from __future__ import annotations

import argparse


def _make(args: argparse.Namespace) -> int:
  from second_grasp_jax.objects import dataset
  categories = args.categories.split(",") if args.categories else None
  path = dataset.make_dataset(args.out, args.n_per_category, args.seed, categories,
                              config_overrides=args.set, workers=args.workers)
  m = dataset.load_manifest(path)
  print(f"{len(m.objects)} objects ({m.info['counts']}), {len(m.skipped)} skipped -> {path}")
  return 0 if m.objects else 1


def _import(args: argparse.Namespace) -> int:
  from second_grasp_jax.objects import dataset
  path = dataset.import_meshes(args.meshes, args.out, scale=args.scale, seed=args.seed,
                               split=args.split, config_overrides=args.set,
                               workers=args.workers)
  m = dataset.load_manifest(path)
  print(f"{len(m.objects)} meshes imported, {len(m.skipped)} skipped -> {path}")
  return 0 if m.objects else 1


def register(subparsers) -> None:
  p = subparsers.add_parser(
      "objects", help="make procedural part-labelled objects or import user meshes",
      description="Object library: procedural objects with semantic parts, or a "
      "folder of user meshes, written as mesh.ply + face_part.npy + collision.npz per "
      "object and a manifest.json.")
  sub = p.add_subparsers(dest="objects_command", metavar="ACTION", required=True)

  mk = sub.add_parser("make", help="procedural objects (deterministic for a seed)")
  mk.add_argument("--out", required=True, help="output dataset directory")
  mk.add_argument("--n-per-category", type=int, default=4, help="instances per category")
  mk.add_argument("--seed", type=int, default=0, help="dataset seed")
  mk.add_argument("--categories", default="",
                  help="comma-separated subset of categories (default: all)")
  mk.add_argument("--workers", type=int, default=1,
                  help="processes building objects in parallel (same bytes for any count)")
  mk.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                  help="config override, e.g. --set collision.method=parts (repeatable)")
  mk.set_defaults(func=_make)

  im = sub.add_parser("import", help="a folder of OBJ/STL/PLY/GLB/GLTF meshes or the "
                      "DexGraspNet layout meshdata/<code>/coacd/decomposed.obj")
  im.add_argument("--meshes", required=True, help="source folder")
  im.add_argument("--out", required=True, help="output dataset directory")
  im.add_argument("--scale", type=float, default=None,
                  help="target scale in metres (half the bounding-box diagonal by default, "
                  "see imports.scale_extent); default: a seeded choice per object from "
                  "{0.06, 0.08, 0.10, 0.12, 0.15}")
  im.add_argument("--seed", type=int, default=0, help="seed for the per-object scale")
  im.add_argument("--split", default="train", choices=("train", "test_seen", "test_unseen"),
                  help="split recorded for every imported object")
  im.add_argument("--workers", type=int, default=1,
                  help="processes importing meshes in parallel (same bytes for any count)")
  im.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                  help="config override, e.g. --set imports.max_faces=50000 (repeatable)")
  im.set_defaults(func=_import)
