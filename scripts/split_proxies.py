"""Re-cuts the stored collision pieces of a run's objects with the box split.

    python scripts/split_proxies.py RUN [--categories kettle,mug] [--min-gain 0.05]

A diagnosis tool: it applies `collision.split_loose_pieces` to the pieces
already in each `RUN/objects/<id>/collision.npz` (capped at max_piece_verts, so
no mesh or CoACD is needed), rewrites the boxes and the record's file hash, and
prints the pieces and total box volume before and after. Evaluating a policy
on the result (`second-grasp eval --run-dir RUN ...`) shows what the split
proxies change without retraining. New datasets get the split from the
objects stage (`objects.collision.split_min_gain`).
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from second_grasp_jax import io
from second_grasp_jax.objects import collision as coll


def split_file(path: pathlib.Path, min_gain: float, min_box_half: float = 0.0005
               ) -> tuple[int, int, float]:
  """Rewrites one collision.npz; returns (pieces before, after, box volume ratio).

  `min_box_half` is the objects stage's default (collision.min_box_half).
  """
  z = io.read_npz(path)
  p_max, v_max = z["piece_verts"].shape[:2]
  pieces = [z["piece_verts"][k, :n].astype(np.float64)
            for k, n in enumerate(z["piece_nverts"]) if n > 0]
  new = coll.split_loose_pieces(pieces, p_max, min_gain)
  packed = coll.pack_pieces(new, p_max, v_max, min_box_half)
  io.write_npz(path, **(z | packed))
  box_volume = lambda a: float(np.prod(2 * a["box_half"][a["piece_nverts"] > 0], axis=1).sum())
  return len(pieces), len(new), box_volume(packed) / box_volume(z)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir")
  p.add_argument("--categories", default="", help="comma-separated (default: all)")
  p.add_argument("--min-gain", type=float, default=0.05)
  args = p.parse_args(argv)
  keep = {c for c in args.categories.split(",") if c}
  for rec_path in sorted(pathlib.Path(args.run_dir, "objects").glob("*/record.json")):
    rec = json.loads(rec_path.read_text())
    if keep and rec["category"] not in keep:
      continue
    path = rec_path.parent / "collision.npz"
    n0, n1, ratio = split_file(path, args.min_gain)
    rec["hashes"]["collision"] = io.file_sha256(path)
    io.write_json(rec_path, rec)
    print(f"{rec['id']}: {n0} -> {n1} pieces, box volume x{ratio:.2f}")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
