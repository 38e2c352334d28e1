"""Semantic-Geometric Consistency Refinement (SGCR) as pure, jitted JAX functions.

The paper's module (section "Semantic-Geometric Consistency Refinement" and the
appendix "Semantic-Geometric Contact Map Generation"), on fixed-size padded arrays
so one call handles one (object, intent) and `jax.vmap` handles a batch:

1. Confidence calibration: rho = |M~| / |box|, c_bar = sigma(rho) * c, and the
   initial per-view maps S0_i = c_bar_i * M~_i.
2. Cross-view semantic refinement: every mask pixel of view i is lifted with its
   depth and re-projected into each neighbouring view j; view j supports it when
   |D_j(p_ij) - z_ij| < tau and p_ij lies in M~_j.
   S_ref_i = S0_i + sum_j alpha * c_bar_j * support_ij, then S_norm = S_ref / max
   over all views.
3. Lifting: mask pixels become object-frame points with their S_norm score and an
   outward normal; a fixed number N of them is kept (farthest-point sampling over
   a seeded random candidate set, or seeded random sampling), padding marked by
   `valid`.
4. Seeds: the top `seed_fraction` of the valid points by score (ties broken at
   random); optionally only their connected component of largest total score
   (`seed_component="largest"`, the appendix's "seed component").
5. Local convex pairs: a point is kept when the segment to at least one seed lies
   inside the object's volume, tested at `samples_per_segment` points strictly
   inside the segment (lambda = m / (M + 1), m = 1..M; the end points are on the
   surface, where "inside" is ambiguous) against the signed-distance grid of
   `volume.py`, with sdf <= `inside_tolerance_voxels * spacing` counting as inside
   (the grid's volume is the object dilated by about half a voxel, so surface
   points read sdf <= 0 and a segment along a flat face is a convex pair).
   Optionally only seeds closer than `pair_max_distance` x the object's size
   count (the appendix's "expand only to nearby candidate points").

The sigmoid of step 1: the paper writes a plain sigma(rho); with rho in [0, 1] that
only maps to [0.5, 0.73] and hardly down-weights a poor mask. We use a centred,
scaled sigmoid sigma((rho - center) / scale); `center=0, scale=1` is the paper's
literal form.

Config values are Python constants at trace time (`SgcrParams`, hashable, a static
argument); array inputs are traced.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from second_grasp_jax import config as config_lib
from second_grasp_jax.contact import camera
from second_grasp_jax.contact import volume as volume_lib

# The ring of fixed views, in angular order; "adjacent" neighbours are the two
# ring neighbours (front: left and right; left: front and back; ...).
VIEW_RING = ("front", "left", "back", "right")


def default_config() -> config_lib.ConfigDict:
  """SGCR's parameters (distances in metres, object frame)."""
  return config_lib.locked({
      # c_bar = sigma((rho - center) / scale) * c; center=0, scale=1 is the paper's
      # plain sigma.
      "sigmoid_center": 0.25,
      "sigmoid_scale": 0.1,
      # Depth-consistency threshold tau (metres) and the cross-view weight alpha.
      "tau": 0.004,
      "alpha": 0.5,
      # "adjacent": the two ring neighbours of each view; "all": every other view.
      "neighbours": "adjacent",
      "seed_fraction": 0.1,
      # "all": every top-scored point is a seed (the paper's main text);
      # "largest": only the connected component of seeds with the largest total
      # score (the appendix's "high-confidence seed component"); seeds closer
      # than seed_link_factor x the mean point spacing are connected. The
      # appendix's form is seed_component="largest", pair_max_distance=0.3: more
      # compact maps (fewer components) at a lower IoU (docs/benchmarks/contact.md).
      "seed_component": "all",
      "seed_link_factor": 5.0,
      # Candidates pair only with seeds closer than this fraction of the object's
      # size (the diagonal of the lifted points' bounding box): the appendix's
      # "expand only to nearby candidate points". >= 1 disables it.
      "pair_max_distance": 1.0,
      "samples_per_segment": 16,
      # A segment sample is inside when sdf <= this many voxels (volume.py's grid
      # is already the object dilated by about half a voxel).
      "inside_tolerance_voxels": 0.25,
      # Seeds are tested in chunks of this many (bounds memory: N x chunk x M).
      "seed_chunk": 32,
      # Lifted points kept per (object, intent).
      "num_points": 1024,
      # "fps": farthest-point sampling over fps_candidates * num_points seeded
      # random candidates; "random": seeded random sampling.
      "subsample": "fps",
      "fps_candidates": 4,
      # The "semantic stage" point set (for quality reports only): points whose
      # normalised score reaches this value.
      "semantic_threshold": 0.5,
      # Signed-distance grid of each object (volume.py).
      "grid_resolution": 64,
      "grid_margin_voxels": 3,
  })


