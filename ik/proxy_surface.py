"""Contact maps moved onto the collision proxies the simulator uses.

The contact maps are sampled on the object's mesh, but the env collides the hand
with oriented-box proxies of the object's convex pieces (`objects/collision.py`),
which hold the mesh: a bottle's round side lies inside its box, so a pad placed
on a map point is up to (sqrt(2) - 1) r inside the box (on `runs/gpu_split`, 49.2 %
of the valid map points are more than 2 mm inside; docs/benchmarks/train.md).
With `ik.proxy_surface` on, each point y with normal n is moved out along n to
the first point of the proxies' surface, y + t n with t the least >= 0 that
leaves the union of boxes (at most `max_push`, else the nearest surface point), and its normal becomes the
proxies' outward normal there; the IK then places the pads where the simulated
object really is.

`push_onto_boxes` is jitted and vmapped over rows; `proxy_surface_maps` loads
each row's boxes from the objects folder.
"""

from __future__ import annotations

import functools
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from second_grasp_jax.envs import rewards
from second_grasp_jax.progress import warn


def push_onto_boxes(points: jax.Array, normals: jax.Array, valid: jax.Array,
                    box_center: jax.Array, box_quat: jax.Array,
                    box_half: jax.Array, box_valid: jax.Array,
                    max_push: float = 0.02, iterations: int = 32
                    ) -> tuple[jax.Array, jax.Array, jax.Array]:
  """Moves points inside a union of boxes out along their normals (one map).

  Sphere tracing from inside: a step of |phi| never crosses the surface (phi is
  the distance to it), so the points approach the exit point monotonically.
  A point still inside after `max_push` along its normal (a normal nearly
  along a box face, or into the object) goes to the nearest surface point
  instead, by steps along the SDF gradient from the map point (or, where
  those stay inside overlapping boxes, from the traced point). Where boxes
  overlap, a few points can stay up to a few millimetres inside.

  Args:
    points, normals: (N, 3) object frame (unit normals); valid: (N,) bool.
    box_center, box_quat, box_half: (P, 3), (P, 4) w-first, (P, 3); box_valid: (P,).
    max_push: m, the most a point moves (a normal pointing into the object).
    iterations: sphere-tracing steps.

  Returns:
    points (N, 3) on or outside the boxes (invalid ones unchanged); normals
    (N, 3): the boxes' outward unit normal at the moved point (the input one
    where the point was outside already or is invalid); push (N,) m moved
    (up to max_push, more for a point sent to the nearest surface).
  """
  sdf = lambda x: rewards.box_sdf(x, box_center, box_quat, box_half, box_valid)

  def step(t, _):
    phi = sdf(points + t[:, None] * normals)
    return jnp.minimum(jnp.where(phi < 0, t - phi, t), max_push), None

  t, _ = jax.lax.scan(step, jnp.zeros(points.shape[0], points.dtype), None,
                      length=iterations)
  t = jnp.where(valid, t, 0.0)
  raw_grad = jax.vmap(jax.grad(lambda x: sdf(x[None])[0]))
  def grad_fn(x):
    g = raw_grad(x)
    return g / jnp.maximum(jnp.linalg.norm(g, axis=-1, keepdims=True), 1e-9)

  def nearest(x, _):
    # x - phi grad lands on the nearest face of the box that phi comes from
    # (in one step, but for ties between faces and overlapping boxes)
    phi = sdf(x)
    return jnp.where((phi < 0)[:, None], x - phi[:, None] * grad_fn(x), x), None

  # a point still inside at max_push restarts from where it was: the nearest
  # surface point of the map point, not of one max_push deeper along n
  traced = points + t[:, None] * normals
  failed = (t >= max_push) & (sdf(traced) < 0)
  from_traced, _ = jax.lax.scan(nearest, traced, None, length=8)
  from_point, _ = jax.lax.scan(nearest, points, None, length=8)
  # where boxes overlap the steps from the map point can stay inside; then the
  # ones from the traced point, which get out more often but land further away
  use_point = failed & (sdf(from_point) > -1e-5)
  moved = jnp.where(use_point[:, None], from_point, from_traced)
  moved = jnp.where(valid[:, None], moved, points)
  grad = grad_fn(moved)
  push = jnp.linalg.norm(moved - points, axis=-1)
  new_normals = jnp.where((push > 0)[:, None], grad, normals)
  return moved, new_normals, push


@functools.lru_cache(maxsize=None)
def _batched(max_push: float):
  return jax.jit(jax.vmap(functools.partial(push_onto_boxes, max_push=max_push)))


