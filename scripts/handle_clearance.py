"""Does a finger fit through each handle loop, in the mesh and in the box proxies?

A mug's or kettle's handle is a loop: a hand holds it by passing fingers
between the handle and the body. MJX collides with each object's oriented
box proxies (objects/collision.py), and a box around a curved piece of the
handle, or a round body's box turned corner-on to the handle, can fill that
gap. This measures it, per object with a `handle` part:

  the handle's plane is the one through the handle's vertices with the least
  spread (their PCA); on a grid of that plane (`--res` m), the free cells of
  the mesh (`mesh.contains`) enclosed by it (not connected to the grid's
  border) and bordering the handle are the loop's opening; a representation's clearance is the radius
  of its largest free disc centred in that opening (Euclidean distance
  transform to its solid cells).

Measured for the mesh, the convex pieces (`piece_verts` hulls) and the union
of the proxy boxes (`collision.npz`) on the same grid. A finger of radius r passes through a
loop in the plane only if the clearance radius is >= r (the Shadow Hand's
phalanx capsules are 9 mm; `--finger-radius`). Procedural meshes are
regenerated from their record's seed (a run folder keeps no meshes when
packed); imported objects are read from their `mesh.ply`.

Usage: .venv/bin/python scripts/handle_clearance.py OBJECTS_DIR [OUT.json]
          [--categories mug kettle] [--res 0.0005] [--finger-radius 0.009]
Prints a table (per object and per category); OUT.json is written atomically.
"""
from __future__ import annotations

import argparse
import collections
import hashlib
import pathlib
import sys

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree
from scipy.spatial.transform import Rotation

from second_grasp_jax import io, objects
from second_grasp_jax.objects import categories


