"""Offline part proposals from geometry alone (never from ground-truth labels).

The mesh is cut into at most `max_parts` candidate parts by four cues:

1. Principal-axis slicing: the surface is sampled and sliced along each of its
   three principal axes; per slice the cross-section is summarised by its width
   and its two principal extents. Where that profile jumps (a bottle's shoulder,
   a hammer's head, a knife's blade) the object is cut; the axis whose cuts are
   strongest wins.
2. Protrusions: on the main round segment, faces that stand out radially far
   beyond the slice's median radius and form a connected patch (a mug's handle,
   a kettle's spout, a pan's handle seen along its axis) become their own part;
   so does a piece hanging off a narrow neck that carries a head (a spray
   bottle's trigger), measured about the body's axis.
3. Overhangs: on a standing object, downward-facing surface high up and
   centred on its axis is the underside of a lid or cap resting on what is
   below (a box's lid, a jar's lid, a bottle's cap over its neck), which the
   profile barely shows; it cuts there.
4. End caps: an object that is still one part is split into its side and the
   flat caps at its ends (a can's top and bottom), along its standing axis
   when no axis has a cut (a plain box).

An object much longer than it is wide (a flashlight) is sliced along its length
only. Parts are named by shape and position (body, handle, head, neck, cap,
stem, bowl, base, lid, blade, shaft, tip, spout, nozzle, trigger, top, bottom). Per-view boxes come from projecting
each part's faces into the rendered views through `face_index` (which face every
pixel sees), so a box covers only the visible pixels of that part.
"""

from __future__ import annotations

from typing import Any, Mapping, NamedTuple

import numpy as np
import trimesh

from second_grasp_jax import config as config_lib
from second_grasp_jax.contact import camera, proposals, segment


def _pca(points: np.ndarray, weights: np.ndarray):
  mean = (points * weights[:, None]).sum(0) / weights.sum()
  centred = points - mean
  cov = (centred * weights[:, None]).T @ centred / weights.sum()
  evals, evecs = np.linalg.eigh(cov)
  return mean, evecs[:, ::-1].T, evals[::-1]  # rows: major -> minor


def _extents(q: np.ndarray) -> np.ndarray:
  """Robust (5-95 %) extents (2,) of 2D points along the two fixed axes."""
  lo, hi = np.quantile(q, [0.05, 0.95], axis=0)
  return hi - lo


def _profile(t, q, bins):
  """Per-slice log extents (S, 2) (larger first) and sample counts (S,)."""
  n = len(bins) - 1
  idx = np.clip(np.digitize(t, bins) - 1, 0, n - 1)
  feats = np.full((n, 2), np.nan)
  counts = np.bincount(idx, minlength=n)
  for s in range(n):
    sel = idx == s
    if sel.sum() < 8:
      continue
    ext = np.sort(_extents(q[sel]))[::-1]
    feats[s] = np.log(ext + 1e-5)
  return feats, counts, idx


def _cuts_along(t, q, cfg, n_samples, max_parts=None, min_slices=2):
  """Greedy profile cuts along one axis -> (cut bin indices, strengths, idx)."""
  bins = np.linspace(t.min() - 1e-9, t.max() + 1e-9, cfg.slices + 1)
  feats, counts, idx = _profile(t, q, bins)
  # Fill empty slices with the previous profile (gaps inside one part).
  for s in range(1, len(feats)):
    if np.isnan(feats[s, 0]):
      feats[s] = feats[s - 1]
  for s in range(len(feats) - 2, -1, -1):
    if np.isnan(feats[s, 0]):
      feats[s] = feats[s + 1]
  if np.isnan(feats).any():
    return [], [], idx
  # Jump between slices s and s + 1: the larger change of the two extents (a
  # blade is as wide as its handle but far thinner), comparing the mean of two
  # slices on each side, so noise averages out and a cut that falls mid-slice
  # is not split in two.
  S = len(feats)
  jumps = np.zeros(S - 1)
  for s in range(S - 1):
    a = feats[max(s - 1, 0):s + 1].mean(0)
    b = feats[s + 1:min(s + 3, S)].mean(0)
    jumps[s] = np.max(np.abs(b - a))
  # Noise-adaptive threshold: a cut must stand well above the profile's jitter.
  threshold = max(np.log1p(cfg.jump_ratio), 4.0 * float(np.median(jumps)))
  min_count = cfg.min_part_fraction * n_samples
  chosen, strengths = [], []
  for s in np.argsort(-jumps):
    if jumps[s] < threshold or len(chosen) + 1 >= (max_parts or cfg.max_parts):
      break
    if any(abs(s - c) < 2 for c in chosen):
      continue
    edges = sorted(chosen + [s])
    bounds = [0] + [e + 1 for e in edges] + [S]
    sizes = [counts[bounds[k]:bounds[k + 1]].sum() for k in range(len(bounds) - 1)]
    if min(sizes) < min_count or min(np.diff(bounds)) < min_slices:
      continue
    chosen.append(int(s))
    strengths.append(float(jumps[s]))
  order = np.argsort(chosen)
  return [chosen[k] for k in order], [strengths[k] for k in order], idx


