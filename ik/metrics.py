"""Pseudo-pose metrics: contact coverage Cov.@tau and penetration.

Cov.@tau (the paper's pseudo-pose table, after Wei et al. 2024 / Ma et al. 2025):
the percentage of hand surface points whose signed distance to the object surface
lies within [-tau, tau]. Hand surface points are area-uniform samples on the hand's
collision primitives (`kinematics.sample_geom_surface`), posed by MJX kinematics at
h; distances come from trimesh (closest point on the mesh, sign from containment).
We also report `inside`: the percentage of surface points deeper than 5 mm inside
the object (a pose that "covers" by sinking into the object is not a good pose),
and `below_table`: the percentage below the plane the upright object rests on (a
pose that reaches under the object cannot exist on the table).
"""

from __future__ import annotations

import functools

import jax
import numpy as np
import trimesh

from second_grasp_jax.ik import kinematics as kin_lib

TAUS = (0.002, 0.005)


@functools.lru_cache(maxsize=8)
def surface_kinematics(hand: str, n_surface: int = 1024, seed: int = 0):
  """(kin, jitted f(h (B, nq)) -> (B, S, 3)) for hand surface samples."""
  kin = kin_lib.load_kinematics(hand, n_surface=n_surface, seed=seed)
  f = jax.jit(jax.vmap(lambda h: kin_lib.points(kin, h, kin.surface_slice)))
  return kin, f


