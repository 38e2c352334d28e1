"""Collision geometry for MJX: convex pieces, their oriented-box proxies, mass.

MJX cannot give each parallel world its own mesh, so the environments collide
with primitive proxies: each convex piece of the object (CoACD decomposition, or
the convex hull of each labelled part as a cheap fallback) is reduced to at most
`max_piece_verts` vertices and boxed by its minimum-volume oriented box.
Mass, centre of mass and inertia come from the watertight mesh and a density.

DexGraspNet meshes ship their CoACD pieces: those are used directly
("source_pieces"). More pieces than `max_pieces` are merged greedily, the pair
adding the least hull volume first. Fewer pieces than `max_pieces` leave room to
split the loosest ones: a piece whose box is much larger than the piece (a
tapered kettle body, a bottle's shoulder) is cut by the plane, normal to one of
its box axes, that most reduces the two halves' box volume, as long as a cut
saves at least `split_min_gain` of the object's total box volume. Flat pieces
get a box half-size of at least `min_box_half`.

A loop handle (a mug's, a kettle's) boxed this way closes its loop to a
finger. With `handle_arcs` N (off by default), a procedural object's handle
that is a loop is cut into N pieces along its curve instead, and boxes are
kept out of the loop's opening (`loop_handle_arcs`, `without_handle`,
`pack_pieces`); anything that goes wrong there keeps the default proxies.

`collision.npz` (P = config `max_pieces`, V = `max_piece_verts`, padded):
  piece_verts (P, V, 3) float32, piece_nverts (P,) int32 (0 = padding),
  box_center (P, 3), box_quat (P, 4) (w, x, y, z), box_half (P, 3),
  mass (), com (3,), inertia (3, 3) about the COM, density ().
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from second_grasp_jax.config import ConfigDict
from second_grasp_jax.progress import warn

COLLISION_KEYS = ("piece_verts", "piece_nverts", "box_center", "box_quat", "box_half",
                  "mass", "com", "inertia", "density")


def hull_vertices(points: np.ndarray) -> np.ndarray:
  """Vertices `(H, 3)` of the convex hull of `(N, 3)` points (the points if flat)."""
  points = np.asarray(points, np.float64)
  try:
    return points[np.sort(ConvexHull(points).vertices)]
  except (QhullError, ValueError):  # flat or too few points: keep them all
    return np.unique(points, axis=0)


def cap_vertices(points: np.ndarray, max_verts: int) -> np.ndarray:
  """Reduces a convex piece to at most `max_verts` hull vertices.

  Farthest-point sampling over the hull vertices (starting from the point
  farthest from the centroid) keeps the piece's extremes; the hull of the kept
  points lies inside the original, so the piece can only shrink, never grow.

  Args:
    points: `(N, 3)` points of one convex piece.
    max_verts: the cap (MJX: <= 64 is comfortable per convex mesh).

  Returns:
    `(H, 3)` float64 hull vertices, H <= max_verts.
  """
  verts = hull_vertices(points)
  if len(verts) <= max_verts:
    return verts
  centroid = verts.mean(axis=0)
  chosen = [int(np.argmax(np.linalg.norm(verts - centroid, axis=1)))]
  dist = np.linalg.norm(verts - verts[chosen[0]], axis=1)
  for _ in range(max_verts - 1):
    nxt = int(np.argmax(dist))
    chosen.append(nxt)
    dist = np.minimum(dist, np.linalg.norm(verts - verts[nxt], axis=1))
  return hull_vertices(verts[np.sort(chosen)])


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
  """(w, x, y, z) unit quaternion of a `(3, 3)` rotation matrix, with w >= 0.

  Shepperd's method: divide by the largest of the four diagonal terms, so 180
  degree rotations (w = 0) keep the right relative signs.
  """
  m = np.asarray(rot, np.float64)
  tr = np.trace(m)
  diag = [tr, m[0, 0], m[1, 1], m[2, 2]]
  k = int(np.argmax(diag))
  if k == 0:
    s = 2 * np.sqrt(1 + tr)
    q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
  elif k == 1:
    s = 2 * np.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
    q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
  elif k == 2:
    s = 2 * np.sqrt(1 - m[0, 0] + m[1, 1] - m[2, 2])
    q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
  else:
    s = 2 * np.sqrt(1 - m[0, 0] - m[1, 1] + m[2, 2])
    q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
  q = np.asarray(q)
  q /= np.linalg.norm(q)
  return q if q[0] >= 0 else -q


def oriented_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """Minimum-volume oriented box of `(N, 3)` points.

  Returns:
    center `(3,)`, quat `(4,)` (w, x, y, z; box frame -> object frame),
    half extents `(3,)`.
  """
  points = np.asarray(points, np.float64)
  try:
    with np.errstate(invalid="ignore", divide="ignore"):  # flat pieces: 0-volume hull
      to_origin, extents = trimesh.bounds.oriented_bounds(points)
    box_to_obj = np.linalg.inv(to_origin)
    if not (np.all(np.isfinite(box_to_obj)) and np.all(np.isfinite(extents))):
      raise ValueError("non-finite oriented box")
  except Exception:  # degenerate piece: axis-aligned box
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, np.array([1.0, 0, 0, 0]), (hi - lo) / 2
  rot = box_to_obj[:3, :3]
  if np.linalg.det(rot) < 0:  # keep a proper rotation: flip one box axis
    rot = rot * np.array([1.0, 1.0, -1.0])
  return box_to_obj[:3, 3].copy(), matrix_to_quat(rot), np.asarray(extents) / 2


def mass_properties(mesh: trimesh.Trimesh, density: float, min_mass: float,
                    max_mass: float) -> dict[str, np.ndarray]:
  """Mass, COM `(3,)` and inertia `(3, 3)` about the COM of a solid of `density`.

  An open mesh uses its convex hull's volume (with a warning upstream). A mass
  outside [min_mass, max_mass] is clamped by changing the density, so the
  inertia stays consistent with the mass.
  """
  solid = mesh if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull
  volume = float(solid.volume)
  if not np.isfinite(volume) or volume <= 0:
    raise ValueError(f"mesh has no volume ({volume})")
  mass = float(np.clip(density * volume, min_mass, max_mass))
  eff_density = mass / volume
  # trimesh's moment_inertia is about the centre of mass, for the mesh's density.
  inertia = np.asarray(solid.moment_inertia, np.float64) / solid.density * eff_density
  return dict(mass=np.float32(mass), com=np.asarray(solid.center_mass, np.float32),
              inertia=inertia.astype(np.float32), density=np.float32(eff_density))


def _coacd_pieces(mesh: trimesh.Trimesh, cfg: ConfigDict) -> list[np.ndarray]:
  import coacd  # heavy native module: imported only when used
  coacd.set_log_level("error")
  parts = coacd.run_coacd(
      coacd.Mesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32)),
      threshold=cfg.threshold, max_convex_hull=cfg.max_pieces,
      preprocess_mode=cfg.preprocess_mode, preprocess_resolution=cfg.preprocess_resolution,
      resolution=cfg.resolution, mcts_nodes=cfg.mcts_nodes,
      mcts_iterations=cfg.mcts_iterations, mcts_max_depth=cfg.mcts_max_depth,
      max_ch_vertex=cfg.max_piece_verts, seed=cfg.seed)
  return [np.asarray(v, np.float64) for v, _ in parts]


def _part_pieces(mesh: trimesh.Trimesh, face_part: np.ndarray | None) -> list[np.ndarray]:
  if face_part is None or np.all(face_part < 0):
    return [np.asarray(mesh.vertices)]
  return [np.asarray(mesh.vertices[np.unique(mesh.faces[face_part == p])])
          for p in np.unique(face_part[face_part >= 0])]


def _cache_key(mesh: trimesh.Trimesh, cfg: ConfigDict) -> str:
  h = hashlib.sha256()
  h.update(np.ascontiguousarray(mesh.vertices, np.float64).tobytes())
  h.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
  # Only what CoACD sees: the cache outlives changes of the later steps.
  settings = {k: v for k, v in cfg.to_dict().items()
              if k not in ("cache_dir", "split_min_gain", "handle_arcs")}
  h.update(json.dumps(settings, sort_keys=True).encode())
  return h.hexdigest()[:32]


def convex_pieces(mesh: trimesh.Trimesh, face_part: np.ndarray | None, cfg: ConfigDict,
                  cache_dir: pathlib.Path | None = None, name: str = "mesh"
                  ) -> tuple[list[np.ndarray], str]:
  """Convex pieces of `mesh` (each a `(Vi, 3)` point set) and the method used.

  cfg.method: "coacd" (falls back to "parts" when CoACD fails), "parts" (hull of
  each labelled part; the whole mesh for unlabelled meshes) or "hull" (one piece).
  CoACD results are cached under `cache_dir` by a hash of the mesh and config.
  """
  method = cfg.method
  if method not in ("coacd", "parts", "hull"):
    raise ValueError(f"collision.method must be coacd, parts or hull, got {method!r}")
  if method == "hull":
    return [np.asarray(mesh.vertices)], "hull"
  if method == "parts":
    return _part_pieces(mesh, face_part), "parts"
  cache = None
  if cache_dir is not None:
    cache = pathlib.Path(cache_dir) / f"{_cache_key(mesh, cfg)}.npz"
    if cache.exists():
      with np.load(cache) as z:
        return np.split(z["points"], np.cumsum(z["counts"])[:-1]), "coacd"
  try:
    pieces = _coacd_pieces(mesh, cfg)
    if not pieces:
      raise RuntimeError("CoACD returned no pieces")
  except Exception as e:  # CoACD is native code: anything can go wrong
    warn(f"{name}: CoACD failed ({e}); using the convex hull of each part instead")
    return _part_pieces(mesh, face_part), "parts"
  if cache is not None:
    from second_grasp_jax.io import write_npz
    write_npz(cache, points=np.concatenate(pieces),
              counts=np.array([len(p) for p in pieces], np.int64))
  return pieces, "coacd"


def _hull_volume(points: np.ndarray) -> float:
  try:
    return float(ConvexHull(points).volume)
  except (QhullError, ValueError):
    return 0.0


def _merge_extra(pieces: list[np.ndarray], max_pieces: int) -> list[np.ndarray]:
  """Greedily merges pieces until at most `max_pieces` remain.

  Each step merges the pair whose joint convex hull adds the least volume over
  their own hulls (the piece merge CoACD itself uses), so neighbours merge first.
  """
  pieces = [hull_vertices(p) for p in pieces]
  if len(pieces) <= max_pieces:
    return pieces
  vols = [_hull_volume(p) for p in pieces]
  cost = {}
  for i in range(len(pieces)):
    for j in range(i + 1, len(pieces)):
      cost[i, j] = _hull_volume(np.concatenate([pieces[i], pieces[j]])) - vols[i] - vols[j]
  alive = set(range(len(pieces)))
  while len(alive) > max_pieces:
    i, j = min(cost, key=lambda k: (cost[k], k))
    merged = hull_vertices(np.concatenate([pieces[i], pieces[j]]))
    k = len(pieces)
    pieces.append(merged)
    vols.append(_hull_volume(merged))
    alive -= {i, j}
    cost = {key: c for key, c in cost.items() if not {i, j} & set(key)}
    for m in sorted(alive):
      cost[m, k] = _hull_volume(np.concatenate([pieces[m], merged])) - vols[m] - vols[k]
    alive.add(k)
  return [pieces[i] for i in sorted(alive)]


def _box_volume(points: np.ndarray) -> float:
  return float(np.prod(2.0 * oriented_box(points)[2]))


def clip_convex(points: np.ndarray, normal: np.ndarray, offset: float
                ) -> tuple[np.ndarray, np.ndarray]:
  """The two halves of a convex piece cut by the plane `normal . x = offset`.

  Args:
    points: `(N, 3)` points whose convex hull is the piece.
    normal: `(3,)` unit normal. offset: the plane's offset along it.

  Returns:
    (below, above): `(Nb, 3)` and `(Na, 3)` points whose hulls are the parts of
    the piece with `normal . x <= offset` and `>= offset` (each holds the
    hull edges' crossings of the plane).
  """
  verts = hull_vertices(points)
  d = verts @ normal - offset
  try:
    simplices = ConvexHull(verts).simplices
  except (QhullError, ValueError):
    return verts[d <= 0], verts[d >= 0]
  edges = np.unique(np.sort(np.concatenate(
      [simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [2, 0]]]), axis=1), axis=0)
  da, db = d[edges[:, 0]], d[edges[:, 1]]
  cross = da * db < 0
  a, b = verts[edges[cross, 0]], verts[edges[cross, 1]]
  t = (da[cross] / (da[cross] - db[cross]))[:, None]
  on_plane = a + t * (b - a)
  return (np.concatenate([verts[d <= 0], on_plane]),
          np.concatenate([verts[d >= 0], on_plane]))


def best_box_cut(points: np.ndarray, n_cuts: int = 15
                 ) -> tuple[float, np.ndarray, np.ndarray]:
  """The cut of a convex piece that most reduces its box volume.

  Tries `n_cuts` evenly spaced planes normal to each axis of the piece's
  oriented box, ranking them by the halves' boxes in that box's frame (cheap,
  and an upper bound on their oriented boxes); the best is then measured with
  the halves' own oriented boxes.

  Returns:
    (saved, below, above): the box volume saved (m^3; the piece's box minus the
    two halves' oriented boxes, -inf when no plane cuts the piece) and the
    halves' points.
  """
  verts = hull_vertices(points)
  _, quat, half = oriented_box(verts)
  rot = Rotation.from_quat(quat[[1, 2, 3, 0]]).as_matrix()  # box frame -> object
  frame_volume = lambda pts: float(np.prod(np.ptp(pts @ rot, axis=0)))
  best, best_volume = None, np.inf
  for axis in rot.T:
    proj = verts @ axis
    for off in np.linspace(proj.min(), proj.max(), n_cuts + 2)[1:-1]:
      below, above = clip_convex(verts, axis, float(off))
      if len(below) < 4 or len(above) < 4:
        continue
      volume = frame_volume(below) + frame_volume(above)
      if volume < best_volume:
        best, best_volume = (below, above), volume
  if best is None:
    return -np.inf, verts, verts
  saved = float(np.prod(2.0 * half)) - _box_volume(best[0]) - _box_volume(best[1])
  return saved, best[0], best[1]


def split_loose_pieces(pieces: list[np.ndarray], max_pieces: int, min_gain: float
                       ) -> list[np.ndarray]:
  """Splits the pieces whose boxes fit them worst while there is room.

  MJX collides with each piece's box, so a box much larger than its piece (a
  kettle body tapering to its lid boxed as one full-height brick) is a solid
  the hand cannot close around. Each step applies the single best cut over
  all pieces (`best_box_cut`) if it saves at least `min_gain` of the total box
  volume, until `max_pieces` pieces or no such cut remain.

  Args:
    pieces: convex pieces, `(Vi, 3)` each.
    max_pieces: the piece budget. min_gain: the fraction of the object's total
      box volume a cut must save (0 or less: no splitting).

  Returns:
    the pieces (`(Vj, 3)` each), at most `max(max_pieces, len(pieces))`.
  """
  pieces = [hull_vertices(p) for p in pieces]
  if min_gain <= 0:
    return pieces
  cuts = [best_box_cut(p) for p in pieces]
  total = sum(_box_volume(p) for p in pieces)
  while len(pieces) < max_pieces:
    i = int(np.argmax([c[0] for c in cuts]))
    saved, below, above = cuts[i]
    if not saved >= min_gain * total:
      break
    pieces[i:i + 1] = [hull_vertices(below), hull_vertices(above)]
    cuts[i:i + 1] = [best_box_cut(pieces[i]), best_box_cut(pieces[i + 1])]
    total -= saved
  return pieces


def _plane_of_least_spread(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """(origin (3,), axes (2, 3)): the plane through `points` (N, 3) they spread
  least from (their two principal directions), each axis signed so that its
  largest component is positive (an SVD's signs differ between LAPACKs, and
  the pieces and boxes should not)."""
  origin = points.mean(0)
  _, _, vt = np.linalg.svd(points - origin, full_matrices=False)
  axes = vt[:2] * np.sign(vt[:2][np.arange(2), np.argmax(np.abs(vt[:2]), axis=1)])[:, None]
  return origin, axes


def _angular_cover(points: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
  """(cover, start): the angle (rad) `points` (N, 2) span about `centre` (2,)
  outside their largest angular gap, and the angle where that span begins."""
  angle = np.sort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
  gaps = np.diff(np.concatenate([angle, angle[:1] + 2 * np.pi]))
  g = int(np.argmax(gaps))
  return float(2 * np.pi - gaps[g]), float(angle[(g + 1) % len(angle)])


def loop_opening_centre(flat: np.ndarray, min_cover: float, is_free, grid: int = 15,
                        min_share: float = 0.2) -> np.ndarray | None:
  """The free point (2,) of the handle's bounding rectangle farthest from the
  handle among those the handle's points `flat` (N, 2) wrap by at least
  `min_cover` rad, or None when there is none at least `min_share` of the
  rectangle's shorter side from the handle (no loop).

  `is_free` maps `(K, 2)` points to `(K,)` bool: outside the object. It
  matters because a solid's surface, projected, surrounds its own inside (a
  screwdriver's handle "wraps" its axis). So does the distance: seen from a
  point on an arc of angle a, the arc wraps pi + a/2, so points next to a
  shallow arc's inside are wrapped far too."""
  from scipy.spatial import cKDTree
  lo, hi = flat.min(0), flat.max(0)
  u, v = np.meshgrid(*[np.linspace(lo[i], hi[i], grid + 2)[1:-1] for i in range(2)])
  candidates = np.stack([u.ravel(), v.ravel()], axis=1)
  dist = cKDTree(flat).query(candidates)[0]
  far = dist > min_share * float(np.min(hi - lo))
  if not far.any():
    return None
  candidates, dist = candidates[far], dist[far]
  free = np.asarray(is_free(candidates), bool)
  best, best_dist = None, 0.0
  for c, d in zip(candidates[free], dist[free]):
    if d > best_dist and _angular_cover(flat, c)[0] >= min_cover:
      best, best_dist = c, d
  return best


def loop_handle_arcs(mesh: trimesh.Trimesh, handle_faces: np.ndarray, n_arcs: int,
                     min_cover: float = 1.25 * np.pi, res: float = 0.001
                     ) -> dict[str, np.ndarray | list[np.ndarray]] | None:
  """A loop handle cut into `n_arcs` convex pieces along its curve, or None.

  A box round a curved piece of a handle fills the corner of the loop's
  opening, so the two or three pieces CoACD gives a mug's handle close it to
  a finger. Here the handle's faces are sorted by their angle about the
  opening's centre in the handle's plane (the plane of least spread;
  `loop_opening_centre`) and cut into `n_arcs` equal angular sectors over
  the angles the handle covers. Each piece is the hull of one sector's faces'
  vertices; neighbours share the faces' boundary vertices, so the pieces meet.

  Args:
    mesh: the object mesh. handle_faces: `(F,)` bool, the handle part's faces.
    n_arcs: the number of pieces (>= 2).
    min_cover: the least angle (rad) the handle must wrap round the centre to
      count as a loop; a straight handle (a pan's) wraps about pi.
    res: the spacing (m) of the opening's sample points.

  Returns:
    None when the handle is no loop, else a dict:
      pieces: `n_arcs` point sets `(Vi, 3)`;
      frame: `(3, 3)` columns: the outward direction (in the plane, from the
        body side of the opening to the handle's far side), the plane's
        normal, and their cross product;
      opening: `(K, 3)` points of the plane in the loop's opening (outside
        the mesh, wrapped by the handle by at least `min_cover`).
  """
  handle_faces = np.asarray(handle_faces, bool)
  if n_arcs < 2 or handle_faces.sum() < 4 * n_arcs:
    return None
  verts = np.asarray(mesh.vertices, np.float64)
  faces = np.asarray(mesh.faces)[handle_faces]
  used = np.unique(faces)
  origin, axes = _plane_of_least_spread(verts[used])
  flat = (verts[used] - origin) @ axes.T
  centre = loop_opening_centre(
      flat, min_cover, lambda c: ~mesh.contains(origin + np.asarray(c) @ axes))
  if centre is None:
    return None
  face_flat = (verts[faces].mean(1) - origin) @ axes.T
  cover, start = _angular_cover(face_flat, centre)
  rel = np.mod(np.arctan2(face_flat[:, 1] - centre[1], face_flat[:, 0] - centre[0])
               - start, 2 * np.pi)
  sector = np.minimum((rel / (cover / n_arcs)).astype(int), n_arcs - 1)
  pieces = [hull_vertices(verts[np.unique(faces[sector == k])]) for k in range(n_arcs)]
  if not all(len(p) >= 4 for p in pieces):
    return None
  # the handle's far side: opposite the middle of the gap (the body's side)
  away = start + 0.5 * cover
  out = np.cos(away) * axes[0] + np.sin(away) * axes[1]
  normal = np.cross(axes[0], axes[1])
  frame = np.stack([out, normal, np.cross(out, normal)], axis=1)
  lo, hi = flat.min(0), flat.max(0)
  # centred on the rectangle, so the sample does not depend on its corner
  u, v = [np.arange(-((h - l) / 2 // res), (h - l) / 2 // res + 1) * res + (l + h) / 2
          for l, h in zip(lo, hi)]
  u, v = np.meshgrid(u, v)
  grid = np.stack([u.ravel(), v.ravel()], axis=1)
  wrapped = np.array([_angular_cover(flat, g)[0] >= min_cover for g in grid], bool)
  points = origin + grid[wrapped] @ axes
  opening = points[~mesh.contains(points)] if len(points) else points
  return {"pieces": pieces, "frame": frame, "opening": opening}


def box_in_frame(points: np.ndarray, rot: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """The box of `(N, 3)` points with the axes of `rot` `(3, 3)` (columns):
  center `(3,)`, quat `(4,)` (w, x, y, z), half extents `(3,)`."""
  rot = np.asarray(rot, np.float64)
  if np.linalg.det(rot) < 0:
    rot = rot * np.array([1.0, 1.0, -1.0])
  local = np.asarray(points, np.float64) @ rot
  lo, hi = local.min(0), local.max(0)
  return rot @ ((lo + hi) / 2), matrix_to_quat(rot), (hi - lo) / 2


def _count_inside(points: np.ndarray, center: np.ndarray, quat: np.ndarray,
                  half: np.ndarray) -> int:
  rot = Rotation.from_quat(np.asarray(quat, np.float64)[[1, 2, 3, 0]]).as_matrix()
  return int(np.sum(np.all(np.abs((points - center) @ rot) <= half, axis=1)))


def _inside_hull(points: np.ndarray, hull_points: np.ndarray, tol: float) -> np.ndarray:
  """`(N,)` bool: the point is within `tol` (m) of the hull of `hull_points`."""
  try:
    eq = ConvexHull(hull_points).equations  # (K, 4): n.x + d <= 0 inside
  except (QhullError, ValueError):
    return np.zeros(len(points), bool)
  return np.all(points @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)


def without_handle(pieces: list[np.ndarray], mesh: trimesh.Trimesh,
                   handle_faces: np.ndarray, min_points: int = 4,
                   tol: float = 0.001) -> list[np.ndarray]:
  """The pieces with their handle points left out (the hull of the rest).

  A point is the handle's when its nearest mesh vertex is a handle vertex.
  A CoACD piece's points are its hull's corners, many of them on its cuts,
  not on the mesh. So a piece that joins a handle's root to the body wall
  would lose the wall with its handle-side corners: the body's own mesh
  vertices inside the piece (within `tol`) are added back. A piece with fewer
  than `min_points` points left is dropped: it was the handle's."""
  from scipy.spatial import cKDTree
  verts = np.asarray(mesh.vertices, np.float64)
  is_handle = np.zeros(len(verts), bool)
  is_handle[np.unique(np.asarray(mesh.faces)[np.asarray(handle_faces, bool)])] = True
  tree = cKDTree(verts)
  body_verts = verts[~is_handle]
  kept = []
  for p in pieces:
    p = np.asarray(p, np.float64)
    own = p[~is_handle[tree.query(p)[1]]]
    if len(own) == len(p):
      kept.append(hull_vertices(p))
      continue
    body = np.concatenate([own, body_verts[_inside_hull(body_verts, p, tol)]])
    if len(body) >= min_points:
      kept.append(hull_vertices(body))
  return kept


def pack_pieces(pieces: list[np.ndarray], max_pieces: int, max_verts: int,
                min_box_half: float, keep_out: np.ndarray | None = None,
                frame: np.ndarray | None = None) -> dict[str, np.ndarray]:
  """The padded piece and box arrays of `collision.npz` (module docstring).

  Args:
    pieces: at most `max_pieces` convex pieces, `(Vi, 3)` each.
    max_pieces, max_verts: the padding sizes P and V.
    min_box_half: the smallest box half-size (m) a flat piece gets.
    keep_out, frame: `(K, 3)` points boxes should not hold (a loop handle's
      opening) and `(3, 3)` axes: a piece whose minimum-volume box holds some
      takes the box with these axes instead when that holds fewer. A round
      body's box turned corner-on to its handle is what this mends; boxed
      along the handle's outward direction, it ends at the body's surface.
  """
  piece_verts = np.zeros((max_pieces, max_verts, 3), np.float32)
  piece_nverts = np.zeros((max_pieces,), np.int32)
  box_center = np.zeros((max_pieces, 3), np.float32)
  box_quat = np.tile(np.array([1, 0, 0, 0], np.float32), (max_pieces, 1))
  box_half = np.zeros((max_pieces, 3), np.float32)
  for i, pts in enumerate(pieces):
    verts = cap_vertices(pts, max_verts)
    piece_verts[i, :len(verts)] = verts
    piece_nverts[i] = len(verts)
    c, q, h = oriented_box(verts)
    # A flat piece still gets a proper box (a zero half-size reads as padding).
    h = np.maximum(h, min_box_half)
    if keep_out is not None and len(keep_out):
      held = _count_inside(keep_out, c, q, h)
      if held:
        c2, q2, h2 = box_in_frame(verts, frame)
        h2 = np.maximum(h2, min_box_half)
        if _count_inside(keep_out, c2, q2, h2) < held:
          c, q, h = c2, q2, h2
    box_center[i], box_quat[i], box_half[i] = c, q, h
  return dict(piece_verts=piece_verts, piece_nverts=piece_nverts, box_center=box_center,
              box_quat=box_quat, box_half=box_half)


def check_handle_arcs(n_arcs, max_pieces: int, key: str = "collision.handle_arcs") -> None:
  """Raises ValueError naming `key` unless `n_arcs` is 0 (off) or an integer
  in [2, max_pieces - 1] (the handle's pieces and at least one for the rest)."""
  if n_arcs != 0 and not (isinstance(n_arcs, int) and 2 <= n_arcs <= max_pieces - 1):
    raise ValueError(f"{key}={n_arcs!r}: must be 0 (off) or an integer in "
                     f"[2, max_pieces - 1 = {max_pieces - 1}]")


def _pack_with_loop_handle(mesh: trimesh.Trimesh, handle_faces: np.ndarray,
                           pieces: list[np.ndarray], n_arcs: int, cfg: ConfigDict
                           ) -> dict[str, np.ndarray] | None:
  """The packed pieces and boxes with the handle cut into `n_arcs` (see
  `build_collision`), or None when the handle is no loop."""
  loop = loop_handle_arcs(mesh, handle_faces, n_arcs)
  if loop is None:
    return None
  body_verts = np.asarray(mesh.vertices)[
      np.setdiff1d(np.arange(len(mesh.vertices)), np.unique(mesh.faces[handle_faces]))]
  rest = without_handle(pieces, mesh, handle_faces) or [body_verts]
  budget = cfg.max_pieces - n_arcs
  rest = split_loose_pieces(_merge_extra(rest, budget), budget, cfg.split_min_gain)
  return pack_pieces(rest + loop["pieces"], cfg.max_pieces, cfg.max_piece_verts,
                     cfg.min_box_half, keep_out=loop["opening"], frame=loop["frame"])


def build_collision(mesh: trimesh.Trimesh, face_part: np.ndarray | None, cfg: ConfigDict,
                    mass_cfg: ConfigDict, cache_dir: pathlib.Path | None = None,
                    name: str = "mesh", pieces: list[np.ndarray] | None = None,
                    handle_part: int | None = None
                    ) -> tuple[dict[str, np.ndarray], str]:
  """All `collision.npz` arrays for one object (see the module docstring).

  Args:
    mesh: the watertight object mesh (object frame, metres).
    face_part: `(F,)` part labels or None.
    cfg: the `collision` config section. mass_cfg: the `mass` section.
    cache_dir: where CoACD results are cached (None: no cache).
    name: the object's name for warnings.
    pieces: precomputed convex pieces (`(Vi, 3)` each, object frame), e.g. the
      CoACD pieces shipped with DexGraspNet; None: decompose per `cfg.method`.
    handle_part: the index in `face_part` of the object's `handle` part, if
      it has one. With `cfg.handle_arcs` on and a loop handle, the handle is
      `loop_handle_arcs`' pieces and the rest of the budget goes to the other
      pieces without their handle points (`without_handle`); a failure there
      warns and keeps the default proxies.

  Returns:
    (arrays, method): the arrays and the decomposition method that was used.
  """
  if pieces is not None and len(pieces) > 0:
    method = "source_pieces"
  else:
    pieces, method = convex_pieces(mesh, face_part, cfg, cache_dir, name)
  arrays = None
  n_arcs = cfg.get("handle_arcs", 0)
  check_handle_arcs(n_arcs, cfg.max_pieces)
  if n_arcs > 0 and face_part is not None and handle_part is not None:
    try:
      arrays = _pack_with_loop_handle(mesh, np.asarray(face_part) == handle_part,
                                      pieces, n_arcs, cfg)
    except Exception as e:  # the default proxies are still a valid object
      warn(f"{name}: handle arcs failed ({e}); keeping the default proxies")
  if arrays is None:
    pieces = _merge_extra(pieces, cfg.max_pieces)
    pieces = split_loose_pieces(pieces, cfg.max_pieces, cfg.split_min_gain)
    arrays = pack_pieces(pieces, cfg.max_pieces, cfg.max_piece_verts, cfg.min_box_half)
  arrays.update(mass_properties(mesh, mass_cfg.density, mass_cfg.min_mass, mass_cfg.max_mass))
  return arrays, method
