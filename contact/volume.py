"""A GPU-friendly volume of each object: a signed-distance grid with trilinear lookup.

SGCR's local-convex-pair test asks, for many points on segments, "is this point
inside the object?". Meshes do not run on a GPU, so each object is turned once
(trimesh + NumPy, CPU) into a regular grid of signed distances (negative inside),
and the test becomes a trilinear lookup in JAX that jits and vmaps.

Building the grid (`build_volume`):
  1. occupancy of every voxel centre by ray parity, one ray per grid column
     (Embree through `trimesh`), one closed body at a time and OR-ed, so meshes
     made of overlapping closed parts (a handle pushed into a body) are still
     filled correctly;
  2. plus every voxel the surface passes through (found from a dense seeded
     surface sampling): a part thinner than a voxel (a knife's blade, a spatula)
     has no voxel centre inside it and would otherwise vanish from the grid;
  3. the signed distance from that occupancy with an exact Euclidean distance
     transform (`scipy.ndimage.distance_transform_edt`), offset by half a voxel so
     the zero level lies halfway between an occupied and an empty voxel centre.
So the grid's volume is the object dilated by up to about one voxel: the zero
level lies 0 to ~1.4 voxels outside the true surface (about half a voxel on
average), points on the surface read sdf <= 0, and gaps or concavities narrower
than about a voxel are filled. SGCR's inside test adds a small tolerance on top
(`sgcr.default_config().inside_tolerance_voxels`).

Grid layout: `sdf (R, R, R) float32` indexed `[ix, iy, iz]`, the voxel centre of
`[ix, iy, iz]` at `origin + spacing * (ix, iy, iz)`; one isotropic spacing.
Points outside the grid read as `+outside_value` (far outside the object).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Volume(NamedTuple):
  """A signed-distance grid (a pytree: stack volumes of one resolution to vmap)."""
  sdf: np.ndarray | jax.Array      # (R, R, R) metres, < 0 inside
  origin: np.ndarray | jax.Array   # (3,) centre of voxel [0, 0, 0], object frame
  spacing: np.ndarray | jax.Array  # () voxel size, metres


def _column_occupancy(body, axis: np.ndarray, origin: np.ndarray) -> np.ndarray:
  """Voxel-centre occupancy of one closed body by ray parity along z columns.

  One ray per (ix, iy) column (R^2 rays instead of R^3 point queries): the centres
  between the 1st and 2nd, 3rd and 4th, ... crossing are inside. Columns with an
  odd number of distinct crossings (a ray grazing an edge or a vertex) are
  answered point by point with `trimesh`'s `contains` instead.
  """
  res = len(axis)
  xs, ys, zs = axis + origin[0], axis + origin[1], axis + origin[2]
  lo, hi = body.bounds
  ix = np.flatnonzero((xs >= lo[0]) & (xs <= hi[0]))
  iy = np.flatnonzero((ys >= lo[1]) & (ys <= hi[1]))
  out = np.zeros((res,) * 3, bool)
  if ix.size == 0 or iy.size == 0:
    return out
  gx, gy = np.meshgrid(ix, iy, indexing="ij")
  gx, gy = gx.ravel(), gy.ravel()
  start = zs[0] - 1.0 - (hi[2] - lo[2])
  origins = np.stack([xs[gx], ys[gy], np.full(gx.size, start)], -1)
  directions = np.tile([0.0, 0.0, 1.0], (gx.size, 1))
  locations, ray_index, _ = body.ray.intersects_location(origins, directions,
                                                         multiple_hits=True)
  hits = [[] for _ in range(gx.size)]
  for r, z in zip(ray_index, locations[:, 2]):
    hits[r].append(z)
  bad = []
  for r, zc in enumerate(hits):
    if not zc:
      continue
    zc = np.sort(np.asarray(zc))
    zc = zc[np.r_[True, np.diff(zc) > 1e-9]]  # an edge hit is reported twice
    if zc.size % 2:
      bad.append(r)
      continue
    col = np.zeros(res, bool)
    for z0, z1 in zip(zc[0::2], zc[1::2]):
      col |= (zs > z0) & (zs < z1)
    out[gx[r], gy[r]] = col
  if bad:
    bad = np.asarray(bad)
    pts = np.stack(np.broadcast_arrays(xs[gx[bad]][:, None], ys[gy[bad]][:, None],
                                       zs[None, :]), -1).reshape(-1, 3)
    out[gx[bad], gy[bad]] = body.contains(pts).reshape(len(bad), res)
  return out


def _occupancy(mesh, axis: np.ndarray, origin: np.ndarray) -> np.ndarray:
  """(R, R, R) voxel-centre occupancy, robust to meshes of several closed bodies."""
  # Ray parity is wrong where closed bodies overlap, so test each body alone.
  bodies = mesh.split(only_watertight=False) if mesh.body_count > 1 else [mesh]
  inside = np.zeros((len(axis),) * 3, bool)
  for body in bodies:
    if len(body.faces) < 4:
      continue
    # An open piece has no inside; its convex hull is the best guess we have.
    inside |= _column_occupancy(body if body.is_watertight else body.convex_hull,
                                axis, origin)
  return inside


def build_volume(mesh, resolution: int = 64, margin_voxels: int = 3,
                 surface_density: float = 8.0) -> Volume:
  """Builds the signed-distance grid of a (watertight) trimesh.

  Args:
    mesh: `trimesh.Trimesh`, object frame, metres.
    resolution: R voxels along each axis (>= 8).
    margin_voxels: empty voxels kept around the mesh's bounding box, so the
      surface never touches the grid border.
    surface_density: surface samples per voxel-face area used to find the
      voxels the surface passes through.

  Returns:
    Volume with `sdf (R, R, R)` float32, `origin (3,)` float32, `spacing ()`.

  Raises:
    ValueError: naming the problem when the mesh is empty or degenerate, or the
      resolution is too small.
  """
  if resolution < 8:
    raise ValueError(f"resolution must be >= 8, got {resolution}")
  if margin_voxels < 1 or 2 * margin_voxels >= resolution - 2:
    raise ValueError(f"margin_voxels={margin_voxels} does not fit resolution "
                     f"{resolution}")
  vertices = np.asarray(mesh.vertices, np.float64)
  if vertices.size == 0 or len(mesh.faces) == 0:
    raise ValueError("mesh has no vertices or faces")
  lo, hi = vertices.min(0), vertices.max(0)
  extent = float((hi - lo).max())
  if not np.isfinite(extent) or extent <= 0:
    raise ValueError(f"mesh has a degenerate bounding box {lo} .. {hi}")
  spacing = extent / (resolution - 1 - 2 * margin_voxels)
  center = 0.5 * (lo + hi)
  origin = center - 0.5 * spacing * (resolution - 1)
  axis = np.arange(resolution) * spacing
  inside = _occupancy(mesh, axis, origin)
  inside |= _surface_voxels(mesh, origin, spacing, resolution, surface_density)
  return volume_from_occupancy(inside, origin, spacing)


def _surface_voxels(mesh, origin, spacing, resolution, density) -> np.ndarray:
  """(R, R, R) bool: voxels (cubes around the centres) the surface passes through."""
  import trimesh
  count = int(min(2_000_000, max(1000, density * mesh.area / spacing ** 2)))
  samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
  samples = np.concatenate([np.asarray(samples), np.asarray(mesh.vertices)])
  idx = np.round((samples - origin) / spacing).astype(np.int64)
  idx = idx[np.all((idx >= 0) & (idx < resolution), axis=1)]
  out = np.zeros((resolution,) * 3, bool)
  out[idx[:, 0], idx[:, 1], idx[:, 2]] = True
  return out


def volume_from_occupancy(inside: np.ndarray, origin: np.ndarray,
                          spacing: float) -> Volume:
  """Signed distances (metres) from a boolean voxel occupancy `(R, R, R)`."""
  from scipy import ndimage
  inside = np.asarray(inside, bool)
  if inside.ndim != 3:
    raise ValueError(f"occupancy must be (R, R, R), got shape {inside.shape}")
  if inside.all() or not inside.any():
    # No surface inside the grid: a constant field (all in or all out).
    sdf = np.full(inside.shape, -spacing if inside.all() else spacing * inside.shape[0])
  else:
    d_out = ndimage.distance_transform_edt(~inside)  # distance to nearest inside voxel
    d_in = ndimage.distance_transform_edt(inside)    # distance to nearest outside voxel
    sdf = np.where(inside, -(d_in - 0.5), d_out - 0.5) * spacing
  return Volume(sdf=sdf.astype(np.float32),
                origin=np.asarray(origin, np.float32).reshape(3),
                spacing=np.asarray(spacing, np.float32))


def stack_volumes(volumes: list[Volume]) -> Volume:
  """Stacks volumes of one resolution into a batched Volume `(B, R, R, R)`."""
  if not volumes:
    raise ValueError("stack_volumes needs at least one volume")
  shapes = {v.sdf.shape for v in volumes}
  if len(shapes) != 1:
    raise ValueError(f"volumes have different resolutions: {sorted(shapes)}")
  return Volume(*(np.stack([np.asarray(getattr(v, f)) for v in volumes])
                  for f in Volume._fields))


def sdf_lookup(volume: Volume, points: jax.Array,
               outside_value: float = 1.0) -> jax.Array:
  """Trilinear signed distance at points (JAX; jit- and vmap-able).

  Args:
    volume: one Volume (`sdf (R, R, R)`).
    points: (..., 3) object frame.
    outside_value: returned for points outside the grid (metres, positive).

  Returns:
    (...,) signed distance, metres (< 0 inside).
  """
  sdf = jnp.asarray(volume.sdf)
  res = jnp.array(sdf.shape)
  g = (points - volume.origin) / volume.spacing  # continuous voxel coordinates
  in_grid = jnp.all((g >= 0) & (g <= res - 1), axis=-1)
  g = jnp.clip(g, 0.0, res - 1.0)
  i0 = jnp.clip(jnp.floor(g).astype(jnp.int32), 0, res - 2)
  t = g - i0
  out = 0.0
  for dx in (0, 1):
    wx = t[..., 0] if dx else 1.0 - t[..., 0]
    for dy in (0, 1):
      wy = t[..., 1] if dy else 1.0 - t[..., 1]
      for dz in (0, 1):
        wz = t[..., 2] if dz else 1.0 - t[..., 2]
        val = sdf[i0[..., 0] + dx, i0[..., 1] + dy, i0[..., 2] + dz]
        out = out + wx * wy * wz * val
  return jnp.where(in_grid, out, outside_value)


def sdf_lookup_np(volume: Volume, points: np.ndarray,
                  outside_value: float = 1.0) -> np.ndarray:
  """float64 NumPy reference of `sdf_lookup` (scipy's trilinear interpolation)."""
  from scipy import ndimage
  points = np.asarray(points, np.float64)
  sdf = np.asarray(volume.sdf, np.float64)
  g = (points.reshape(-1, 3) - np.asarray(volume.origin, np.float64)) / float(
      volume.spacing)
  res = np.array(sdf.shape)
  in_grid = np.all((g >= 0) & (g <= res - 1), axis=-1)
  vals = ndimage.map_coordinates(sdf, g.T, order=1, mode="nearest")
  return np.where(in_grid, vals, outside_value).reshape(points.shape[:-1])


@jax.jit
def inside(volume: Volume, points: jax.Array, tolerance: jax.Array) -> jax.Array:
  """`sdf_lookup(volume, points) <= tolerance`: inside or on the surface. (...,) bool."""
  return sdf_lookup(volume, points) <= tolerance
