"""Stand-in contact maps sampled from meshes (until/unless SGCR maps are given).

`region_map(mesh, n_points, rng)` picks a seed point on the mesh surface and keeps
the surface samples within `radius` of it whose normals lie within 75 degrees of the
seed's normal: a compact, graspable patch like an SGCR map. Rows follow the
`contact_maps.npz` layout (`points (N, 3)`, `normals (N, 3)`, `scores (N,)`,
`valid (N,)`, object frame, padded with valid = False).

`procedural_meshes(n, seed)` gives household-like primitives (boxes, cylinders,
capsules, spheres, mugs = cylinder + torus handle) at the peers' object scales
(longest side in {0.06, 0.08, 0.10, 0.12, 0.15} m), centred, z up; it is used only
when `second_grasp_jax.objects` is not available.
"""

from __future__ import annotations

import numpy as np
import trimesh

SCALES = (0.06, 0.08, 0.10, 0.12, 0.15)


def region_map(mesh: trimesh.Trimesh, n_points: int, rng: np.random.Generator,
               radius: float | None = None, n_candidates: int = 6000,
               face_mask: np.ndarray | None = None) -> dict:
  """One contact-map row sampled from a mesh (see the module docstring).

  Args:
    mesh: watertight-ish triangle mesh, object frame.
    n_points: N, the padded row length.
    rng: random generator.
    radius: patch radius (m); default 0.35 x the mesh's largest extent.
    n_candidates: surface samples drawn before selecting the patch.
    face_mask: (F,) bool, restrict the patch to these faces (a semantic part);
      then the normal test is dropped (a part such as a handle wraps around).

  Returns:
    dict with points (N, 3), normals (N, 3), scores (N,), valid (N,) bool.
  """
  pts, face = trimesh.sample.sample_surface(mesh, n_candidates,
                                            seed=int(rng.integers(1 << 31)))
  nrm = mesh.face_normals[face]
  radius = radius or 0.35 * float(np.max(mesh.extents))
  on_part = np.ones(len(pts), bool) if face_mask is None else face_mask[face]
  if not on_part.any():
    on_part[:] = True
  seed_i = int(rng.choice(np.flatnonzero(on_part)))
  dist = np.linalg.norm(pts - pts[seed_i], axis=1)
  if face_mask is None:
    keep = (dist < radius) & (nrm @ nrm[seed_i] > np.cos(np.deg2rad(75)))
  else:
    keep = (dist < radius) & on_part
  idx = np.flatnonzero(keep)
  rng.shuffle(idx)
  idx = idx[:n_points]
  out = {"points": np.zeros((n_points, 3), np.float32),
         "normals": np.zeros((n_points, 3), np.float32),
         "scores": np.zeros(n_points, np.float32),
         "valid": np.zeros(n_points, bool)}
  k = len(idx)
  out["points"][:k] = pts[idx]
  out["normals"][:k] = nrm[idx]
  out["scores"][:k] = 1.0 - dist[idx] / radius
  out["valid"][:k] = True
  return out


def _mug(size: float) -> trimesh.Trimesh:
  r, h = 0.35 * size, 0.9 * size
  body = trimesh.creation.cylinder(radius=r, height=h, sections=48)
  handle = trimesh.creation.torus(major_radius=0.28 * size, minor_radius=0.05 * size,
                                  major_sections=32, minor_sections=12)
  handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
  handle.apply_translation([r + 0.18 * size, 0, 0])
  return trimesh.util.concatenate([body, handle])


def procedural_meshes(n: int, seed: int = 0) -> list[tuple[str, trimesh.Trimesh]]:
  """n (name, mesh) pairs of household-like primitives (module docstring)."""
  rng = np.random.default_rng(seed)
  kinds = ("box", "cylinder", "capsule", "sphere", "mug")
  out = []
  for i in range(n):
    kind = kinds[i % len(kinds)]
    s = float(rng.choice(SCALES))
    if kind == "box":
      ext = s * np.array([1.0, rng.uniform(0.4, 1.0), rng.uniform(0.3, 1.0)])
      m = trimesh.creation.box(extents=ext)
    elif kind == "cylinder":
      m = trimesh.creation.cylinder(radius=s * rng.uniform(0.2, 0.4), height=s,
                                    sections=48)
    elif kind == "capsule":
      m = trimesh.creation.capsule(height=0.6 * s, radius=s * rng.uniform(0.15, 0.25))
    elif kind == "sphere":
      m = trimesh.creation.icosphere(subdivisions=3, radius=0.5 * s)
    else:
      m = _mug(s)
    m.apply_translation(-m.bounds.mean(axis=0))
    out.append((f"{kind}_{i:03d}", m))
  return out
