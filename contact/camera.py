"""The paper's four fixed cameras and the pinhole maths between pixels and 3D.

Views, in this order: `("front", "back", "left", "right")`, looking horizontally
(with a small downward elevation) at the centre of the object's bounding sphere
from the -y, +y, -x and +x sides of the object frame (z up). The distance is
chosen so the bounding sphere fills the image up to a margin.

Camera frame: OpenCV (x right, y down, z forward). Pixel convention: the integer
pixel `(u, v)` = (column, row) is the pixel centre, so `depth[v, u]` belongs to
`uv = (u, v)` and a projected point lands on pixel `round(uv)`.

Every maths primitive exists twice, with the same signature: a NumPy version
(suffix `_np`, float64-friendly, for the CPU stages and reference tests) and a
`jax.numpy` version (no suffix; pure, jit- and vmap-able).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

VIEW_NAMES = ("front", "back", "left", "right")
# Direction from the object centre to each camera (object frame, before elevation).
_VIEW_DIRECTIONS = {
    "front": (0.0, -1.0, 0.0),
    "back": (0.0, 1.0, 0.0),
    "left": (-1.0, 0.0, 0.0),
    "right": (1.0, 0.0, 0.0),
}
# Neighbouring views (sharing part of their field of view), for cross-view checks.
VIEW_NEIGHBOURS = {0: (2, 3), 1: (2, 3), 2: (0, 1), 3: (0, 1)}


class Cameras(NamedTuple):
  """A rig of I pinhole cameras (all arrays float32)."""
  K: np.ndarray             # (I, 3, 3) intrinsics
  world_to_cam: np.ndarray  # (I, 4, 4)
  cam_to_world: np.ndarray  # (I, 4, 4)
  width: int
  height: int


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
  """Pinhole intrinsics with square pixels and a centred principal point.

  Args:
    width, height: image size in pixels.
    fov_deg: field of view across the smaller image side.

  Returns:
    K (3, 3) float64.
  """
  if width <= 0 or height <= 0:
    raise ValueError(f"image size must be positive, got width={width}, height={height}")
  if not 1.0 <= fov_deg <= 170.0:
    raise ValueError(f"fov_deg must be in [1, 170], got {fov_deg}")
  f = 0.5 * min(width, height) / np.tan(np.deg2rad(fov_deg) / 2)
  return np.array([[f, 0.0, (width - 1) / 2],
                   [0.0, f, (height - 1) / 2],
                   [0.0, 0.0, 1.0]])


def look_at(eye: np.ndarray, target: np.ndarray,
            up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
  """OpenCV cam_to_world (4, 4) for a camera at `eye` looking at `target`.

  The camera's -y axis (image up) is as close to `up` as possible.
  """
  eye = np.asarray(eye, np.float64)
  forward = np.asarray(target, np.float64) - eye
  norm = np.linalg.norm(forward)
  if not norm > 0:
    raise ValueError("look_at: eye and target coincide")
  z = forward / norm
  x = np.cross(-np.asarray(up, np.float64), z)  # right = down x forward
  if np.linalg.norm(x) < 1e-9:
    raise ValueError("look_at: viewing direction is parallel to `up`")
  x /= np.linalg.norm(x)
  y = np.cross(z, x)
  out = np.eye(4)
  out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, y, z, eye
  return out


def invert_rigid(T: np.ndarray) -> np.ndarray:
  """Inverse of rigid transforms (..., 4, 4), NumPy."""
  R, t = T[..., :3, :3], T[..., :3, 3]
  out = np.zeros_like(T)
  Rt = np.swapaxes(R, -1, -2)
  out[..., :3, :3] = Rt
  out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
  out[..., 3, 3] = 1.0
  return out


def fixed_views(center: np.ndarray, radius: float, width: int = 256,
                height: int = 256, fov_deg: float = 40.0,
                elevation_deg: float = 20.0, margin: float = 1.1) -> Cameras:
  """The four fixed views around a bounding sphere.

  Args:
    center: (3,) bounding-sphere centre, object frame.
    radius: bounding-sphere radius (metres, > 0).
    width, height: image size.
    fov_deg: field of view across the smaller image side.
    elevation_deg: cameras look down at this angle (0 = horizontal).
    margin: >= 1; the sphere's image spans 1/margin of the smaller side.

  Returns:
    Cameras with arrays of I = 4 views in `VIEW_NAMES` order.
  """
  radius = float(radius)
  if not np.isfinite(radius) or radius <= 0:
    raise ValueError(f"radius must be positive and finite, got {radius}")
  center = np.asarray(center, np.float64).reshape(3)
  if not np.all(np.isfinite(center)):
    raise ValueError(f"center must be finite, got {center}")
  if margin < 1.0:
    raise ValueError(f"margin must be >= 1, got {margin}")
  K = intrinsics(width, height, fov_deg)
  # A sphere of radius r at distance d subtends a half angle asin(r / d).
  half = np.deg2rad(fov_deg) / 2
  distance = margin * radius / np.sin(half)
  elev = np.deg2rad(elevation_deg)
  c2w = []
  for name in VIEW_NAMES:
    horiz = np.asarray(_VIEW_DIRECTIONS[name])
    direction = np.cos(elev) * horiz + np.sin(elev) * np.array([0.0, 0.0, 1.0])
    c2w.append(look_at(center + distance * direction, center))
  c2w = np.stack(c2w)
  return Cameras(K=np.repeat(K[None], len(VIEW_NAMES), 0).astype(np.float32),
                 world_to_cam=invert_rigid(c2w).astype(np.float32),
                 cam_to_world=c2w.astype(np.float32), width=int(width),
                 height=int(height))


def views_for_mesh(mesh, width: int = 256, height: int = 256, fov_deg: float = 40.0,
                   elevation_deg: float = 20.0, margin: float = 1.1) -> Cameras:
  """`fixed_views` around a trimesh's bounding sphere (centre = AABB centre)."""
  vertices = np.asarray(mesh.vertices, np.float64)
  if vertices.size == 0:
    raise ValueError("mesh has no vertices")
  center = 0.5 * (vertices.min(0) + vertices.max(0))
  radius = float(np.linalg.norm(vertices - center, axis=1).max())
  return fixed_views(center, max(radius, 1e-6), width, height, fov_deg,
                     elevation_deg, margin)