def _face_adjacency_components(mesh: trimesh.Trimesh, faces: np.ndarray):
  """Connected components (lists of face ids) of a face subset."""
  import scipy.sparse as sp
  import scipy.sparse.csgraph as csgraph
  if faces.size == 0:
    return []
  local = -np.ones(len(mesh.faces), np.int64)
  local[faces] = np.arange(len(faces))
  adj = mesh.face_adjacency
  keep = (local[adj[:, 0]] >= 0) & (local[adj[:, 1]] >= 0)
  a = local[adj[keep]]
  g = sp.coo_matrix((np.ones(len(a)), (a[:, 0], a[:, 1])),
                    shape=(len(faces), len(faces)))
  n, labels = csgraph.connected_components(g, directed=False)
  return [faces[labels == k] for k in range(n)]


def _circle_fit(q: np.ndarray, iters: int = 4, tol: float = 0.2
                ) -> tuple[np.ndarray, float, float]:
  """Trimmed algebraic (Kasa) circle fit of 2D points: (centre (2,), radius,
  fraction of the points within `tol` (20 %) of the radius).

  Points far off the current circle (a handle beside a body) are dropped and the
  fit repeated, so the centre follows the majority, round part.
  """
  keep = np.ones(len(q), bool)
  centre, radius = np.median(q, 0), 0.0
  for _ in range(iters):
    x, y = q[keep, 0], q[keep, 1]
    A = np.stack([x, y, np.ones_like(x)], 1)
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    centre = sol[:2] / 2
    radius = float(np.sqrt(max(sol[2] + centre @ centre, 0.0)))
    r = np.linalg.norm(q - centre, axis=1)
    new_keep = np.abs(r - radius) < 0.2 * max(radius, 1e-9)
    if new_keep.sum() < 8:
      break
    keep = new_keep
  r = np.linalg.norm(q - centre, axis=1)
  inliers = float(np.mean(np.abs(r - radius) < tol * max(radius, 1e-9)))
  return centre, radius, inliers


def _roundness(q: np.ndarray) -> float:
  """Share of 2D cross-section points (N, 2) within 10 % of a fitted circle's
  radius: about 1 for a round body, well under for a box or a spray head."""
  return _circle_fit(q, tol=0.1)[2]


def _mean_direction(offsets: np.ndarray, weights: np.ndarray) -> np.ndarray:
  """Weighted mean (2,) of the unit vectors of 2D `offsets` (N, 2) from an
  axis: its length is near 1 for faces all on one side (a handle), near 0 for
  faces all around (a rim, a ring)."""
  unit = offsets / np.maximum(np.linalg.norm(offsets, axis=1), 1e-12)[:, None]
  return (unit * weights[:, None]).sum(0) / weights.sum()


def _protrusions(mesh, points, normals, centroids, areas, cfg):
  """Connected patches standing out from an upright round body.

  Per horizontal slice, the body's centre and radius are the medians of the
  surface samples; faces beyond 1.3 x that radius are candidates. A patch counts
  when it is large enough, sits on one side of the body, and its slices have
  about the body's typical radius (so a hammer's head, which is the whole of its
  slices, is not a protrusion of its handle).

  Returns:
    [(face ids, strength, on_neck)], largest first; on_neck: most of the patch
    hangs off a narrow neck above the body (`_neck_radii`; a spray trigger).
  """
  z = points[:, 2]
  n = cfg.slices
  bins = np.linspace(z.min() - 1e-9, z.max() + 1e-9, n + 1)
  bin_pts = np.clip(np.digitize(z, bins) - 1, 0, n - 1)
  centres = np.zeros((n, 2))
  med_r = np.zeros(n)
  round_s = np.zeros(n)  # how well a circle explains the slice (1 = a ring)
  flat = []
  side = np.abs(normals[:, 2]) < 0.7  # side walls: flat caps would bias radii
  for s in range(n):
    sel = (bin_pts == s) & side
    if sel.sum() >= 12:
      centres[s], _, round_s[s] = _circle_fit(points[sel, :2])
      med_r[s] = np.median(np.linalg.norm(points[sel, :2] - centres[s], axis=1))
      ext = np.sort(_extents(points[sel, :2]))
      flat.append(ext[0] / max(ext[1], 1e-9))
  if not flat or (med_r > 0).sum() < 3:
    return []
  body_r = float(np.median(med_r[med_r > 0]))
  bin_face = np.clip(np.digitize(centroids[:, 2], bins) - 1, 0, n - 1)
  d = centroids[:, :2] - centres[bin_face]
  r_face = np.linalg.norm(d, axis=1)
  # Body slices: round (a mug's ring with its handle still fits a circle well; a
  # knife's blade does not) and of about the body's radius.
  is_body = (med_r > 0.6 * body_r) & (med_r < 1.6 * body_r) & (round_s > 0.6)
  body_centre = np.median(centres[is_body], 0) if is_body.any() else np.zeros(2)
  # Slices beyond the body (a pan handle rising past the rim) count entirely
  # when they sit off the body's axis; on-axis ones (a hammer's head) do not.
  off_axis = (~is_body & (med_r > 0)
              & (np.linalg.norm(centres - body_centre, axis=1) > body_r))
  body_slice = is_body[bin_face]
  neck_r = _neck_radii(points, normals, bin_pts, is_body, body_centre, body_r)
  r_axis = np.linalg.norm(centroids[:, :2] - body_centre, axis=1)
  on_neck = ((neck_r[bin_face] > 0) & ~body_slice
             & (r_axis > 1.4 * neck_r[bin_face] + 0.05 * body_r))
  out = np.flatnonzero((body_slice & (r_face > 1.15 * med_r[bin_face] + 0.05 * body_r))
                       | off_axis[bin_face] | on_neck)
  d = np.where(body_slice[:, None], d, centroids[:, :2] - body_centre)
  r_face = np.linalg.norm(d, axis=1)
  total = areas.sum()
  patches = []  # [faces, mean direction from the body's axis (2,)]
  for c in _face_adjacency_components(mesh, out):
    heading = _mean_direction(d[c], areas[c])
    if np.linalg.norm(heading) < 0.5:  # not one-sided: a rim, not a handle
      continue
    heading = heading / np.linalg.norm(heading)
    # Patches leaving the body the same way are one part: a pan's handle can
    # come out in two pieces, which were named "handle" and "spout".
    same = [p for p in patches if heading @ p[1] > np.cos(np.radians(45))]
    if same:
      same[0][0] = np.concatenate([same[0][0], c])
    else:
      patches.append([c, heading])
  found = []
  for c, _ in patches:
    neck = float(areas[c][on_neck[c]].sum() / areas[c].sum()) > 0.5
    # A piece off a neck stands out from a thin ring, so it is clearly a part
    # even when small: the triggers found on the gpu preset's spray bottles
    # are 1.48-2.48 % of the surface (the rest lies beside the head, in its slice).
    if areas[c].sum() < cfg.min_part_fraction * total * (0.5 if neck else 1.0):
      continue
    reach = float(np.max(r_face[c]) / body_r)
    found.append((c, float(np.log(max(reach, 1.0)) + 0.3), neck))
  found.sort(key=lambda x: -areas[x[0]].sum())
  return found


