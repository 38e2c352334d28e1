"""Which part each stored convex piece of the mugs covers (this folder's README).

Usage (from the repository root):
  .venv/bin/python docs/results/cpu-2026-12-18f-handle-loops-kettle-grasps/piece_parts.py \
      runs/gpu_big/objects
Each piece of `collision.npz` is given the part of most of its vertices (each
vertex takes the label of the nearest vertex of the mug's mesh, regenerated
from its seed); prints the count of handle pieces per mug and overall.
"""
import collections
import pathlib
import sys

import numpy as np
from scipy.spatial import cKDTree

from second_grasp_jax import objects
from second_grasp_jax.objects import categories

objects_dir = pathlib.Path(sys.argv[1])
handle_pieces = collections.Counter()
for rec in objects.load_manifest(objects_dir).objects:
  if rec.category != "mug":
    continue
  lm, _ = categories.generate("mug", int(rec.seed))
  mesh = lm.to_trimesh()
  vertex_part = np.full(len(mesh.vertices), -1)
  for face, part in zip(mesh.faces, np.asarray(lm.face_part)):
    vertex_part[face] = part
  tree = cKDTree(mesh.vertices)
  col = np.load(objects_dir / rec.id / "collision.npz")
  handle = list(lm.part_names).index("handle")
  n_handle, n_pieces = 0, 0
  for verts, n in zip(col["piece_verts"], col["piece_nverts"]):
    if n == 0:
      continue
    n_pieces += 1
    _, nearest = tree.query(verts[:n])
    n_handle += int(np.bincount(vertex_part[nearest] + 1).argmax() - 1 == handle)
  handle_pieces[n_handle] += 1
  print(f"{rec.id}: {n_handle} of {n_pieces} pieces mostly handle", flush=True)
print("mugs by handle pieces:", dict(sorted(handle_pieces.items())))
