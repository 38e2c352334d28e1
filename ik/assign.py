"""Finger assignment: split a contact map into one target region per finger.

Given the valid points of one contact map (object frame):
1. PCA of the points: centroid c, principal axis a1 (largest variance), second
   direction a2; the outward mean normal n of the region (fallback: the direction
   from the object centre, the origin, to c; then +z).
2. A grasp frame: z = -n (the palm normal points into the object), x = a2 made
   orthogonal to z (the finger direction: fingers wrap across the region), y = z x x
   (knuckle line, close to +-a1: the non-thumb fingers line up along the principal
   axis). The sign of x is fixed deterministically (x . (0, 0, -1) >= 0, tie-break +x).
3. Opposition: points with (p - c) . x < 0 form the thumb region, the others the
   non-thumb region (the fingers curl over the far side, the thumb holds the near
   side). The non-thumb points are cut into F - 1 equal-width bins along y, ordered
   like the fingers (index first at -y, as on the hands' palm frames).

Fallbacks, so that every map gives finite targets (never NaN):
- empty map (no valid point): every mask is False, `status = EMPTY`; the solver then
  takes zero steps and the pose stays at its initialisation.
- single point (spread < `min_spread`): every finger targets all valid points,
  `status = SINGLE`.
- collinear (second spread < `min_spread`): no thumb/non-thumb split; the thumb
  targets the whole region and the other fingers the bins along the line,
  `status = COLLINEAR`.
- an empty finger bin falls back to the whole non-thumb region; an empty thumb or
  non-thumb side falls back to the whole region.

Everything is fixed-shape (masks over the N padded points), so it jits and vmaps.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

OK, EMPTY, SINGLE, COLLINEAR = 0, 1, 2, 3
STATUS_NAMES = ("ok", "empty", "single_point", "collinear")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Assignment:
  """Finger target regions of one contact map (add a leading batch axis under vmap).

  Attributes:
    masks: (F, N) bool, point n is in finger f's region.
    frame: (3, 3) grasp frame, columns x (finger direction), y (knuckle line),
      z (palm normal, into the object).
    centroid: (3,) centroid of the valid points (origin when empty).
    normal: (3,) outward mean normal of the region (unit).
    extent: (3,) standard deviation of the points along x, y, z of the frame.
    status: () int32, OK | EMPTY | SINGLE | COLLINEAR.
  """
  masks: jax.Array
  frame: jax.Array
  centroid: jax.Array
  normal: jax.Array
  extent: jax.Array
  status: jax.Array


def _unit(v, fallback):
  n = jnp.linalg.norm(v)
  return jnp.where(n > 1e-6, v / jnp.maximum(n, 1e-12), fallback)


def limit_approach(normal: jax.Array, min_z: float) -> jax.Array:
  """The outward normal, tilted up until its z component is at least `min_z`.

  The palm approaches along -normal. An upright object on a table cannot be
  grasped from below, so a region that faces down (a base, a bottom) is
  approached from the side (`min_z = 0`) or from above (`min_z > 0`). The
  tilted normal keeps the region's horizontal heading (+x when it has none).
  `min_z = -1` leaves every normal as it is.

  Args:
    normal: (3,) unit outward normal, object frame (z up on the table).
    min_z: in [-1, 1].
  """
  heading = _unit(normal * jnp.array([1.0, 1.0, 0.0]), jnp.array([1.0, 0.0, 0.0]))
  tilted = heading * jnp.sqrt(1.0 - min_z ** 2) + jnp.array([0.0, 0.0, min_z])
  return jnp.where(normal[2] < min_z, tilted, normal)


def grasp_frame(normal: jax.Array, finger_hint: jax.Array,
                knuckle_hint: jax.Array) -> jax.Array:
  """(3, 3) right-handed frame with z = -normal and x along finger_hint ⟂ z.

  Falls back to knuckle_hint x z, then to world axes, when the hints are parallel
  to z.
  """
  z = -normal
  def ortho(v):
    return v - z * jnp.dot(v, z)
  x = _unit(ortho(finger_hint), _unit(jnp.cross(knuckle_hint, z),
                                      _unit(ortho(jnp.array([1.0, 0.0, 0.0])),
                                            _unit(ortho(jnp.array([0.0, 1.0, 0.0])),
                                                  jnp.array([0.0, 1.0, 0.0])))))
  # Deterministic sign: fingers point down if they can, else along +x.
  s = jnp.dot(x, jnp.array([0.0, 0.0, -1.0]))
  s = jnp.where(jnp.abs(s) > 1e-6, s, jnp.dot(x, jnp.array([1.0, 0.0, 0.0])))
  s = jnp.where(jnp.abs(s) > 1e-6, s, jnp.dot(x, jnp.array([0.0, 1.0, 0.0])))
  x = jnp.where(s < 0, -x, x)
  y = jnp.cross(z, x)
  return jnp.stack([x, y, z], axis=1)


def assign_fingers(points: jax.Array, normals: jax.Array, valid: jax.Array,
                   n_fingers: int, thumb_index: int = 0,
                   min_spread: float = 1e-3,
                   min_approach_z: float = -1.0) -> Assignment:
  """Assigns a target region to every finger (see the module docstring).

  Args:
    points: (N, 3) contact points, object frame.
    normals: (N, 3) outward unit normals.
    valid: (N,) bool, False for padding / rejected points.
    n_fingers: F, number of fingers of the hand (static).
    thumb_index: which finger is the thumb (static); the others are ordered like
      the hand's finger_names.
    min_spread: standard deviation (m) below which a direction is degenerate.
    min_approach_z: lower bound on the z component of the approach normal
      (`limit_approach`); -1 = any direction, as in the paper.

  Returns:
    An `Assignment`.
  """
  if n_fingers < 2:
    raise ValueError(f"n_fingers must be >= 2, got {n_fingers}")
  if not 0 <= thumb_index < n_fingers:
    raise ValueError(f"thumb_index {thumb_index} out of range for {n_fingers} fingers")
  points = jnp.asarray(points, jnp.float32)
  normals = jnp.asarray(normals, jnp.float32)
  w = jnp.asarray(valid, bool) & jnp.all(jnp.isfinite(points), axis=-1)
  points = jnp.where(w[:, None], points, 0.0)
  normals = jnp.where(w[:, None] & jnp.isfinite(normals), normals, 0.0)
  wf = w.astype(jnp.float32)
  count = jnp.sum(wf)
  c = jnp.sum(points * wf[:, None], 0) / jnp.maximum(count, 1.0)
  dev = (points - c) * wf[:, None]
  cov = dev.T @ dev / jnp.maximum(count, 1.0)
  evals, evecs = jnp.linalg.eigh(cov + 1e-12 * jnp.eye(3))  # ascending
  a1, a2 = evecs[:, 2], evecs[:, 1]
  spread1 = jnp.sqrt(jnp.maximum(evals[2], 0.0))
  spread2 = jnp.sqrt(jnp.maximum(evals[1], 0.0))
  n_mean = jnp.sum(normals * wf[:, None], 0)
  n = _unit(n_mean, _unit(c, jnp.array([0.0, 0.0, 1.0])))
  n = limit_approach(n, min_approach_z)

  status = jnp.where(count < 0.5, EMPTY,
                     jnp.where(spread1 < min_spread, SINGLE,
                               jnp.where(spread2 < min_spread, COLLINEAR, OK)))
  # Collinear: the line is the knuckle direction; fingers go across it.
  finger_hint = jnp.where(status == COLLINEAR, jnp.cross(a1, n), a2)
  frame = grasp_frame(n, finger_hint, a1)
  local = (points - c) @ frame                                   # (N, 3)
  extent = jnp.sqrt(jnp.sum(local ** 2 * wf[:, None], 0) / jnp.maximum(count, 1.0))

  split = status == OK
  thumb = w & jnp.where(split, local[:, 0] < 0.0, True)
  rest = w & jnp.where(split, local[:, 0] >= 0.0, True)
  thumb = jnp.where(jnp.any(thumb), thumb, w)
  rest = jnp.where(jnp.any(rest), rest, w)

  k = n_fingers - 1
  t = local[:, 1]
  big = 1e9
  t_lo = jnp.min(jnp.where(rest, t, big))
  t_hi = jnp.max(jnp.where(rest, t, -big))
  width = jnp.maximum(t_hi - t_lo, 1e-9)
  bin_id = jnp.clip(jnp.floor((t - t_lo) / width * k), 0, k - 1).astype(jnp.int32)
  bins = (bin_id[None, :] == jnp.arange(k)[:, None]) & rest[None, :]  # (k, N)
  bins = jnp.where(jnp.any(bins, axis=1, keepdims=True), bins, rest[None, :])
  single = status == SINGLE
  bins = jnp.where(single, w[None, :], bins)
  thumb = jnp.where(single, w, thumb)
  masks = jnp.concatenate([bins[:thumb_index], thumb[None], bins[thumb_index:]], 0)
  return Assignment(masks=masks, frame=frame, centroid=c, normal=n, extent=extent,
                    status=status.astype(jnp.int32))