# A slice is a neck when this share of its side samples lies within 20 % of
# one radius about the body's axis; the neck slices of the gpu preset's spray
# bottles, with the trigger beside them, score 0.56-1.00.
NECK_ROUND = 0.5
# The neck ends at the first slice with this share of its samples facing down:
# the underside of what sits on it (on those spray bottles the slice ending the
# neck scores 0.42-0.66, the neck slices 0.00-0.10).
NECK_END_DOWN = 0.2


def _neck_radii(points: np.ndarray, normals: np.ndarray, bin_pts: np.ndarray,
                is_body: np.ndarray, centre: np.ndarray, body_r: float
                ) -> np.ndarray:
  """Per slice (n,), the radius of the narrow round neck above the body, or 0.

  The neck is the run of slices right above the body's top slice (after at
  most two of its shoulder) that are narrow (under 0.6 of the body's radius)
  and round about the body's axis (`NECK_ROUND`), ending below a slice that
  faces down (`NECK_END_DOWN`: what the neck carries); all zeros otherwise. A circle fit fails on a neck with a
  trigger hanging beside it (the trigger holds a third of the samples and
  drags the circle onto it), so the neck is measured about the body's own
  axis: its radius is the lower quartile of the samples' distances from it
  (the neck is most of them and the nearest).

  Args:
    points: (N, 3) surface samples; normals: (N, 3) theirs; bin_pts: (N,)
      their slices; is_body: (n,) body slices; centre: (2,) the body's axis;
      body_r: its radius (m).
  """
  n = len(is_body)
  out = np.zeros(n)
  if not is_body.any():
    return out
  side = np.abs(normals[:, 2]) < 0.7
  shoulder, carries = 0, False
  for s in range(int(np.flatnonzero(is_body).max()) + 1, n):
    sel = bin_pts == s
    if not sel.any():
      break
    if np.mean(normals[sel, 2] < -0.7) >= NECK_END_DOWN:
      carries = True
      break
    r = np.linalg.norm(points[sel & side, :2] - centre, axis=1)
    neck = float(np.quantile(r, 0.25)) if len(r) >= 12 else 0.0
    if not 0.15 * body_r < neck < 0.6 * body_r:
      if out.any() or shoulder == 2:
        break
      shoulder += 1
      continue
    if np.mean(np.abs(r - neck) < 0.2 * neck) < NECK_ROUND:
      break
    out[s] = neck
  # Only a neck that carries something (a head) counts: the narrow top of a
  # kettle, which its handle and spout rise past, ends at the object's top.
  return out if carries else np.zeros(n)


def _merge_small_slices(bounds: list[int], strengths: list[float],
                        bin_face: np.ndarray, face_weight: np.ndarray,
                        min_area: float) -> tuple[list[int], list[float]]:
  """Drops cuts until every slice's faces hold at least `min_area`.

  Args:
    bounds: slice k spans bins [bounds[k], bounds[k + 1]); len = slices + 1.
    strengths: strength of each inner bound (bounds[1:-1]).
    bin_face: (F,) slicing bin of each face; face_weight: (F,) its area (0 for
      faces that belong to no slice).
  Returns:
    (bounds, strengths) with each smallest slice merged across its weaker cut.
  """
  bounds, strengths = list(bounds), list(strengths)
  while len(bounds) > 2:
    area = [face_weight[(bin_face >= bounds[k]) & (bin_face < bounds[k + 1])].sum()
            for k in range(len(bounds) - 1)]
    k = int(np.argmin(area))
    if area[k] >= min_area:
      break
    left = strengths[k - 1] if k > 0 else np.inf
    right = strengths[k] if k < len(strengths) else np.inf
    cut = k - 1 if left <= right else k  # index into strengths
    del bounds[cut + 1], strengths[cut]
  return bounds, strengths


