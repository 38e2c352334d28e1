"""How well the geometric proposer's part names match the ground-truth parts.

For every object of an objects folder (procedural objects carry per-face
labels, `face_part.npy`), runs `proposer_geometric.segment_mesh` and, for each
ground-truth part name the proposer also uses, reports per category (over
the parts it proposes: those whose top reaches `geometric.min_top_height`):

- found: the share of objects on which a proposed part has that exact name;
- precision: over those, the mean share of the named part's surface area that
  lies on the ground-truth part of the same name (1: asking for "handle"
  sends the hand to the handle; 0: to another part);
- recall: over those, the mean share of the ground-truth part's area inside
  the named part (1: all of the handle can be asked for; a blade cut in three
  pieces scores a third; both from `contact.quality.segment_name_match`);

and how many parts are smaller than `geometric.min_part_fraction`, or not
proposed for lying on the table (their top under `geometric.min_top_height`).
With --features it also prints the ranges of the slice features the naming
rules threshold (`roundness` of each object's main part per category; per
category, ground-truth part mostly under it and proposed name, `flatness`).

Segmentation only: the names of the contact maps' rows are these names, and
their points are these segments' visible faces.

Usage: python scripts/part_names.py OBJECTS_DIR [--categories knife,mug] [--features]
"""

from __future__ import annotations

import argparse
import collections
import pathlib
import sys

import numpy as np


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("objects_dir")
  ap.add_argument("--categories", default="", help="comma-separated (default: all)")
  ap.add_argument("--features", action="store_true",
                  help="also print the ranges of the slices' roundness and flatness")
  args = ap.parse_args(argv)
  from second_grasp_jax import objects
  from second_grasp_jax.contact import proposals, proposer_geometric, quality
  cfg = proposals.default_config().geometric
  root = pathlib.Path(args.objects_dir)
  wanted = set(filter(None, args.categories.split(",")))
  found = collections.defaultdict(list)     # (category, part) -> [0/1]
  precision = collections.defaultdict(list)  # (category, part) -> [p]
  recall = collections.defaultdict(list)     # (category, part) -> [r]
  low = collections.defaultdict(list)  # (category, proposer's name) -> [top m]
  main_roundness = collections.defaultdict(list)  # category -> [roundness]
  flatness = collections.defaultdict(list)  # (category, gt part, name) -> [f]
  n_parts = n_small = n_low = 0
  records = [r for r in objects.load_manifest(root).objects
             if not wanted or r.category in wanted]
  for i, rec in enumerate(records):
    try:
      mesh, face_part = rec.load_mesh(), rec.face_part()
    except Exception as e:  # one bad object never stops the table
      print(f"{rec.id}: skipped ({type(e).__name__}: {e})", file=sys.stderr)
      continue
    segment, parts = proposer_geometric.segment_mesh(mesh, cfg)
    proposed = proposer_geometric.graspable(parts, cfg.min_top_height)
    n_parts += len(parts)
    n_low += len(parts) - sum(proposed)
    for p, ok in zip(parts, proposed):
      if not ok:
        low[(rec.category, p["name"])].append(p["top_height"])
    n_small += sum(p["area_fraction"] < cfg.min_part_fraction for p in parts)
    names = [p["name"] if ok else None for p, ok in zip(parts, proposed)]
    areas = np.asarray(mesh.area_faces)
    if args.features:
      _slice_features(rec, segment, parts, areas, face_part, main_roundness, flatness)
    got = quality.segment_name_match(segment, names, areas, face_part, rec.part_names)
    for name in rec.part_names:
      found[(rec.category, name)].append(name in got)
      if name in got:
        precision[(rec.category, name)].append(got[name]["precision"])
        recall[(rec.category, name)].append(got[name]["recall"])
    print(f"\r{i + 1}/{len(records)} objects", end="", file=sys.stderr, flush=True)
  print(file=sys.stderr)
  print("| category | part | objects | found % | precision | recall |")
  print("|---|---|---|---|---|---|")
  mean = lambda v: np.mean(v) if v else float("nan")
  for key in sorted(found):
    print(f"| {key[0]} | {key[1]} | {len(found[key])} | {100 * np.mean(found[key]):.0f} | "
          f"{mean(precision[key]):.2f} | {mean(recall[key]):.2f} |")
  flat = lambda d: [x for v in d.values() for x in v]
  allf = flat(found)
  print(f"\nall: found {100 * np.mean(allf):.1f} % of {len(allf)} (object, part) pairs, "
        f"mean precision {mean(flat(precision)):.3f}, mean recall {mean(flat(recall)):.3f}")
  print(f"parts: {n_parts}, {n_small} under geometric.min_part_fraction "
        f"({cfg.min_part_fraction:g} of the surface), {n_low} not proposed for their "
        f"top under geometric.min_top_height ({100 * cfg.min_top_height:g} cm)")
  for (category, name), tops in sorted(low.items()):
    print(f"  not proposed: {category} {name!r} x{len(tops)}, top "
          f"{100 * min(tops):.1f}-{100 * max(tops):.1f} cm")
  if args.features:
    print("\nroundness of the main part (largest slice), per category:")
    for category, v in sorted(main_roundness.items()):
      print(f"  {category}: {min(v):.2f}-{max(v):.2f} ({len(v)} objects)")
    print("flatness of slices, per (category, ground-truth part mostly under it, name):")
    for (category, gt, name), v in sorted(flatness.items()):
      print(f"  {category} {gt} -> {name!r}: {min(v):.2f}-{max(v):.2f} (x{len(v)})")
  return 0


def _slice_features(rec, segment, parts, areas, face_part, main_roundness, flatness):
  """Adds one object's main-part roundness and its slices' flatness (keyed by
  the ground-truth part holding most of each slice's area) to the tallies."""
  slices = [(k, p) for k, p in enumerate(parts) if p["kind"] == "slice"]
  if not slices:
    return
  main = max(slices, key=lambda kp: kp[1]["area_fraction"])[1]
  main_roundness[rec.category].append(main["roundness"])
  for k, p in slices:
    sel = segment == k
    per_part = np.bincount(face_part[sel], weights=areas[sel],
                           minlength=len(rec.part_names))
    gt = rec.part_names[int(np.argmax(per_part))]
    flatness[(rec.category, gt, p["name"])].append(p["flatness"])


if __name__ == "__main__":
  sys.exit(main())