class SgcrParams(NamedTuple):
  """The static (hashable) form of `default_config()`, for jit."""
  sigmoid_center: float = 0.25
  sigmoid_scale: float = 0.1
  tau: float = 0.004
  alpha: float = 0.5
  neighbours: tuple[tuple[float, ...], ...] = ()  # (I, I) weights, 0 on the diagonal
  seed_fraction: float = 0.1
  seed_component: str = "all"
  seed_link_factor: float = 5.0
  pair_max_distance: float = 1.0
  samples_per_segment: int = 16
  inside_tolerance_voxels: float = 0.25
  seed_chunk: int = 32
  num_points: int = 1024
  subsample: str = "fps"
  fps_candidates: int = 4
  semantic_threshold: float = 0.5


def neighbour_matrix(view_names: Sequence[str] = camera.VIEW_NAMES,
                     mode: str = "adjacent",
                     ring: Sequence[str] = VIEW_RING) -> np.ndarray:
  """N(i) as an (I, I) 0/1 matrix: row i lists the views that may support view i.

  Args:
    view_names: the views in array order.
    mode: "adjacent" (ring neighbours) or "all" (every other view).
    ring: the views in angular order around the object (for "adjacent").
  """
  names = list(view_names)
  n = len(names)
  out = np.zeros((n, n), np.float32)
  if mode == "all":
    out[:] = 1.0
  elif mode == "adjacent":
    ring = [r for r in ring if r in names]
    if sorted(ring) != sorted(names):
      raise ValueError(f"neighbours='adjacent' needs every view in the ring {ring}, "
                       f"got views {names}")
    for k, name in enumerate(ring):
      i = names.index(name)
      for nb in (ring[(k - 1) % len(ring)], ring[(k + 1) % len(ring)]):
        out[i, names.index(nb)] = 1.0
  else:
    raise ValueError(f"neighbours must be 'adjacent' or 'all', got {mode!r}")
  np.fill_diagonal(out, 0.0)
  return out


def params_from_config(cfg: config_lib.ConfigDict | None = None,
                       view_names: Sequence[str] = camera.VIEW_NAMES) -> SgcrParams:
  """Validates a config (see `default_config`) and freezes it into SgcrParams."""
  cfg = default_config() if cfg is None else cfg
  checks = {
      "sigmoid_scale": cfg.sigmoid_scale > 0, "tau": cfg.tau > 0,
      "alpha": cfg.alpha >= 0, "seed_fraction": 0 < cfg.seed_fraction <= 1,
      "samples_per_segment": cfg.samples_per_segment >= 1,
      "inside_tolerance_voxels": cfg.inside_tolerance_voxels >= 0,
      "seed_chunk": cfg.seed_chunk >= 1, "num_points": cfg.num_points >= 1,
      "subsample": cfg.subsample in ("fps", "random"),
      "fps_candidates": cfg.fps_candidates >= 1,
      "seed_component": cfg.seed_component in ("all", "largest"),
      "seed_link_factor": cfg.seed_link_factor > 0,
      "pair_max_distance": cfg.pair_max_distance > 0,
  }
  for key, ok in checks.items():
    if not ok:
      raise ValueError(f"sgcr config: bad value {key}={cfg[key]!r}")
  nbr = neighbour_matrix(view_names, cfg.neighbours)
  return SgcrParams(
      sigmoid_center=float(cfg.sigmoid_center), sigmoid_scale=float(cfg.sigmoid_scale),
      tau=float(cfg.tau), alpha=float(cfg.alpha),
      neighbours=tuple(tuple(float(x) for x in row) for row in nbr),
      seed_fraction=float(cfg.seed_fraction), seed_component=str(cfg.seed_component),
      seed_link_factor=float(cfg.seed_link_factor),
      pair_max_distance=float(cfg.pair_max_distance),
      samples_per_segment=int(cfg.samples_per_segment),
      inside_tolerance_voxels=float(cfg.inside_tolerance_voxels),
      seed_chunk=int(cfg.seed_chunk), num_points=int(cfg.num_points),
      subsample=str(cfg.subsample), fps_candidates=int(cfg.fps_candidates),
      semantic_threshold=float(cfg.semantic_threshold))