# Overhangs: downward-facing surface (normal within ~25 deg of straight down)
# high on a standing object, centred on its axis, is the underside of what
# sits on it (a box lid's lip, a jar's lid, a bottle's cap over its neck),
# where the profile barely changes. Each such ring of at least
# OVERHANG_MIN_AREA of the surface (on the gpu preset's objects the downward
# surface above a quarter of the height is 1.0-3.4 % on boxes, 0.25-1.4 % on
# jars, 0.19-0.78 % on bottles), above OVERHANG_MIN_HEIGHT of the height and
# centred within OVERHANG_CENTRED of the object's width, cuts.
OVERHANG_MIN_AREA = 0.002
OVERHANG_MIN_HEIGHT = 0.25
OVERHANG_CENTRED = 0.25
OVERHANG_STRENGTH = 0.3  # a clear boundary, but not a profile jump


def _overhang_cuts(t_face: np.ndarray, height: np.ndarray, down: np.ndarray,
                   q_face: np.ndarray, areas: np.ndarray, bins: np.ndarray,
                   width: float) -> list[int]:
  """Cut indices (boundary below bin c + 1, as `_cuts_along`) at the heights
  of centred overhang rings.

  Args:
    t_face: (F,) face centroid along the (upward) slicing axis.
    height: (F,) face centroid height as a share of the object's height
      (world z: the principal axis of a pan with its handle leans).
    down: (F,) bool, faces facing down (protrusions excluded).
    q_face: (F, 2) face centroid across the axis, relative to the object's
      mean.
    areas: (F,) face areas.
    bins: (S + 1,) slicing bin edges along the axis.
    width: the object's larger extent across the axis (m).
  """
  total = areas.sum()
  level = down & (height > OVERHANG_MIN_HEIGHT)
  if areas[level].sum() < OVERHANG_MIN_AREA * total:
    return []
  # Group the downward faces by the bin edge nearest their height, and runs of
  # neighbouring edges together: one ring can straddle two.
  edge = np.clip(np.rint(np.interp(t_face, bins, np.arange(len(bins)))), 1,
                 len(bins) - 2).astype(int)
  present = np.unique(edge[level])
  runs = np.split(present, np.flatnonzero(np.diff(present) > 1) + 1)
  cuts = []
  for run in runs:
    sel = level & np.isin(edge, run)
    a = areas[sel]
    if a.sum() < OVERHANG_MIN_AREA * total:
      continue
    centre = (q_face[sel] * a[:, None]).sum(0) / a.sum()
    # Around the axis, not beside it: a ring's or a disk's faces point every
    # way from the centre (near 0), the underside of a kettle's handle arching
    # over its lid one way (near 1).
    one_sided = np.linalg.norm(_mean_direction(q_face[sel], a))
    if np.linalg.norm(centre) <= OVERHANG_CENTRED * width and one_sided < 0.5:
      per_edge = [areas[level & (edge == e)].sum() for e in run]
      cuts.append(int(run[int(np.argmax(per_edge))]) - 1)
  return cuts


# A profile jump this large (log of the extent ratio) is a clear cut: the
# vertical axis wins with one, and an overhang beside one adds nothing.
CLEAR_JUMP = float(np.log(1.4))


class _SlicingAxis(NamedTuple):
  """One principal axis and the cuts along it (`segment_mesh`)."""
  axis: np.ndarray      # (3,) unit, pointing up when roughly vertical
  others: np.ndarray    # (2, 3) the two axes across it
  t: np.ndarray         # (N,) samples' coordinates along it
  cuts: list[int]       # cut after bin c, ascending (as `_cuts_along`)
  strengths: list[float]
  n_overhangs: int      # how many of the cuts are overhangs


def _with_overhang_cut(cuts: list[int], strengths: list[float], c: int,
                       max_parts: int) -> tuple[list[int], list[float]] | None:
  """`cuts` and `strengths` with the overhang cut `c` merged in, or None.

  A clear profile jump at the overhang already makes the cut (a wine glass's
  bowl over its stem): None. A weak one near it, smeared over two slices on
  each side, gives way to the overhang's exact height, and so does any cut
  just above it: what rests on the ring starts there (the filled top face of
  a box's lid narrows the profile two slices up). None too when the cut would
  exceed `max_parts` parts.
  """
  clear = [x >= CLEAR_JUMP for x in strengths]
  if any(clear[j] and c - 1 <= k <= c for j, k in enumerate(cuts)):
    return None
  near = {j for j, k in enumerate(cuts)
          if c < k <= c + 2 or (abs(c - k) <= 2 and not clear[j])}
  if not near and len(cuts) + 1 >= max_parts:
    return None
  kept = [(k, x) for j, (k, x) in enumerate(zip(cuts, strengths)) if j not in near]
  merged = sorted(kept + [(c, OVERHANG_STRENGTH)])
  return [k for k, _ in merged], [x for _, x in merged]