_box_sdf_batched = jax.jit(jax.vmap(rewards.box_sdf))   # (M, N, 3) -> (M, N)


def load_boxes(objects_dir, object_index: np.ndarray, show_progress: bool = True
               ) -> tuple[np.ndarray, ...]:
  """Per-row box proxies from each object's collision.npz.

  Returns:
    center (M, P, 3), quat (M, P, 4), half (M, P, 3), box_valid (M, P) float32,
    and ok (M,) bool: False for rows whose object has no readable collision
    arrays (a warning names it; those rows are left as they are).

  Raises:
    ValueError: naming `objects_dir` when an index is outside its manifest.
  """
  from second_grasp_jax.ik import pipeline
  from second_grasp_jax.progress import progress
  records, distinct, row_object = pipeline.row_objects(objects_dir, object_index)
  boxes, ok = [], []
  it = progress(distinct, desc="proxy boxes", unit="obj") if show_progress else distinct
  for i in it:
    try:
      c = records[i].collision()
      half = np.asarray(c["box_half"], np.float32)
      if not np.all(half > 0, axis=1).any():
        raise ValueError("no box with positive size")
      boxes.append((np.asarray(c["box_center"], np.float32),
                    np.asarray(c["box_quat"], np.float32), half))
      ok.append(True)
    except Exception as e:  # one broken object must not stop the stage
      warn(f"ik: object {records[i].id} ({objects_dir}): no collision proxies "
           f"({type(e).__name__}: {e}); its rows get no proxy terms (maps stay on "
           "the mesh surface, no clearance rows)")
      boxes.append((np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3))))
      ok.append(False)
  p = max(1, max(len(h) for _, _, h in boxes))
  def padded(center, quat, half):
    # padding boxes: zero size, marked invalid
    n = p - len(half)
    return (np.concatenate([center, np.zeros((n, 3))]),
            np.concatenate([quat, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))]),
            np.concatenate([half, np.zeros((n, 3))]))
  center, quat, half = (np.stack(a).astype(np.float32)
                        for a in zip(*(padded(*b) for b in boxes)))
  box_valid = np.all(half > 0, axis=-1).astype(np.float32)
  return (center[row_object], quat[row_object], half[row_object],
          box_valid[row_object], np.asarray(ok)[row_object])


def proxy_surface_maps(objects_dir, object_index: np.ndarray, points: np.ndarray,
                       normals: np.ndarray, valid: np.ndarray,
                       max_push: float = 0.02, show_progress: bool = True,
                       boxes: tuple[np.ndarray, ...] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, dict]:
  """Every row's map moved onto its object's proxies (module docstring).

  Args:
    objects_dir: the objects folder the maps refer to.
    object_index: (M,) manifest index of each row's object.
    points, normals: (M, N, 3); valid: (M, N) bool.
    max_push: m, the most a point moves.
    boxes: `load_boxes(objects_dir, object_index)` when already loaded.

  Returns:
    points, normals (M, N, 3) float32, and stats: the share of valid points
    more than 2 mm inside the boxes before the move and the median depth of
    those inside (mm), the share moved more than 2 mm, and the median and
    largest push (mm).
  """
  center, quat, half, box_valid, ok = boxes if boxes is not None else \
      load_boxes(objects_dir, object_index, show_progress)
  row_valid = np.asarray(valid, bool) & ok[:, None]
  points32 = np.asarray(points, np.float32)
  moved, new_n, t = _batched(float(max_push))(
      points32, np.asarray(normals, np.float32), row_valid,
      center, quat, half, box_valid)
  depth = -np.asarray(_box_sdf_batched(points32, center, quat, half, box_valid))[row_valid]
  t = np.asarray(t)[row_valid]
  inside = depth[depth > 0]
  stats = {"inside_over_2mm_pct": float(100 * np.mean(depth > 2e-3)) if t.size else 0.0,
           "median_inside_depth_mm": float(1000 * np.median(inside)) if inside.size else 0.0,
           "moved_over_2mm_pct": float(100 * np.mean(t > 2e-3)) if t.size else 0.0,
           "median_push_mm": float(1000 * np.median(t)) if t.size else 0.0,
           "max_push_mm": float(1000 * np.max(t)) if t.size else 0.0}
  keep = ~row_valid[..., None]
  return (np.where(keep, points, np.asarray(moved)).astype(np.float32),
          np.where(keep, normals, np.asarray(new_n)).astype(np.float32), stats)