# ---------------------------------------------------------------------------
# Step 1: confidence calibration.


def calibrate_confidence(confidence: jax.Array, mask: jax.Array, box_area: jax.Array,
                         center: float = 0.25, scale: float = 0.1) -> jax.Array:
  """c_bar = sigma((rho - center) / scale) * c with rho = mask area / box area.

  Args:
    confidence: (..., I) VLM confidences c in [0, 1] (e.g. (K, I)).
    mask: (..., I, H, W) bool filtered masks M~.
    box_area: (..., I) box areas in pixels; 0 (no box in that view) gives c_bar = 0.
    center, scale: the sigmoid's centre and width (0 and 1: the paper's plain sigma).

  Returns:
    (..., I) calibrated confidences.
  """
  area = jnp.sum(mask, axis=(-2, -1)).astype(jnp.float32)
  has_box = box_area > 0
  rho = jnp.where(has_box, area / jnp.where(has_box, box_area, 1.0), 0.0)
  cbar = jax.nn.sigmoid((rho - center) / scale) * confidence
  return jnp.where(has_box & (area > 0), cbar, 0.0)


def initial_scores(cbar: jax.Array, mask: jax.Array) -> jax.Array:
  """S0 = c_bar * M~: (..., I) and (..., I, H, W) -> (..., I, H, W)."""
  return cbar[..., None, None] * mask.astype(jnp.float32)


# ---------------------------------------------------------------------------
# Step 2: cross-view semantic refinement.


def _support_pair(points_i, mask_j, depth_j, K_j, world_to_cam_j, tau):
  uv, z = camera.project(points_i, K_j, world_to_cam_j)
  d_j, in_image = camera.sample_depth(depth_j, uv)
  m_j, _ = camera.sample_depth(mask_j.astype(jnp.float32), uv)
  return in_image & (z > 0) & (d_j > 0) & (jnp.abs(d_j - z) < tau) & (m_j > 0.5)


@functools.partial(jax.jit, static_argnames="neighbours")
def cross_view_support(mask: jax.Array, depth: jax.Array, K: jax.Array,
                       world_to_cam: jax.Array, cam_to_world: jax.Array,
                       tau: float, neighbours: tuple | None = None) -> jax.Array:
  """Which views support which mask pixels (every ordered pair of views).

  Args:
    mask: (I, H, W) bool filtered masks M~ of one intent.
    depth: (I, H, W) camera z, 0 on background.
    K: (I, 3, 3); world_to_cam, cam_to_world: (I, 4, 4).
    tau: depth-consistency threshold (metres).
    neighbours: optional static (I, I) nested tuple of N(i) (`SgcrParams.neighbours`);
      only pairs with a non-zero entry are computed (the others read False).

  Returns:
    support (I, I, H, W) bool: support[i, j, v, u] is true when pixel (u, v) of
    view i is in M~_i, has depth, and re-projects into view j at a pixel that lies
    in M~_j with |D_j - z_ij| < tau. Without `neighbours` every pair (the diagonal
    included) is computed and the neighbour matrix decides which pairs count.
  """
  n_views = mask.shape[0]
  points = jax.vmap(camera.backproject)(depth, K, cam_to_world)  # (I, H, W, 3)
  if neighbours is None:
    pairs = [(i, j) for i in range(n_views) for j in range(n_views)]
  else:
    pairs = [(i, j) for i in range(n_views) for j in range(n_views)
             if neighbours[i][j] != 0]
  src = np.array([p[0] for p in pairs], np.int32)
  dst = np.array([p[1] for p in pairs], np.int32)
  per_pair = jax.vmap(_support_pair, in_axes=(0, 0, 0, 0, 0, None))(
      points[src], mask[dst], depth[dst], K[dst], world_to_cam[dst], tau)
  support = jnp.zeros((n_views, n_views) + mask.shape[1:], bool)
  support = support.at[src, dst].set(per_pair)
  source_ok = mask & (depth > 0)
  return support & source_ok[:, None]