def parse_args(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("objects_dir", type=pathlib.Path)
  p.add_argument("out", type=pathlib.Path, nargs="?", default=None)
  p.add_argument("--categories", nargs="*", default=[])
  p.add_argument("--collision-dir", type=pathlib.Path, default=None,
                 help="read collision.npz from this objects folder instead (other proxies "
                      "of the same objects)")
  p.add_argument("--res", type=float, default=0.0005, help="m per grid cell")
  p.add_argument("--finger-radius", type=float, default=0.009)
  a = p.parse_args(argv)
  if not a.objects_dir.is_dir():
    p.error(f"objects folder {a.objects_dir} does not exist")
  if a.res <= 0:
    p.error(f"--res {a.res}: must be > 0")
  return a


def handle_plane(handle_verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """(origin (3,), axes (2, 3)): the plane of least spread through the handle."""
  c = handle_verts.mean(0)
  _, _, vt = np.linalg.svd(handle_verts - c, full_matrices=False)
  return c, vt[:2]


def plane_grid(origin: np.ndarray, axes: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               res: float) -> tuple[np.ndarray, tuple[int, int]]:
  """(H*W, 3) points of a grid on the plane covering in-plane coords [lo, hi] (2,)."""
  u = np.arange(lo[0], hi[0] + res, res)
  v = np.arange(lo[1], hi[1] + res, res)
  uu, vv = np.meshgrid(u, v, indexing="ij")
  pts = origin + uu.reshape(-1, 1) * axes[0] + vv.reshape(-1, 1) * axes[1]
  return pts, uu.shape


def inside_boxes(points: np.ndarray, center: np.ndarray, quat: np.ndarray,
                 half: np.ndarray) -> np.ndarray:
  """(N,) bool: the point is in some box; center, half (P, 3), quat (P, 4) wxyz.

  Padding boxes (half 0) hold nothing."""
  inside = np.zeros(len(points), bool)
  for c, q, h in zip(center, quat, half):
    if not np.any(h > 0):
      continue
    rot = Rotation.from_quat(np.asarray(q, np.float64)[[1, 2, 3, 0]]).as_matrix()
    local = (points - c) @ rot  # object frame -> box frame
    inside |= np.all(np.abs(local) <= h, axis=1)
  return inside


def inside_pieces(points: np.ndarray, piece_verts: np.ndarray, piece_nverts: np.ndarray
                  ) -> np.ndarray:
  """(N,) bool: the point is in some convex piece (the hull of its vertices).

  piece_verts (P, V, 3), piece_nverts (P,) (0 = padding). Flat pieces hold nothing."""
  inside = np.zeros(len(points), bool)
  for verts, n in zip(piece_verts, piece_nverts):
    if n < 4:
      continue
    try:
      eq = ConvexHull(np.asarray(verts[:n], np.float64)).equations  # (K, 4): n.x + d <= 0 inside
    except (QhullError, ValueError):
      continue
    inside |= np.all(points @ eq[:, :3].T + eq[:, 3] <= 1e-9, axis=1)
  return inside


def loop_opening(occupied: np.ndarray, handle: np.ndarray | None = None,
                 min_handle_share: float = 0.25) -> np.ndarray:
  """(H, W) bool: the free cells not connected to the grid's border (a loop's
  opening); with `handle`, only the regions whose rim is at least
  `min_handle_share` handle cells.

  occupied, handle: (H, W) bool. Without `handle`, a cavity the plane cuts
  (a pan's inside, sliced level with its handle) would count as a loop; its
  rim is the pan's wall, with the handle's end a small share of it."""
  labels, n = ndimage.label(~occupied)
  border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
  enclosed = ~occupied & ~np.isin(labels, border)
  if handle is None:
    return enclosed
  keep = np.zeros_like(enclosed)
  for k in np.unique(labels[enclosed]):
    region = labels == k
    rim = ndimage.binary_dilation(region) & occupied
    if rim.any() and (rim & handle).sum() >= min_handle_share * rim.sum():
      keep |= region
  return keep


def clearance_in(opening: np.ndarray, occupied: np.ndarray, res: float) -> float:
  """Radius (m) of the largest free disc centred in `opening` (H, W) bool, with
  `occupied` (H, W) bool the solid; 0 when the opening is empty.

  The distance transform measures to the nearest solid cell's centre; the
  solid's edge lies up to half a cell nearer, so half a cell is taken off
  (a flat face between cells would otherwise gain up to a cell): the result
  is within half a cell of the edge either way."""
  if not opening.any():
    return 0.0
  if not occupied.any():
    raise ValueError("no solid cell: the clearance is unbounded")
  dist = ndimage.distance_transform_edt(~occupied) * res
  return float(max(0.0, dist[opening].max() - 0.5 * res))


def object_mesh(obj_dir: pathlib.Path, record) -> tuple[trimesh.Trimesh, np.ndarray, list]:
  """(mesh, face_part (F,), part names) of one object."""
  if record.source.startswith("procedural:"):
    lm, _ = categories.generate(record.category, int(record.seed))
    mesh = lm.to_trimesh()
    # A changed generator would pair a new mesh with the old proxies: the
    # record keeps the sha256 of the mesh.ply it wrote (the same binary export).
    want = (getattr(record, "hashes", None) or {}).get("mesh")
    if want is not None:
      got = hashlib.sha256(trimesh.exchange.ply.export_ply(mesh, encoding="binary")).hexdigest()
      if got != want:
        raise ValueError(f"the mesh regenerated from seed {record.seed} is not the one "
                         f"its record was made from (sha256 {got[:12]} against {want[:12]})")
    return mesh, np.asarray(lm.face_part), list(lm.part_names)
  mesh = trimesh.load(obj_dir / "mesh.ply", force="mesh")
  return mesh, np.load(obj_dir / "face_part.npy"), list(record.part_names)


def measure(obj_dir: pathlib.Path, record, collision_path: pathlib.Path, res: float
            ) -> dict | None:
  """The mesh's and the proxies' loop clearance (m) of one object; None: no handle."""
  mesh, face_part, part_names = object_mesh(obj_dir, record)
  if "handle" not in part_names:
    return None
  handle_faces = face_part == part_names.index("handle")
  handle_verts = mesh.vertices[np.unique(mesh.faces[handle_faces])]
  origin, axes = handle_plane(handle_verts)
  proj = (mesh.vertices - origin) @ axes.T
  margin = 5 * res
  pts, shape = plane_grid(origin, axes, proj.min(0) - margin, proj.max(0) + margin, res)
  col = np.load(collision_path)
  in_mesh = mesh.contains(pts).reshape(shape)
  # a solid cell is the handle's when the nearest mesh vertex is a handle vertex
  is_handle_vert = np.zeros(len(mesh.vertices), bool)
  is_handle_vert[np.unique(mesh.faces[handle_faces])] = True
  _, nearest = cKDTree(mesh.vertices).query(pts)
  in_handle = in_mesh & is_handle_vert[nearest].reshape(shape)
  in_boxes = inside_boxes(pts, col["box_center"], col["box_quat"], col["box_half"]).reshape(shape)
  in_pieces = inside_pieces(pts, col["piece_verts"], col["piece_nverts"]).reshape(shape)
  # The mesh's loop opening is where a finger passes; each representation is
  # measured there (a proxy that leaves the loop open to the outside is no
  # obstacle, and its own enclosed pockets are not the handle's opening).
  for name, solid in (("mesh", in_mesh), ("convex pieces", in_pieces), ("boxes", in_boxes)):
    if not solid.any():
      raise ValueError(f"the {name} hold no point of the handle's plane ({collision_path})")
  opening = loop_opening(in_mesh, in_handle)
  return {"mesh_clearance_mm": 1000 * clearance_in(opening, in_mesh, res),
          "pieces_clearance_mm": 1000 * clearance_in(opening, in_pieces, res),
          "proxy_clearance_mm": 1000 * clearance_in(opening, in_boxes, res),
          "boxes": int(np.sum(np.any(col["box_half"] > 0, axis=1)))}


def main(argv=None) -> int:
  a = parse_args(argv)
  manifest = objects.load_manifest(a.objects_dir)
  rows, failed = [], 0
  for rec in manifest.objects:
    if a.categories and rec.category not in a.categories:
      continue
    obj_dir = a.objects_dir / rec.id
    collision = (a.collision_dir or a.objects_dir) / rec.id / "collision.npz"
    try:
      m = measure(obj_dir, rec, collision, a.res)
    except Exception as e:  # one bad object never stops the rest
      print(f"handle_clearance: {rec.id}: {e}", file=sys.stderr)
      failed += 1
      continue
    if m is None:
      continue
    m.update(id=rec.id, category=rec.category, split=rec.split)
    rows.append(m)
    print(f"{rec.id:16s} mesh {m['mesh_clearance_mm']:5.1f} mm  convex pieces "
          f"{m['pieces_clearance_mm']:5.1f} mm  proxies "
          f"{m['proxy_clearance_mm']:5.1f} mm  ({m['boxes']} boxes)", flush=True)
  if not rows:
    why = f"{failed} objects failed" if failed else "no objects with a handle"
    print(f"handle_clearance: {why} in {a.objects_dir}", file=sys.stderr)
    return 2
  r_mm = 1000 * a.finger_radius
  by_cat = collections.defaultdict(list)
  for m in rows:
    by_cat[m["category"]].append(m)
  summary = {}
  print(f"\nMedians over the objects whose mesh has a loop.\n\n"
        f"| category | objects | with a loop | median clearance (mm): mesh | convex pieces | box proxies "
        f"| a {r_mm:.0f} mm finger fits: mesh | convex pieces | box proxies |\n"
        f"|---|---|---|---|---|---|---|---|---|")
  for cat, g_all in sorted(by_cat.items()):
    g = [m for m in g_all if m["mesh_clearance_mm"] > 0]
    if not g:
      summary[cat] = {"objects": len(g_all), "with_loop": 0}
      print(f"| {cat} | {len(g_all)} | 0 | - | - | - | - | - | - |")
      continue
    mesh_c = [m["mesh_clearance_mm"] for m in g]
    piece_c = [m["pieces_clearance_mm"] for m in g]
    prox_c = [m["proxy_clearance_mm"] for m in g]
    summary[cat] = {"objects": len(g_all), "with_loop": len(g), "median_mesh_clearance_mm": float(np.median(mesh_c)),
                    "median_pieces_clearance_mm": float(np.median(piece_c)),
                    "median_proxy_clearance_mm": float(np.median(prox_c)),
                    "finger_fits_mesh": sum(c >= r_mm for c in mesh_c),
                    "finger_fits_pieces": sum(c >= r_mm for c in piece_c),
                    "finger_fits_proxies": sum(c >= r_mm for c in prox_c)}
    s = summary[cat]
    print(f"| {cat} | {len(g_all)} | {len(g)} | {s['median_mesh_clearance_mm']:.1f} | "
          f"{s['median_pieces_clearance_mm']:.1f} | {s['median_proxy_clearance_mm']:.1f} | "
          f"{s['finger_fits_mesh']} | {s['finger_fits_pieces']} | {s['finger_fits_proxies']} |")
  if a.out:
    io.write_json(a.out, {"objects_dir": str(a.objects_dir), "res": a.res,
                          "finger_radius": a.finger_radius, "categories": summary,
                          "objects": rows})
  if failed:
    print(f"handle_clearance: {failed} objects failed (named above)", file=sys.stderr)
  return 1 if failed else 0


if __name__ == "__main__":
  sys.exit(main())
