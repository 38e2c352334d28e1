"""Two checks of a run's box proxies for the objects with a loop handle.

  cavity: the share of a mug's inside (sample points in the hull of its
    non-handle part but outside the mesh: the cup's hollow) that the boxes fill;
  cover: how far the non-handle mesh vertices lie outside every box (m), the
    body the proxies would lose;
  tilt: the angle between the loop's outward direction (the frame turned
    boxes are aligned with) and the horizontal.

Usage (from the repository root):
  .venv/bin/python docs/results/cpu-2026-12-25-handle-arcs/proxy_checks.py OBJECTS_DIR
      [--arcs N [--save-dir DIR]]
With --arcs N the boxes are rebuilt with collision.handle_arcs=N (and the
split at 0.05, as in runs/gpu_split) from the folder's CoACD cache instead of
read from its collision.npz files; --save-dir writes them as
DIR/<id>/collision.npz, for `handle_clearance.py --collision-dir DIR`.
"""
import argparse
import pathlib
import sys

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

ROOT = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "scripts"))
import handle_clearance as hc  # noqa: E402
from second_grasp_jax import objects  # noqa: E402
from second_grasp_jax.config import apply_overrides  # noqa: E402
from second_grasp_jax.objects import collision, dataset  # noqa: E402


def outside_distance(points, arrays):
  """(N,) distance (m) from each point to the nearest box (0 inside one)."""
  best = np.full(len(points), np.inf)
  for c, q, h in zip(arrays["box_center"], arrays["box_quat"], arrays["box_half"]):
    if not np.any(h > 0):
      continue
    rot = Rotation.from_quat(np.asarray(q, np.float64)[[1, 2, 3, 0]]).as_matrix()
    local = (points - c) @ rot
    best = np.minimum(best, np.linalg.norm(np.maximum(np.abs(local) - h, 0.0), axis=1))
  return best


def main():
  p = argparse.ArgumentParser()
  p.add_argument("objects_dir", type=pathlib.Path)
  p.add_argument("--arcs", type=int, default=None)
  p.add_argument("--save-dir", type=pathlib.Path, default=None)
  a = p.parse_args()
  cfg = apply_overrides(dataset.default_config(), {"collision.split_min_gain": 0.05,
                                                   "collision.handle_arcs": a.arcs or 0})
  rng = np.random.default_rng(0)
  fills, worst, tilts = [], {}, []
  for rec in objects.load_manifest(a.objects_dir).objects:
    if rec.category not in ("mug", "kettle"):
      continue
    mesh, face_part, names = hc.object_mesh(a.objects_dir / rec.id, rec)
    h = names.index("handle")
    if a.arcs is None:
      arrays = np.load(a.objects_dir / rec.id / "collision.npz")
    else:
      arrays, _ = collision.build_collision(
          mesh, face_part, cfg.collision, cfg.mass, name=rec.id, handle_part=h,
          cache_dir=a.objects_dir / ".cache" / "coacd")
      if a.save_dir:
        (a.save_dir / rec.id).mkdir(parents=True, exist_ok=True)
        np.savez(a.save_dir / rec.id / "collision.npz", **arrays)
    body = np.asarray(mesh.vertices)[np.unique(mesh.faces[face_part != h])]
    loop = collision.loop_handle_arcs(mesh, face_part == h, a.arcs or 4)
    if loop is not None:
      tilts.append(np.degrees(np.arcsin(abs(loop["frame"][2, 0]))))
    worst[rec.id] = float(outside_distance(body, arrays).max())
    if rec.category == "mug":
      eq = ConvexHull(body).equations
      pts = rng.uniform(body.min(0), body.max(0), size=(20000, 3))
      pts = pts[np.all(pts @ eq[:, :3].T + eq[:, 3] <= 0, axis=1)]
      cavity = pts[~mesh.contains(pts)]
      fills.append(hc.inside_boxes(cavity, arrays["box_center"], arrays["box_quat"],
                                   arrays["box_half"]).mean())
  far = max(worst, key=worst.get)
  print(f"{a.objects_dir} (arcs {a.arcs if a.arcs is not None else 'as stored'}): "
        f"mug cavity filled by the boxes: median {100 * np.median(fills):.0f} % "
        f"({100 * min(fills):.0f}-{100 * max(fills):.0f} %, {len(fills)} mugs); "
        f"body vertices outside every box: at most {1000 * worst[far]:.1f} mm ({far}), "
        f"{len(worst)} objects; the outward direction's tilt: at most "
        f"{max(tilts):.1f} degrees, median {np.median(tilts):.1f}, {len(tilts)} loops")


if __name__ == "__main__":
  main()