def refine_semantic(s0: jax.Array, support: jax.Array, cbar: jax.Array,
                    neighbours: jax.Array, alpha: float) -> jax.Array:
  """S_ref_i = S0_i + sum_j alpha * c_bar_j * N[i, j] * support_ij (on M~_i pixels).

  Args:
    s0: (I, H, W) initial scores; support: (I, I, H, W) bool; cbar: (I,);
    neighbours: (I, I) weights of N(i); alpha: the cross-view weight.

  Returns:
    (I, H, W) refined scores (not normalised).
  """
  weights = alpha * jnp.asarray(neighbours, jnp.float32) * cbar[None, :]  # (I, I)
  return s0 + jnp.einsum("ij,ijhw->ihw", weights, support.astype(jnp.float32))


def normalize_scores(s_ref: jax.Array) -> jax.Array:
  """Global normalisation over all views by the maximum (zero maps stay zero)."""
  top = jnp.max(s_ref)
  return jnp.where(top > 0, s_ref / jnp.where(top > 0, top, 1.0), 0.0)


# ---------------------------------------------------------------------------
# Step 3: lifting to points and subsampling to a fixed N.


def normals_from_depth(depth: jax.Array, K: jax.Array,
                       cam_to_world: jax.Array) -> jax.Array:
  """Per-pixel normals from depth gradients (object frame, facing the camera).

  At each pixel the differences to the right/left and down/up neighbours are
  taken on the side with the smaller depth jump (so silhouette edges do not mix
  in the background). Args: depth (H, W), K (3, 3), cam_to_world (4, 4).

  Returns:
    (H, W, 3) unit normals; zero where the depth is 0 or no neighbour has depth.
  """
  points = camera.backproject(depth, K, cam_to_world)
  valid = depth > 0

  def pick(axis):
    fwd = jnp.roll(points, -1, axis) - points
    bwd = points - jnp.roll(points, 1, axis)
    vf = jnp.roll(valid, -1, axis)
    vb = jnp.roll(valid, 1, axis)
    n = depth.shape[axis]
    idx = jnp.arange(n)
    shape = [1, 1]
    shape[axis] = n
    vf = vf & (idx < n - 1).reshape(shape)
    vb = vb & (idx > 0).reshape(shape)
    jf = jnp.where(vf, jnp.abs(jnp.roll(depth, -1, axis) - depth), jnp.inf)
    jb = jnp.where(vb, jnp.abs(depth - jnp.roll(depth, 1, axis)), jnp.inf)
    use_f = jf <= jb
    d = jnp.where(use_f[..., None], fwd, bwd)
    return d, vf | vb

  du, ok_u = pick(1)
  dv, ok_v = pick(0)
  n = jnp.cross(du, dv)
  norm = jnp.linalg.norm(n, axis=-1, keepdims=True)
  n = n / jnp.where(norm > 0, norm, 1.0)
  to_cam = cam_to_world[:3, 3] - points
  n = jnp.where((jnp.sum(n * to_cam, -1) < 0)[..., None], -n, n)
  ok = valid & ok_u & ok_v & (norm[..., 0] > 0)
  return jnp.where(ok[..., None], n, 0.0)


def pixel_normals(face_index: jax.Array, face_normals: jax.Array | None,
                  depth: jax.Array, K: jax.Array, cam_to_world: jax.Array) -> jax.Array:
  """Per-pixel outward normals: the mesh face normal where `face_index >= 0`, else
  from depth gradients.

  Args:
    face_index: (I, H, W) int32 (-1 background / unknown).
    face_normals: (F, 3) unit face normals of the mesh, or None (depth only).
    depth: (I, H, W); K: (I, 3, 3); cam_to_world: (I, 4, 4).

  Returns:
    (I, H, W, 3) normals, object frame.
  """
  from_depth = jax.vmap(normals_from_depth)(depth, K, cam_to_world)
  if face_normals is None:
    return from_depth
  face_normals = jnp.asarray(face_normals, jnp.float32)
  has_face = face_index >= 0
  from_faces = face_normals[jnp.clip(face_index, 0, face_normals.shape[0] - 1)]
  return jnp.where(has_face[..., None], from_faces, from_depth)