# An object this many times longer along its major axis than across is sliced
# along that axis only (`segment_mesh`).
ELONGATION = 2.5


def segment_mesh(mesh: trimesh.Trimesh, cfg: config_lib.ConfigDict | None = None
                 ) -> tuple[np.ndarray, list[dict]]:
  """Cuts a mesh into candidate parts from its geometry.

  Args:
    mesh: the object (object frame, z up).
    cfg: the `geometric` section of `proposals.default_config()`.

  Returns:
    face_segment: (F,) int32 part index per face.
    parts: per part a dict with `name`, `kind` ("slice" | "protrusion" |
      "cap"), `area_fraction`, `strength` (how clear its boundary is, >= 0),
      `top_height` (m from the mesh's lowest point to the part's highest);
      slices also `width` and `length` (m; median larger cross-section
      extent, length along the slicing axis), `flatness` (smaller / larger
      extent) and `roundness` (`_roundness`, median over its slices).
  """
  cfg = cfg or proposals.default_config().geometric
  areas = np.asarray(mesh.area_faces, np.float64)
  total = areas.sum()
  if not total > 0:
    raise ValueError("mesh has zero surface area")
  n_samples = 6000
  rng = np.random.default_rng(cfg.seed)
  face_ids = rng.choice(len(areas), size=n_samples, p=areas / total)
  bary = rng.random((n_samples, 2))
  flip = bary.sum(1) > 1
  bary[flip] = 1 - bary[flip]
  tri = np.asarray(mesh.triangles)[face_ids]
  points = (tri[:, 0] + bary[:, :1] * (tri[:, 1] - tri[:, 0])
            + bary[:, 1:] * (tri[:, 2] - tri[:, 0]))
  centroids = np.asarray(mesh.triangles_center)

  # 1. Protrusions from an upright round body (handles, spouts), found first so
  # they do not disturb the slicing profile.
  normals = np.asarray(mesh.face_normals)[face_ids]
  protrusions = _protrusions(mesh, points, normals, centroids, areas, cfg)
  in_protrusion = np.zeros(len(areas), bool)
  for c, _, _ in protrusions:
    in_protrusion[c] = True
  rest = ~in_protrusion[face_ids]
  if rest.sum() < 0.2 * n_samples:
    protrusions, rest = [], np.ones(n_samples, bool)
    in_protrusion[:] = False
  pts = points[rest]
  mean, axes, _ = _pca(pts, np.ones(len(pts)))
  protrusions = protrusions[:max(cfg.max_parts - 1, 0)]  # they go first
  slice_parts = max(cfg.max_parts - len(protrusions), 1)

  # 2. Slice the rest along the axis with the clearest cuts; the vertical axis
  # wins whenever it has a strong cut (objects stand in their natural pose).
  candidates: list[_SlicingAxis] = []
  face_normals = np.asarray(mesh.face_normals)
  z_verts = np.asarray(mesh.vertices)[:, 2]
  height = (centroids[:, 2] - z_verts.min()) / max(np.ptp(z_verts), 1e-9)
  for a in range(3):
    axis = axes[a]
    if abs(axis[2]) > 0.5 and axis[2] < 0:
      axis = -axis  # vertical axes point up, so "top" means top
    others = np.stack([axes[(a + 1) % 3], axes[(a + 2) % 3]])
    t = (pts - mean) @ axis
    q = (pts - mean) @ others.T
    # Across a round body the chords shrink fast at both ends: demand longer
    # parts from horizontal axes so those ends are not taken for parts.
    upright = abs(axis[2]) > 0.8
    min_slices = 2 if upright else 3
    cuts, strengths, _ = _cuts_along(t, q, cfg, len(pts), slice_parts, min_slices)
    n_overhangs = 0
    if upright:  # standing: lids and caps overhang what they sit on
      bins = np.linspace(t.min() - 1e-9, t.max() + 1e-9, cfg.slices + 1)
      down = (face_normals[:, 2] < -0.9) & ~in_protrusion
      for c in _overhang_cuts((centroids - mean) @ axis, height, down,
                              (centroids - mean) @ others.T, areas, bins,
                              float(np.max(_extents(q)))):
        added = _with_overhang_cut(cuts, strengths, c, slice_parts)
        if added is not None:
          (cuts, strengths), n_overhangs = added, n_overhangs + 1
    candidates.append(_SlicingAxis(axis, others, t, cuts, strengths, n_overhangs))
  vertical = [c for c in candidates if abs(c.axis[2]) > 0.8
              and (max(c.strengths, default=0.0) >= CLEAR_JUMP or c.n_overhangs)]
  # An elongated object (a flashlight, standing or lying) is cut along its
  # length only: across a round cross-section the chords shrink to nothing at
  # both ends, which reads as strong cuts that slice off its sides.
  spans = np.ptp((pts - mean) @ axes.T, axis=0)
  if spans[0] > ELONGATION * max(spans[1], spans[2]):
    best = candidates[0]
  elif vertical:
    best = vertical[0]
  elif not any(c.cuts for c in candidates) or (protrusions and all(
      k < 3 or k >= cfg.slices - 4 for c in candidates for k in c.cuts)):
    # No cut anywhere (a plain box), or a handle came off an upright round
    # body (a mug) and the only cuts are at the ends of a horizontal axis,
    # where the round body's chords shrink: keep the standing axis. Across it
    # those cuts slice off a side, and a box's end caps would be two of its
    # sides. (A pan's handle, cut well inside its axis, stays a slice.)
    best = max(candidates, key=lambda c: abs(c.axis[2]))
  else:
    best = max(candidates, key=lambda c: sum(c.strengths))
  axis, others, t, cuts, strengths = best.axis, best.others, best.t, best.cuts, best.strengths
  bins = np.linspace(t.min() - 1e-9, t.max() + 1e-9, cfg.slices + 1)
  t_face = (centroids - mean) @ axis
  bounds = [0] + [c + 1 for c in cuts] + [cfg.slices]

  bin_face = np.clip(np.digitize(t_face, bins) - 1, 0, cfg.slices - 1)
  # The cuts were sized on area samples, but faces join the slice of their
  # centroid: a blade's few long triangles can leave its tip slice with almost
  # no faces. Enforce the minimum part size on the faces as well.
  bounds, strengths = _merge_small_slices(
      bounds, strengths, bin_face, np.where(in_protrusion, 0.0, areas),
      cfg.min_part_fraction * total)
  face_segment = np.zeros(len(areas), np.int32)
  for k in range(len(bounds) - 1):
    face_segment[(bin_face >= bounds[k]) & (bin_face < bounds[k + 1])] = k
  parts = []
  for k in range(len(bounds) - 1):
    edge_strengths = ([strengths[k - 1]] if k > 0 else []) + (
        [strengths[k]] if k < len(strengths) else [])
    parts.append({"kind": "slice", "strength": max(edge_strengths, default=0.0),
                  "bins": (bounds[k], bounds[k + 1])})

  # Slice features of each part (for naming).
  bin_pts = np.clip(np.digitize(t, bins) - 1, 0, cfg.slices - 1)
  q_pts = (pts - mean) @ others.T
  slice_len = (bins[-1] - bins[0]) / cfg.slices
  for k, part in enumerate(parts):
    lo, hi = part["bins"]
    cross = [q_pts[bin_pts == s] for s in range(lo, hi)]
    cross = [q for q in cross if len(q) >= 8]  # each slice's 2D cross-section
    per_slice = [np.sort(_extents(q))[::-1] for q in cross]
    roundness = [_roundness(q) for q in cross]
    ext = np.median(per_slice, 0) if per_slice else np.ones(2) * 1e-6
    part.update(width=float(ext[0]), length=(hi - lo) * slice_len,
                flatness=float(ext[1] / max(ext[0], 1e-9)),
                roundness=float(np.median(roundness)) if roundness else 0.0)
  slice_area = [areas[(face_segment == k) & ~in_protrusion].sum()
                for k in range(len(parts))]
  main = int(np.argmax(slice_area))
  for c, strength, neck in protrusions:
    face_segment[c] = len(parts)
    parts.append({"kind": "protrusion", "strength": strength, "on_neck": neck})

  # 3. One part only: split off flat end caps.
  if len(parts) == 1:
    normals = np.asarray(mesh.face_normals) @ axis
    span = t.max() - t.min()
    top = (normals > 0.9) & (t_face > t.max() - 0.1 * span)
    bottom = (normals < -0.9) & (t_face < t.min() + 0.1 * span)
    for name, sel in (("top", top), ("bottom", bottom)):
      if areas[sel].sum() >= cfg.min_part_fraction * total:
        face_segment[sel] = len(parts)
        parts.append({"kind": "cap", "strength": 0.3, "end": name})

  z = np.asarray(mesh.vertices)[:, 2]
  face_top = z[np.asarray(mesh.faces)].max(1) - z.min()
  for k, part in enumerate(parts):
    part["area_fraction"] = float(areas[face_segment == k].sum() / total)
    part["top_height"] = float(face_top[face_segment == k].max(initial=0.0))
  vertical = abs(axis[2]) > 0.5
  _name_parts(parts, main, vertical)
  face_segment, parts = _merge_same_names(face_segment, parts)
  for part in parts:
    part.pop("bins", None)
  return face_segment, parts