def signed_distance(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
  """(S,) signed distance of pts to the mesh surface, positive inside (trimesh)."""
  return trimesh.proximity.signed_distance(mesh, np.asarray(pts, np.float64))


def coverage(mesh: trimesh.Trimesh, hand_points: np.ndarray,
             taus=TAUS) -> dict:
  """Cov.@tau (%) for each tau, and `inside` (%), for one posed hand.

  Args:
    mesh: the object, same frame as the points.
    hand_points: (S, 3) hand surface samples at the pose.
    taus: thresholds in metres.
  """
  sd = signed_distance(mesh, hand_points)
  out = {f"cov{int(round(t * 1000))}": float(100.0 * np.mean(np.abs(sd) <= t))
         for t in taus}
  out["inside"] = float(100.0 * np.mean(sd > 0.005))
  out["below_table"] = below_table(mesh, hand_points)
  return out


def below_table(mesh: trimesh.Trimesh, hand_points: np.ndarray,
                margin: float = 0.002) -> float:
  """% of hand surface points below the plane the upright object rests on.

  That plane is the mesh's lowest vertex, object frame (z up); points more than
  `margin` below it would be inside the table in the lift env.
  """
  floor = float(mesh.bounds[0][2])
  return float(100.0 * np.mean(np.asarray(hand_points)[:, 2] < floor - margin))


_WORKER_MESHES: dict = {}


def _mesh_key(mesh: trimesh.Trimesh) -> tuple:
  import hashlib  # pylint: disable=g-import-not-at-top
  v, f = np.ascontiguousarray(mesh.vertices), np.ascontiguousarray(mesh.faces)
  return (v.shape, f.shape, hashlib.sha1(v.tobytes() + f.tobytes()).hexdigest())


def _coverage_arrays(key, vertices, faces, hand_points) -> dict:
  """`coverage` in a pool worker; meshes are rebuilt once per worker and kept."""
  mesh = _WORKER_MESHES.get(key)
  if mesh is None:
    if len(_WORKER_MESHES) > 512:
      _WORKER_MESHES.clear()
    mesh = _WORKER_MESHES[key] = trimesh.Trimesh(vertices, faces, process=False)
  return coverage(mesh, hand_points)


@functools.lru_cache(maxsize=1)
def _pool(workers: int):
  """A process pool for the trimesh distance queries, kept for the process.

  It uses "spawn" because forking a process that runs JAX threads can deadlock.
  """
  import atexit  # pylint: disable=g-import-not-at-top
  import concurrent.futures  # pylint: disable=g-import-not-at-top
  import multiprocessing  # pylint: disable=g-import-not-at-top
  pool = concurrent.futures.ProcessPoolExecutor(
      workers, mp_context=multiprocessing.get_context("spawn"))
  atexit.register(pool.shutdown)
  return pool


def default_workers() -> int:
  """Processes for coverage: the machine's cores, at most 16."""
  import os  # pylint: disable=g-import-not-at-top
  return max(1, min(os.cpu_count() or 1, 16))


def coverage_batch(hand: str, meshes: list, h: np.ndarray,
                   n_surface: int = 1024, workers: int | None = None) -> dict:
  """Mean coverage over rows: meshes[i] posed against hand configuration h[i].

  The signed distances (trimesh, on the CPU) dominate the IK bench. With
  workers > 1 the rows are spread over a process pool; the results do not
  depend on it.

  Args:
    workers: processes (None: `default_workers()`).

  Returns:
    dict cov2, cov5, inside, below_table: means (%) over rows; per_row: list
    of dicts.
  """
  _, f = surface_kinematics(hand, n_surface)
  pts = np.asarray(f(np.asarray(h, np.float32)))
  workers = default_workers() if workers is None else int(workers)
  rows = None
  if workers > 1 and len(meshes) > 1:
    chunk = max(1, len(meshes) // (4 * workers))
    try:
      # Plain arrays, not Trimesh objects: a Trimesh whose spatial index has
      # been built arrives broken in the worker (trimesh 5.2.4, IndexError).
      mesh_keys = [_mesh_key(m) for m in meshes]
      verts = [np.asarray(m.vertices) for m in meshes]
      faces = [np.asarray(m.faces) for m in meshes]
      rows = list(_pool(workers).map(_coverage_arrays, mesh_keys, verts, faces,
                                     pts, chunksize=chunk))
    except Exception as e:  # pylint: disable=broad-except
      # e.g. a __main__ that spawn cannot re-import (python - < script)
      import warnings  # pylint: disable=g-import-not-at-top
      warnings.warn(f"coverage: process pool failed ({type(e).__name__}: {e}); "
                    "computing serially")
      _pool.cache_clear()
  if rows is None:
    rows = [coverage(m, p) for m, p in zip(meshes, pts)]
  keys = rows[0].keys() if rows else ("cov2", "cov5", "inside", "below_table")
  out = {k: float(np.mean([r[k] for r in rows])) if rows else 0.0 for k in keys}
  out["per_row"] = rows
  return out


def sdf_grid(mesh: trimesh.Trimesh, resolution: int = 24, margin: float = 0.03,
             n_surface: int = 30000, seed: int = 0) -> dict:
  """Signed-distance grid of a mesh (positive OUTSIDE), for the solver's SDF rows.

  Unsigned distance from a k-d tree over `n_surface` area-uniform surface samples
  (error ~ the sample spacing, about 1 mm for a 10 cm object), sign from
  `mesh.contains` (ray tests): fast enough for hundreds of objects on a CPU.

  Returns:
    dict grid (G, G, G) float32 over the bounding box grown by `margin`, origin
    (3,), spacing () (cubic cells; G = resolution along the longest side).
  """
  from scipy.spatial import cKDTree
  lo = mesh.bounds[0] - margin
  hi = mesh.bounds[1] + margin
  spacing = float(np.max(hi - lo) / (resolution - 1))
  axes = [lo[i] + spacing * np.arange(resolution) for i in range(3)]
  pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
  surf, _ = trimesh.sample.sample_surface(mesh, n_surface, seed=seed)
  dist, _ = cKDTree(surf).query(pts)
  inside = mesh.contains(pts)
  sd = np.where(inside, -dist, dist)
  return {"grid": sd.reshape((resolution,) * 3).astype(np.float32),
          "origin": lo.astype(np.float32), "spacing": np.float32(spacing)}