def farthest_point_sampling(points: jax.Array, valid: jax.Array, num: int,
                            start: jax.Array | int = 0) -> tuple[jax.Array, jax.Array]:
  """Greedy farthest-point sampling of `num` indices among the valid points.

  Args:
    points: (P, 3); valid: (P,) bool; num: how many to pick (static);
    start: index of the first pick (should be valid).

  Returns:
    (indices (num,) int32, picked_valid (num,) bool). Once every valid point has
    been picked, the remaining slots are padding (picked_valid False).
  """
  big = jnp.float32(1e30)
  dist = jnp.where(valid, big, -1.0)

  def body(k, carry):
    dist, idx, ok = carry
    pick = jnp.where(k == 0, jnp.asarray(start, jnp.int32),
                     jnp.argmax(dist).astype(jnp.int32))
    ok = ok.at[k].set(dist[pick] >= 0)
    idx = idx.at[k].set(pick)
    d = jnp.sum(jnp.square(points - points[pick]), -1)
    dist = jnp.where(dist >= 0, jnp.minimum(dist, d), dist)
    dist = dist.at[pick].set(-1.0)
    return dist, idx, ok

  init = (dist, jnp.zeros(num, jnp.int32), jnp.zeros(num, bool))
  _, idx, ok = jax.lax.fori_loop(0, num, body, init)
  return idx, ok


def _random_valid(key, valid, num):
  """`num` distinct indices, valid ones first in a seeded random order."""
  g = jax.random.gumbel(key, valid.shape)
  _, idx = jax.lax.top_k(jnp.where(valid, g, -jnp.inf), num)
  return idx.astype(jnp.int32), valid[idx]


def subsample(key: jax.Array, points: jax.Array, valid: jax.Array, scores: jax.Array,
              num: int, method: str = "fps",
              fps_candidates: int = 4) -> tuple[jax.Array, jax.Array]:
  """Picks a fixed number of the valid points.

  Args:
    key: PRNG key; points (P, 3); valid (P,) bool; scores (P,) (FPS starts at
      the best-scored candidate); num: N (static); method "fps" | "random";
    fps_candidates: FPS runs over `fps_candidates * num` random candidates.

  Returns:
    (indices (N,) int32 into P, picked_valid (N,) bool).
  """
  n_total = valid.shape[0]
  if method == "random":
    if num > n_total:
      raise ValueError(f"num_points={num} exceeds the {n_total} pixels")
    return _random_valid(key, valid, num)
  n_cand = min(n_total, max(num, fps_candidates * num))
  if num > n_cand:
    raise ValueError(f"num_points={num} exceeds the {n_total} pixels")
  cand, cand_valid = _random_valid(key, valid, n_cand)
  start = jnp.argmax(jnp.where(cand_valid, scores[cand], -jnp.inf))
  local, ok = farthest_point_sampling(points[cand], cand_valid, num, start)
  return cand[local], ok & cand_valid[local]


# ---------------------------------------------------------------------------
# Steps 4-5: seeds and local convex pairs.


def num_seeds(n_valid: jax.Array, seed_fraction: float) -> jax.Array:
  """ceil(seed_fraction * n_valid), at least 1 when there is any valid point."""
  n = jnp.ceil(seed_fraction * n_valid.astype(jnp.float32) - 1e-4).astype(jnp.int32)
  return jnp.where(n_valid > 0, jnp.maximum(n, 1), 0)