# m: a long main part wider than this (the larger cross-section extent) is a
# body, not a handle a hand wraps: on the gpu preset's objects the long main
# parts of bottles and spray bottles are 5.6-8.0 cm across, those of hammers,
# knives, screwdrivers and spatulas 1.6-3.3 cm.
MAX_HANDLE_WIDTH = 0.05
# A main part whose cross-sections are this round (`_roundness`, median over
# its slices) is a round body (ranges below: scripts/part_names.py --features).
ROUND = 0.9
# A piece above a standing round body flatter than this (smaller / larger
# cross-section extent) is a spray bottle's nozzle, not a lid or a cap.
MAX_NOZZLE_FLATNESS = 0.47


def _name_parts(parts: list[dict], main: int, vertical: bool) -> None:
  """Names parts in place by shape and position along the slicing axis."""
  slices = [k for k, p in enumerate(parts) if p["kind"] == "slice"]
  n = len(slices)
  body = parts[main]
  elongated = lambda p: p.get("length", 0) > 2.5 * max(p.get("width", 1), 1e-9)
  body_elongated = elongated(body) and body["width"] < MAX_HANDLE_WIDTH
  round_body = body.get("roundness", 0.0) >= ROUND
  wider = [k for k in slices if parts[k]["width"] > 1.3 * body["width"]]
  protrusions = [p for p in parts if p["kind"] == "protrusion"]
  tool_protrusions = body_elongated and bool(protrusions)
  # A round tube ending in a wider round piece (a flashlight and its head) is
  # a body, not a handle: a hammer's handle and head are not round.
  round_head = None
  if body_elongated and round_body:
    ends = [k for k in (slices[0], slices[-1]) if k != main
            and parts[k].get("roundness", 0.0) >= ROUND
            and parts[k]["width"] > 1.1 * body["width"]]
    round_head = max(ends, key=lambda k: parts[k]["width"], default=None)
  head_slices = set()
  if round_head is not None:  # the head's flaring start too
    a, b = sorted((slices.index(main), slices.index(round_head)))
    head_slices = set(slices[a + 1:b + 1])
  # A knife's blade can hold more surface than its handle: a flat elongated main
  # part is a blade when a rounder elongated part (the handle) lies beside it.
  handle = None
  if body_elongated and body["flatness"] < 0.2:
    rounder = [k for k in slices if k != main and parts[k]["flatness"] >= 0.2
               and elongated(parts[k])]
    handle = max(rounder, key=lambda k: parts[k]["length"], default=None)
  for pos, k in enumerate(slices):
    p = parts[k]
    at_end = pos in (0, n - 1)
    top = pos == n - 1
    if k == main:
      p["name"] = ("blade" if handle is not None else
                   "body" if round_head is not None else
                   "handle" if body_elongated and (wider or n > 1 or tool_protrusions)
                   else "body")
      continue
    if k == handle:
      p["name"] = "handle"
      continue
    if k in head_slices:
      p["name"] = "head"
      continue
    if handle is not None and p["flatness"] < 0.2:
      p["name"] = "tip"  # the blade's narrowing end
      continue
    if body_elongated and p["flatness"] < 0.2 and p["width"] > 0.5 * body["width"]:
      p["name"] = "blade"  # off a handle; a mug's flat side slice is not one
    elif p["width"] > 1.3 * body["width"]:
      p["name"] = "head" if body_elongated else (
          "lid" if top and vertical else "base" if pos == 0 and vertical else "rim")
    elif p["width"] < 0.77 * body["width"]:
      between = 0 < pos < n - 1
      if between:
        below = parts[slices[pos - 1]]
        p["name"] = "stem" if below["width"] > 2 * p["width"] and pos - 1 == 0 \
            and below["length"] < 0.5 * body["length"] else "neck"
      elif elongated(p):
        # A long narrow piece under a standing round body is what it stands
        # on (a wine glass's stem, its flat foot merged in), not a handle.
        p["name"] = ("shaft" if body_elongated else
                     "stem" if vertical and k < main and round_body else "handle")
      elif top and vertical and slices[pos - 1] == main:
        p["name"] = "lid"  # a kettle's lid sits on its body; a bottle's cap on a neck
      else:
        p["name"] = "cap" if top else "tip" if body_elongated else "base"
      # An end piece past a narrow one is a tip or a cap, unless it is long
      # itself (a screwdriver's shaft past the handle's narrowing).
      if (at_end and pos > 0 and not elongated(p)
          and parts[slices[pos - 1]]["width"] < 0.77 * body["width"]):
        p["name"] = "tip" if body_elongated else "cap"
    else:
      p["name"] = ("lid" if top and vertical else "base" if pos == 0 and vertical
                   else "middle" if 0 < pos < n - 1 else "end")
  if vertical and not body_elongated:
    main_pos = slices.index(main)
    # A vessel on a stem (a wine glass) is a bowl, the narrowing between the
    # stem and the widest part included.
    stems = [pos for pos, k in enumerate(slices) if parts[k]["name"] == "stem"]
    if stems and stems[0] < main_pos and round_body:
      for k in slices[stems[0] + 1:main_pos + 1]:
        parts[k]["name"] = "bowl"
    # The taper from a round body to a much narrower piece above (a bottle's
    # shoulder) is still the body: what narrows after it is the neck.
    up = main_pos + 1
    if (round_body and up < n - 1 and parts[slices[up]]["name"] in ("neck", "middle")
        and parts[slices[up]]["width"] >= 0.6 * body["width"]
        and parts[slices[up]]["width"] > 1.3 * parts[slices[up + 1]]["width"]):
      parts[slices[up]]["name"] = body["name"]
    # A flat top piece on a round body (a spray bottle's head, flat across
    # its trigger and outlet) is its nozzle; lids and caps are round.
    if round_body:
      for k in slices[main_pos + 1:]:
        if parts[k]["flatness"] < MAX_NOZZLE_FLATNESS:
          parts[k]["name"] = "nozzle"
  nozzle = any(p.get("name") == "nozzle" for p in parts if p["kind"] == "slice")
  others = [p for p in protrusions if not (p.get("on_neck") and nozzle)]
  for p in protrusions:
    if p.get("on_neck") and nozzle:
      p["name"] = "trigger"  # hanging off the neck under a spray head
  for j, p in enumerate(others):
    # Off a long thin main part (a spatula's handle) a protrusion is the
    # tool's working end, not a second handle.
    p["name"] = "blade" if tool_protrusions else ("handle", "spout", "nozzle")[min(j, 2)]
  for p in parts:
    if p["kind"] == "cap":
      p["name"] = p["end"]