# ---------------------------------------------------------------------------
# Maths primitives, written once against an array module (np or jnp).


def _pixel_grid(xp, height: int, width: int):
  v, u = xp.meshgrid(xp.arange(height), xp.arange(width), indexing="ij")
  return xp.stack([u, v], -1)  # (H, W, 2) as (u, v)


def _backproject_pixels(xp, uv, z, K, cam_to_world):
  fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
  x = (uv[..., 0] - cx) / fx * z
  y = (uv[..., 1] - cy) / fy * z
  p_cam = xp.stack([x, y, z], -1)
  # einsum, not @: NumPy's small BLAS products oversubscribe a busy CPU.
  return xp.einsum("...j,ij->...i", p_cam, cam_to_world[:3, :3]) + cam_to_world[:3, 3]


def _backproject(xp, depth, K, cam_to_world):
  height, width = depth.shape
  uv = _pixel_grid(xp, height, width).astype(depth.dtype)
  return _backproject_pixels(xp, uv, depth, K, cam_to_world)


def _project(xp, points, K, world_to_cam):
  p_cam = (xp.einsum("...j,ij->...i", points, world_to_cam[:3, :3])
           + world_to_cam[:3, 3])
  z = p_cam[..., 2]
  safe_z = xp.where(xp.abs(z) > 1e-12, z, 1e-12)
  u = K[0, 0] * p_cam[..., 0] / safe_z + K[0, 2]
  v = K[1, 1] * p_cam[..., 1] / safe_z + K[1, 2]
  return xp.stack([u, v], -1), z


def _sample_depth(xp, depth, uv):
  height, width = depth.shape
  pix = xp.round(uv).astype(xp.int32)
  inside = ((pix[..., 0] >= 0) & (pix[..., 0] < width) &
            (pix[..., 1] >= 0) & (pix[..., 1] < height))
  u = xp.clip(pix[..., 0], 0, width - 1)
  v = xp.clip(pix[..., 1], 0, height - 1)
  d = depth[v, u]
  return xp.where(inside, d, 0.0).astype(depth.dtype), inside


def _reproject(xp, uv_i, depth_i, K_i, cam_to_world_i, K_j, world_to_cam_j,
               depth_j):
  height, width = depth_i.shape
  pix = xp.clip(xp.round(uv_i).astype(xp.int32), 0,
                xp.array([width - 1, height - 1]))
  z_i = depth_i[pix[..., 1], pix[..., 0]]
  points = _backproject_pixels(xp, pix.astype(depth_i.dtype), z_i, K_i,
                               cam_to_world_i)
  uv_j, z_j = _project(xp, points, K_j, world_to_cam_j)
  d_j, inside = _sample_depth(xp, depth_j, uv_j)
  valid = (z_i > 0) & (z_j > 0) & inside & (d_j > 0)
  delta = xp.where(valid, xp.abs(d_j - z_j), xp.inf)
  return uv_j, z_j, delta, valid


# ---------------------------------------------------------------------------
# NumPy versions.


