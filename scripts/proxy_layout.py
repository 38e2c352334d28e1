"""Box-proxy layout of a category's objects beside their evaluated success.

    python scripts/proxy_layout.py RUN EVAL_JSON [--category kettle] [--split test_unseen]

For each object of the category in RUN/objects (manifest order, which is the
eval's `object_index` order within the run), prints its GSR averaged over its
intents in EVAL_JSON, its number of boxes, the z-extent of its largest box and
how far that box's top lies below the object's top, then the rank correlation
of GSR with the largest box's height. A large box reaching the object's top is
a full-height brick (a kettle body boxed bottom to lid), which the hand cannot
close around; `collision.split_loose_pieces` cuts such boxes.
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib

import numpy as np
from scipy.stats import spearmanr

from second_grasp_jax.envs.object_bank import box_corners


def layout(collision: dict[str, np.ndarray]) -> dict[str, float]:
  """{"boxes", "largest_box_height_cm", "largest_box_top_below_cm"} of one object."""
  n = collision["piece_nverts"] > 0
  c, q, h = collision["box_center"][n], collision["box_quat"][n], collision["box_half"][n]
  z = box_corners(c, q, h)[..., 2]  # (P, 8)
  big = int(np.argmax(np.prod(2 * h, axis=1)))
  return {"boxes": int(n.sum()),
          "largest_box_height_cm": 100 * float(np.ptp(z[big])),
          "largest_box_top_below_cm": 100 * float(z.max() - z[big].max())}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir")
  p.add_argument("eval_json")
  p.add_argument("--category", default="kettle")
  p.add_argument("--split", default="test_unseen")
  args = p.parse_args(argv)
  objects = pathlib.Path(args.run_dir, "objects")
  ids = [o["id"] for o in json.loads((objects / "manifest.json").read_text())["objects"]]
  intents = json.loads(pathlib.Path(args.eval_json).read_text())["splits"][args.split]["intents"]
  gsr = collections.defaultdict(list)
  for v in intents.values():
    gsr[v["object_index"]].append(v["gsr"])
  rows = []
  for index, object_id in enumerate(ids):
    rec = json.loads((objects / object_id / "record.json").read_text())
    if rec["category"] != args.category or index not in gsr:
      continue
    with np.load(objects / object_id / "collision.npz") as z:
      rows.append({"id": object_id, "gsr": float(np.mean(gsr[index])), **layout(dict(z))})
  if not rows:
    raise SystemExit(f"no {args.category} objects of {args.split} in {args.eval_json}")
  print("object | GSR | boxes | largest box height cm | its top below the object's top cm")
  for r in sorted(rows, key=lambda r: -r["gsr"]):
    print(f"{r['id']} | {r['gsr']:.2f} | {r['boxes']} | {r['largest_box_height_cm']:.1f} | "
          f"{r['largest_box_top_below_cm']:.1f}")
  rho, pval = spearmanr([r["gsr"] for r in rows], [r["largest_box_height_cm"] for r in rows])
  print(f"Spearman(GSR, largest box height) = {rho:.2f} (p = {pval:.1e}, {len(rows)} objects)")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