def _merge_same_names(face_segment: np.ndarray, parts: list[dict]
                      ) -> tuple[np.ndarray, list[dict]]:
  """One part per name: a spatula blade found as three side protrusions, or a
  hammer head on both sides of its handle, is one part to ask for.

  Args:
    face_segment: (F,) int part index per face.
    parts: named parts (`_name_parts`), some names possibly repeated.

  Returns:
    (F,) int32 part index per face into the merged parts, and those parts (in
    order of first appearance; area fractions summed, strengths maxed; kind
    and the other fields from the largest piece).
  """
  first: dict[str, int] = {}
  largest: list[dict] = []  # per merged part, its largest piece
  totals: list[dict] = []   # per merged part, the summed / maxed fields
  new_index = np.zeros(len(parts), np.int32)
  for k, p in enumerate(parts):
    j = first.setdefault(p["name"], len(largest))
    new_index[k] = j
    if j == len(largest):
      largest.append(p)
      totals.append({f: p[f] for f in ("area_fraction", "strength", "top_height")})
      continue
    if p["area_fraction"] > largest[j]["area_fraction"]:
      largest[j] = p
    t = totals[j]
    t.update(area_fraction=t["area_fraction"] + p["area_fraction"],
             strength=max(t["strength"], p["strength"]),
             top_height=max(t["top_height"], p["top_height"]))
  merged = [dict(big, **t) for big, t in zip(largest, totals)]
  return new_index[face_segment], merged