def backproject_np(depth: np.ndarray, K: np.ndarray,
                   cam_to_world: np.ndarray) -> np.ndarray:
  """Lifts every pixel of a depth map to world points.

  Args:
    depth: (H, W) camera z (0 on background; those pixels land on the camera
      centre, so mask them with `depth > 0`).
    K: (3, 3) intrinsics.
    cam_to_world: (4, 4) OpenCV camera-to-world transform.

  Returns:
    points (H, W, 3), world frame.
  """
  return _backproject(np, np.asarray(depth), np.asarray(K), np.asarray(cam_to_world))


def backproject_pixels_np(uv: np.ndarray, z: np.ndarray, K: np.ndarray,
                          cam_to_world: np.ndarray) -> np.ndarray:
  """Lifts pixels `uv (N, 2)` with camera depths `z (N,)` to world points (N, 3)."""
  return _backproject_pixels(np, np.asarray(uv), np.asarray(z), np.asarray(K),
                             np.asarray(cam_to_world))


def project_np(points: np.ndarray, K: np.ndarray,
               world_to_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Projects world points (..., 3) to pixels.

  Returns:
    uv (..., 2) continuous pixel coordinates (round to index `depth[v, u]`) and
    z (..., ) camera depth (<= 0 means behind the camera; uv is then garbage).
  """
  return _project(np, np.asarray(points), np.asarray(K), np.asarray(world_to_cam))


def sample_depth_np(depth: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Nearest-pixel depth at `uv (N, 2)`: (depth (N,), inside-image (N,) bool);
  0 outside the image."""
  return _sample_depth(np, np.asarray(depth), np.asarray(uv))


def reproject_np(uv_i, depth_i, K_i, cam_to_world_i, K_j, world_to_cam_j, depth_j):
  """Carries pixels of view i into view j (the SGCR depth-consistency test).

  Args:
    uv_i: (N, 2) pixels (u, v) of view i (rounded to the nearest pixel).
    depth_i: (H, W) depth of view i; depth_j: (H, W) depth of view j.
    K_i, K_j: (3, 3); cam_to_world_i, world_to_cam_j: (4, 4).

  Returns:
    uv_j (N, 2) continuous pixels in view j, z_j (N,) the re-projected depth
    z_{i->j}, delta (N,) |D_j(uv_j) - z_j| (inf where not valid) and valid (N,)
    bool: the pixel has depth in view i, lands inside view j in front of the
    camera on an object pixel. Consistent: `valid & (delta < tau)`.
  """
  return _reproject(np, np.asarray(uv_i), np.asarray(depth_i), np.asarray(K_i),
                    np.asarray(cam_to_world_i), np.asarray(K_j),
                    np.asarray(world_to_cam_j), np.asarray(depth_j))


# ---------------------------------------------------------------------------
# JAX versions (same signatures and semantics; jit- and vmap-able).


@jax.jit
def backproject(depth: jax.Array, K: jax.Array, cam_to_world: jax.Array) -> jax.Array:
  """JAX `backproject_np`: depth (H, W) -> world points (H, W, 3)."""
  return _backproject(jnp, jnp.asarray(depth), jnp.asarray(K),
                      jnp.asarray(cam_to_world))


@jax.jit
def backproject_pixels(uv: jax.Array, z: jax.Array, K: jax.Array,
                       cam_to_world: jax.Array) -> jax.Array:
  """JAX `backproject_pixels_np`: uv (N, 2), z (N,) -> world points (N, 3)."""
  return _backproject_pixels(jnp, jnp.asarray(uv), jnp.asarray(z), jnp.asarray(K),
                             jnp.asarray(cam_to_world))


@jax.jit
def project(points: jax.Array, K: jax.Array,
            world_to_cam: jax.Array) -> tuple[jax.Array, jax.Array]:
  """JAX `project_np`: points (..., 3) -> (uv (..., 2), z (...,))."""
  return _project(jnp, jnp.asarray(points), jnp.asarray(K), jnp.asarray(world_to_cam))


@jax.jit
def sample_depth(depth: jax.Array, uv: jax.Array) -> tuple[jax.Array, jax.Array]:
  """JAX `sample_depth_np`."""
  return _sample_depth(jnp, jnp.asarray(depth), jnp.asarray(uv))


@jax.jit
def reproject(uv_i, depth_i, K_i, cam_to_world_i, K_j, world_to_cam_j, depth_j):
  """JAX `reproject_np`: (uv_j (N, 2), z_j (N,), delta (N,), valid (N,))."""
  return _reproject(jnp, jnp.asarray(uv_i), jnp.asarray(depth_i), jnp.asarray(K_i),
                    jnp.asarray(cam_to_world_i), jnp.asarray(K_j),
                    jnp.asarray(world_to_cam_j), jnp.asarray(depth_j))