def select_seeds(scores: jax.Array, valid: jax.Array, seed_fraction: float,
                 key: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
  """The top `seed_fraction` of the valid points by score.

  Scores take few distinct values (sums of per-view confidences), so ties are
  common: with a `key` they are broken at random (a jitter far below any score
  difference), without one by index (lower first), as `lax.top_k` does.

  Args:
    scores: (N,); valid: (N,) bool; seed_fraction in (0, 1]; key: optional PRNG key.

  Returns:
    (seed_index (S,) int32, seed_valid (S,) bool) with the static
    S = ceil(seed_fraction * N); the first `num_seeds(sum(valid))` are real.
  """
  n = scores.shape[0]
  s_max = max(1, math.ceil(seed_fraction * n - 1e-4))
  ranked = scores
  if key is not None:
    ranked = scores + 1e-6 * jax.random.uniform(key, scores.shape)
  _, idx = jax.lax.top_k(jnp.where(valid, ranked, -jnp.inf), s_max)
  count = num_seeds(jnp.sum(valid), seed_fraction)
  return idx.astype(jnp.int32), jnp.arange(s_max) < count


def mean_spacing(points: jax.Array, valid: jax.Array, queries: jax.Array,
                 query_valid: jax.Array) -> jax.Array:
  """Mean distance from each valid query to its nearest other valid point.

  Args: points (N, 3), valid (N,), queries (S, 3) (a subset of the points),
  query_valid (S,). Returns () (0 when fewer than two valid points).
  """
  d2 = jnp.sum(jnp.square(queries[:, None] - points[None]), -1)  # (S, N)
  d2 = jnp.where(valid[None] & (d2 > 0), d2, jnp.inf)
  nn = jnp.sqrt(jnp.min(d2, axis=1))
  ok = query_valid & jnp.isfinite(nn)
  return jnp.sum(jnp.where(ok, nn, 0.0)) / jnp.maximum(jnp.sum(ok), 1)


def largest_component(points: jax.Array, valid: jax.Array, weights: jax.Array,
                      radius: jax.Array) -> jax.Array:
  """The connected component (radius graph) of the valid points with the largest
  total weight.

  Args: points (S, 3), valid (S,) bool, weights (S,), radius (): points closer than
  this are linked. Returns (S,) bool, a subset of `valid`.
  """
  s = points.shape[0]
  d2 = jnp.sum(jnp.square(points[:, None] - points[None]), -1)
  adj = (d2 <= radius ** 2) & valid[:, None] & valid[None]
  labels = jnp.where(valid, jnp.arange(s), s)

  def body(_, lab):  # min-label propagation; S rounds always suffice
    return jnp.minimum(lab, jnp.min(jnp.where(adj, lab[None], s), axis=1))

  labels = jax.lax.fori_loop(0, s, body, labels)
  totals = jax.ops.segment_sum(jnp.where(valid, weights, 0.0), labels, s + 1)[:s]
  best = jnp.argmax(totals)
  return valid & (labels == best)


def convex_pair_keep(points: jax.Array, valid: jax.Array, seed_points: jax.Array,
                     seed_valid: jax.Array, volume: volume_lib.Volume,
                     samples_per_segment: int = 16, tolerance: jax.Array | float = 0.0,
                     seed_chunk: int = 32,
                     max_distance: jax.Array | float = jnp.inf) -> jax.Array:
  """Points forming a locally convex pair with at least one seed.

  A pair (q, s) is convex when sdf((1 - lam) q + lam s) <= tolerance for every
  lam = m / (M + 1), m = 1..M (strictly inside the segment).

  Args:
    points: (N, 3); valid: (N,) bool; seed_points: (S, 3); seed_valid: (S,) bool;
    volume: the object's signed-distance grid; samples_per_segment: M (static);
    tolerance: metres; seed_chunk: seeds tested per step (static; memory N x chunk x M);
    max_distance: pairs longer than this (metres) do not count.

  Returns:
    (N,) bool, false on padding.
  """
  m = samples_per_segment
  lam = jnp.arange(1, m + 1, dtype=jnp.float32) / (m + 1)
  s = seed_points.shape[0]
  chunk = max(1, min(seed_chunk, s))
  n_chunks = -(-s // chunk)
  pad = n_chunks * chunk - s
  seed_points = jnp.pad(seed_points, ((0, pad), (0, 0)))
  seed_valid = jnp.pad(seed_valid, (0, pad))

  def one_chunk(args):
    sp, sv = args  # (chunk, 3), (chunk,)
    seg = (points[:, None, None, :] * (1.0 - lam)[None, None, :, None] +
           sp[None, :, None, :] * lam[None, None, :, None])  # (N, chunk, M, 3)
    ok = jnp.all(volume_lib.sdf_lookup(volume, seg) <= tolerance, axis=-1)
    near = jnp.sum(jnp.square(points[:, None] - sp[None]), -1) <= max_distance ** 2
    return jnp.any(ok & near & sv[None, :], axis=1)  # (N,)

  per_chunk = jax.lax.map(one_chunk, (seed_points.reshape(n_chunks, chunk, 3),
                                      seed_valid.reshape(n_chunks, chunk)))
  return jnp.any(per_chunk, axis=0) & valid


# ---------------------------------------------------------------------------
# The whole module for one (object, intent).


class SgcrInputs(NamedTuple):
  """Padded inputs of one (object, intent); stack along a leading axis to vmap."""
  mask: jax.Array          # (I, H, W) bool, filtered masks M~ of this intent
  confidence: jax.Array    # (I,) VLM confidence per view (0 where not visible)
  box_area: jax.Array      # (I,) box area in pixels (0 where no box)
  depth: jax.Array         # (I, H, W) camera z, 0 on background
  K: jax.Array             # (I, 3, 3)
  world_to_cam: jax.Array  # (I, 4, 4)
  cam_to_world: jax.Array  # (I, 4, 4)
  normals: jax.Array       # (I, H, W, 3) per-pixel outward normals (`pixel_normals`)
  volume: volume_lib.Volume  # the object's signed-distance grid (R, R, R)


class SgcrOutputs(NamedTuple):
  """Per-point results over one fixed set of N lifted points (padding: valid_raw False)."""
  points: jax.Array           # (N, 3) object frame
  normals: jax.Array          # (N, 3)
  scores: jax.Array           # (N,) S_norm on kept points, 0 elsewhere (final map)
  valid: jax.Array            # (N,) bool, kept by full SGCR (Q_final)
  valid_raw: jax.Array        # (N,) bool, lifted from a raw mask (Q)
  valid_semantic: jax.Array   # (N,) bool, valid_raw & S_norm >= semantic_threshold
  scores_raw: jax.Array       # (N,) S0 (calibrated confidence, before cross-view)
  scores_semantic: jax.Array  # (N,) S_norm (after cross-view refinement)
  seed: jax.Array             # (N,) bool, in Q_seed
  source_pixel: jax.Array     # (N,) int32 flat index into (I, H, W); -1 on padding
  cbar: jax.Array             # (I,) calibrated confidences


def _check_inputs(inputs: SgcrInputs, params: SgcrParams):
  shapes = {name: getattr(inputs, name).shape for name in
            ("mask", "confidence", "box_area", "depth", "K", "world_to_cam",
             "cam_to_world", "normals")}
  if len(shapes["mask"]) != 3:
    raise ValueError(f"sgcr: mask must be (I, H, W), got {shapes['mask']}")
  i, h, w = shapes["mask"]
  want = {"confidence": (i,), "box_area": (i,), "depth": (i, h, w), "K": (i, 3, 3),
          "world_to_cam": (i, 4, 4), "cam_to_world": (i, 4, 4),
          "normals": (i, h, w, 3)}
  for name, shape in want.items():
    if tuple(shapes[name]) != shape:
      raise ValueError(f"sgcr: {name} must have shape {shape}, got {shapes[name]}")
  nbr = np.asarray(params.neighbours)
  if nbr.shape != (i, i):
    raise ValueError(f"sgcr: params.neighbours must be ({i}, {i}) for {i} views, "
                     f"got {nbr.shape}; build params with params_from_config")
  if params.num_points > i * h * w:
    raise ValueError(f"sgcr: num_points={params.num_points} exceeds the "
                     f"{i * h * w} pixels")
  if len(inputs.volume.sdf.shape) != 3:
    raise ValueError(f"sgcr: volume.sdf must be (R, R, R), got "
                     f"{inputs.volume.sdf.shape}")


@functools.partial(jax.jit, static_argnames="params")
def sgcr(inputs: SgcrInputs, key: jax.Array, params: SgcrParams) -> SgcrOutputs:
  """Runs SGCR for one (object, intent) on padded arrays.

  Args:
    inputs: `SgcrInputs` (I views of H x W pixels, a grid of R^3 voxels).
    key: PRNG key for the point subsampling.
    params: `params_from_config(cfg)` (static).

  Returns:
    `SgcrOutputs` with N = params.num_points points. Batch with
    `jax.vmap(functools.partial(sgcr, params=params))(inputs, keys)` or `sgcr_batch`.
  """
  _check_inputs(inputs, params)
  mask = inputs.mask.astype(bool) & (inputs.depth > 0)
  cbar = calibrate_confidence(inputs.confidence, mask, inputs.box_area,
                              params.sigmoid_center, params.sigmoid_scale)
  s0 = initial_scores(cbar, mask)
  support = cross_view_support(mask, inputs.depth, inputs.K, inputs.world_to_cam,
                               inputs.cam_to_world, params.tau, params.neighbours)
  s_ref = refine_semantic(s0, support, cbar, jnp.asarray(params.neighbours),
                          params.alpha)
  s_ref = jnp.where(mask, s_ref, 0.0)
  s_norm = normalize_scores(s_ref)

  # Lift every pixel, keep a fixed number of mask pixels.
  lifted = jax.vmap(camera.backproject)(inputs.depth, inputs.K, inputs.cam_to_world)
  flat_points = lifted.reshape(-1, 3)
  flat_valid = mask.reshape(-1)
  flat_score = s_norm.reshape(-1)
  key_sub, key_seed = jax.random.split(key)
  idx, valid = subsample(key_sub, flat_points, flat_valid, flat_score,
                         params.num_points, params.subsample, params.fps_candidates)
  points = jnp.where(valid[:, None], flat_points[idx], 0.0)
  normals = jnp.where(valid[:, None], inputs.normals.reshape(-1, 3)[idx], 0.0)
  score = jnp.where(valid, flat_score[idx], 0.0)
  score_raw = jnp.where(valid, s0.reshape(-1)[idx], 0.0)

  seed_idx, seed_valid = select_seeds(score, valid, params.seed_fraction, key_seed)
  seed_points = points[seed_idx]
  if params.seed_component == "largest":
    link = params.seed_link_factor * mean_spacing(points, valid, seed_points,
                                                  seed_valid)
    seed_valid = largest_component(seed_points, seed_valid, score[seed_idx], link)
  lo = jnp.min(jnp.where(valid[:, None], points, jnp.inf), axis=0)
  hi = jnp.max(jnp.where(valid[:, None], points, -jnp.inf), axis=0)
  size = jnp.where(jnp.any(valid), jnp.linalg.norm(hi - lo), 0.0)
  max_distance = (jnp.inf if params.pair_max_distance >= 1.0
                  else params.pair_max_distance * size)
  tolerance = params.inside_tolerance_voxels * inputs.volume.spacing
  keep = convex_pair_keep(points, valid, seed_points, seed_valid, inputs.volume,
                          params.samples_per_segment, tolerance, params.seed_chunk,
                          max_distance)
  is_seed = jnp.zeros_like(valid).at[seed_idx].max(seed_valid)
  keep = (keep | is_seed) & valid
  return SgcrOutputs(
      points=points, normals=normals, scores=jnp.where(keep, score, 0.0), valid=keep,
      valid_raw=valid, valid_semantic=valid & (score >= params.semantic_threshold),
      scores_raw=score_raw, scores_semantic=score, seed=is_seed,
      source_pixel=jnp.where(valid, idx, -1), cbar=cbar)


def sgcr_batch(inputs: SgcrInputs, keys: jax.Array, params: SgcrParams) -> SgcrOutputs:
  """`sgcr` vmapped over a leading batch axis of `inputs` and `keys (B, 2)`."""
  return _sgcr_batch(inputs, keys, params)


@functools.partial(jax.jit, static_argnames="params")
def _sgcr_batch(inputs, keys, params):
  return jax.vmap(lambda x, k: sgcr(x, k, params))(inputs, keys)