_DESCRIPTIONS = {
    "slice": "a section of the object along its main axis",
    "protrusion": "a part sticking out from the side of the main body",
    "cap": "the flat end of the object",
}


def graspable(parts: list[dict], min_top_height: float) -> list[bool]:
  """Per part, whether its top rises `min_top_height` (m) above the object's
  lowest point; the tallest part always counts, so an object keeps one."""
  ok = [p["top_height"] >= min_top_height for p in parts]
  if parts and not any(ok):
    ok[int(np.argmax([p["top_height"] for p in parts]))] = True
  return ok


def proposals_from_segments(face_segment: np.ndarray, parts: list[dict],
                            views: Mapping[str, np.ndarray], min_pixels: int = 12,
                            min_top_height: float = 0.0) -> dict:
  """Proposal dict (schema of `proposals.py`) from a face segmentation.

  Boxes are the tight boxes of the pixels whose visible face belongs to the part
  (`views["face_index"]`); views with fewer than `min_pixels` such pixels are not
  visible for that part. Parts lower than `min_top_height` (`graspable`) are
  not proposed.
  """
  face_index = np.asarray(views["face_index"])
  pixel_part = np.where(face_index >= 0,
                        face_segment[np.maximum(face_index, 0)], -1)
  intents = []
  for k, (part, ok) in enumerate(zip(parts, graspable(parts, min_top_height))):
    if not ok:
      continue
    boxes, visibility = {}, {}
    for i, view in enumerate(camera.VIEW_NAMES):
      sel = pixel_part[i] == k
      box = segment.box_of_mask(sel) if sel.sum() >= min_pixels else None
      visibility[view] = box is not None
      if box is not None:
        boxes[view] = box
    confidence = float(np.clip(0.35 + 0.5 * np.tanh(part["strength"] / 0.6)
                               + 0.15 * min(part["area_fraction"] / 0.3, 1.0), 0, 1))
    intents.append({"part": part["name"],
                    "description": f"{part['name']}: {_DESCRIPTIONS[part['kind']]}",
                    "confidence": confidence, "visibility": visibility,
                    "boxes": boxes})
  return {"intents": intents}


class GeometricProposer(proposals.Proposer):
  """The default, offline proposer: `segment_mesh` + projected boxes."""

  name = "geometric"

  def __init__(self, cfg: config_lib.ConfigDict | None = None):
    super().__init__(cfg)
    self.last_face_segment: np.ndarray | None = None  # for evaluation/pictures

  def propose_raw(self, object_id: str, views: Mapping[str, np.ndarray],
                  mesh: Any = None) -> dict:
    if mesh is None:
      raise ValueError(f"geometric proposer needs the mesh of {object_id!r}")
    face_segment, parts = segment_mesh(mesh, self.cfg.geometric)
    if np.max(views["face_index"]) >= len(face_segment):
      raise ValueError(f"views of {object_id!r} were rendered from another mesh "
                       "(face_index out of range)")
    self.last_face_segment = face_segment
    return proposals_from_segments(face_segment, parts, views,
                                   min_top_height=self.cfg.geometric.min_top_height)
