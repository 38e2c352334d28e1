"""User meshes: find, load, check, repair and normalise them.

Accepted: OBJ, STL, PLY, OFF, GLB/GLTF (scene geometry is concatenated with its
node transforms) and the DexGraspNet layout `meshdata/<code>/coacd/decomposed.obj`.

Bad meshes are repaired where that is sensible, with a warning saying what was
done (non-finite vertices, degenerate or duplicate faces, millimetre units,
too many faces, holes, overlapping closed bodies), or rejected with a
`MeshError(path, reason)`. Normalisation: the bounding-box centre goes to the
origin and the mesh is scaled so that one chosen extent (config
`imports.scale_extent`) equals the target scale. Orientation is kept as is.
"""

from __future__ import annotations

import pathlib
import re
from typing import Iterable

import numpy as np
import trimesh

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
# "native": the file's own size (metres, or millimetres by `imports.mm_extent`),
# only centred: for meshes already at real-world size (YCB, scans).
SCALE_EXTENTS = ("half_diagonal", "diagonal", "max_extent", "native")


class MeshError(ValueError):
  """A mesh file that cannot be used; names the file and the reason."""

  def __init__(self, path, reason: str):
    self.path, self.reason = str(path), reason
    super().__init__(f"{path}: {reason}")


def _safe_id(text: str) -> str:
  return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "mesh"


def find_meshes(src_dir: str | pathlib.Path) -> list[tuple[str, pathlib.Path]]:
  """(object id, path) of every mesh under `src_dir`, sorted by path.

  A DexGraspNet tree (`<code>/coacd/decomposed.obj`, usually under `meshdata/`)
  yields one mesh per code, named by the code; otherwise every mesh file is
  taken, named by its path relative to `src_dir`.

  Raises:
    ValueError: if `src_dir` is not a directory.
  """
  src = pathlib.Path(src_dir)
  if not src.is_dir():
    raise ValueError(f"mesh folder {src} does not exist or is not a directory")
  dex = sorted(src.rglob("coacd/decomposed.obj"))
  if dex:
    return [(_safe_id(p.parent.parent.name), p) for p in dex]
  files = sorted(p for p in src.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
  out, seen = [], set()
  for p in files:
    rel = p.relative_to(src)
    oid = _safe_id("__".join(rel.with_suffix("").parts))
    if oid in seen:  # mug.obj and mug.stl side by side
      oid = _safe_id(f"{oid}_{p.suffix.lstrip('.').lower()}")
    seen.add(oid)
    out.append((oid, p))
  return out


def dexgraspnet_category(code: str) -> str:
  """The category in a DexGraspNet code such as `core-mug-8570d9a8...` ("mug")."""
  parts = code.split("-")
  return parts[1].lower() if len(parts) >= 3 else "unknown"


def load_mesh_file(path: str | pathlib.Path) -> trimesh.Trimesh:
  """Reads one mesh file as a single Trimesh (scenes concatenated), unprocessed.

  Raises:
    MeshError: unreadable file, no triangles.
  """
  path = pathlib.Path(path)
  try:
    loaded = trimesh.load(path, process=False)
  except Exception as e:  # parsers raise anything on a corrupt file
    raise MeshError(path, f"cannot read ({type(e).__name__}: {e})") from None
  if isinstance(loaded, trimesh.Scene):
    meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
    if not meshes:
      raise MeshError(path, "empty mesh (scene without triangle geometry)")
    loaded = trimesh.util.concatenate(meshes)
  if not isinstance(loaded, trimesh.Trimesh):
    raise MeshError(path, f"no triangles (got a {type(loaded).__name__})")
  return trimesh.Trimesh(np.asarray(loaded.vertices, np.float64),
                         np.asarray(loaded.faces, np.int64), process=False)


def _union_bodies(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
  """Boolean union of the closed bodies of a mesh (None if some body is open)."""
  import manifold3d as mf
  bodies = mesh.split(only_watertight=False)
  if len(bodies) < 2 or not all(b.is_watertight for b in bodies):
    return None
  solids = []
  for b in bodies:
    if b.volume < 0:
      b.invert()
    solid = mf.Manifold(mf.Mesh(vert_properties=np.asarray(b.vertices, np.float32),
                                tri_verts=np.asarray(b.faces, np.uint32)))
    if solid.status() != mf.Error.NoError:
      return None
    solids.append(solid)
  out = mf.Manifold.batch_boolean(solids, mf.OpType.Add).to_mesh()
  result = trimesh.Trimesh(np.asarray(out.vert_properties[:, :3], np.float64),
                           np.asarray(out.tri_verts, np.int64), process=False)
  return result if result.is_watertight else None


def repair_mesh(mesh: trimesh.Trimesh, path, cfg) -> tuple[trimesh.Trimesh, list[str]]:
  """Checks and repairs one mesh (file units in, metres out, not yet normalised).

  Args:
    mesh: the raw mesh.
    path: its file, for messages.
    cfg: the `imports` config section.

  Returns:
    (mesh, notes): the repaired mesh and what was done, one note per repair.

  Raises:
    MeshError: empty, all vertices non-finite, only degenerate faces, flat, or
      (with `require_watertight`) not closable.
  """
  notes: list[str] = []
  v = np.asarray(mesh.vertices, np.float64)
  f = np.asarray(mesh.faces, np.int64)
  if len(v) == 0 or len(f) == 0:
    raise MeshError(path, "empty mesh (no vertices or faces)")
  if f.min() < 0 or f.max() >= len(v):
    raise MeshError(path, "faces index missing vertices")
  bad_v = ~np.all(np.isfinite(v), axis=1)
  if bad_v.any():
    keep = ~bad_v[f].any(axis=1)
    if not keep.any():
      raise MeshError(path, "all vertices are NaN/inf")
    notes.append(f"removed {int((~keep).sum())} faces with NaN/inf vertices")
    f = f[keep]
    v = np.where(bad_v[:, None], 0.0, v)
  mesh = trimesh.Trimesh(v, f, process=False)
  mesh.remove_unreferenced_vertices()
  mesh.merge_vertices()
  n0 = len(mesh.faces)
  mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
  if len(mesh.faces) == 0:
    raise MeshError(path, "only degenerate (zero-area) faces")
  if len(mesh.faces) < n0:
    notes.append(f"removed {n0 - len(mesh.faces)} degenerate faces")
  n0 = len(mesh.faces)
  mesh.update_faces(mesh.unique_faces())
  if len(mesh.faces) < n0:
    notes.append(f"removed {n0 - len(mesh.faces)} duplicate faces")
  mesh.remove_unreferenced_vertices()
  extents = mesh.extents
  if extents.max() <= 0 or extents.min() <= 1e-9 * extents.max():
    raise MeshError(path, f"flat mesh (extents {np.round(extents, 6).tolist()}): no volume")
  unit = 1.0
  if extents.max() > cfg.mm_extent:
    unit = 1e-3
    mesh.apply_scale(unit)
    notes.append(f"extent {extents.max():.4g} > {cfg.mm_extent:g}: taken as millimetres, "
                 "converted to metres")
  if len(mesh.faces) > cfg.max_faces:
    n0 = len(mesh.faces)
    mesh = mesh.simplify_quadric_decimation(face_count=cfg.max_faces)
    notes.append(f"decimated {n0} -> {len(mesh.faces)} faces (cap {cfg.max_faces})")
  # Several closed bodies (DexGraspNet's convex pieces) may overlap: a closed
  # but self-intersecting surface double-counts volume, so union them.
  unioned = _union_bodies(mesh)
  if unioned is not None:
    notes.append(f"unioned {len(mesh.split(only_watertight=False))} closed bodies")
    mesh = unioned
  if not mesh.is_watertight:
    trimesh.repair.fill_holes(mesh)
    if mesh.is_watertight:
      notes.append("filled holes")
    elif cfg.require_watertight:
      raise MeshError(path, "open or non-manifold mesh that hole filling cannot close")
    else:
      notes.append("open or non-manifold mesh kept: mass from its convex hull")
  if mesh.is_watertight:
    trimesh.repair.fix_normals(mesh)
    if mesh.volume < 0:
      mesh.invert()
  mesh.metadata["unit_scale"] = unit  # file units -> metres
  return mesh, notes


def normalise(mesh: trimesh.Trimesh, scale: float, scale_extent: str) -> trimesh.Trimesh:
  """Centres the bounding box at the origin and scales `scale_extent` to `scale` m
  (`scale_extent="native"`: no scaling, `scale` unused)."""
  if scale_extent not in SCALE_EXTENTS:
    raise ValueError(f"imports.scale_extent must be one of {SCALE_EXTENTS}, "
                     f"got {scale_extent!r}")
  if not np.isfinite(scale) or scale <= 0:
    raise ValueError(f"scale must be a positive number of metres, got {scale}")
  lo, hi = mesh.bounds
  if scale_extent == "native":
    factor = 1.0
  else:
    current = {"half_diagonal": np.linalg.norm(hi - lo) / 2,
               "diagonal": np.linalg.norm(hi - lo),
               "max_extent": np.max(hi - lo)}[scale_extent]
    factor = scale / current
  out = mesh.copy()
  out.apply_translation(-(lo + hi) / 2)
  out.apply_scale(factor)
  # x_out = factor * (unit * x_file - centre): kept to map source pieces too.
  out.metadata["from_file"] = dict(unit=float(mesh.metadata.get("unit_scale", 1.0)),
                                   centre=((lo + hi) / 2).tolist(),
                                   factor=float(factor))
  return out


def load_user_mesh(path, cfg, scale: float) -> tuple[trimesh.Trimesh, list[str]]:
  """Reads, repairs and normalises one user mesh; see `repair_mesh` for errors."""
  mesh, notes = repair_mesh(load_mesh_file(path), path, cfg)
  return normalise(mesh, scale, cfg.scale_extent), notes


def iter_sources(src_dir) -> Iterable[tuple[str, pathlib.Path, str]]:
  """(object id, path, category) for every mesh found under `src_dir`."""
  for oid, path in find_meshes(src_dir):
    dex = path.name == "decomposed.obj" and path.parent.name == "coacd"
    yield oid, path, (dexgraspnet_category(oid) if dex else "unknown")


def source_pieces(path, mesh: trimesh.Trimesh) -> list[np.ndarray]:
  """The closed bodies of a file (DexGraspNet's convex pieces) in `mesh`'s frame.

  Args:
    path: the source file.
    mesh: its imported mesh (carries the file -> object transform in metadata).

  Returns:
    One `(Vi, 3)` vertex array per body, object frame; [] if any body is open or
    the transform is unknown.
  """
  tf = mesh.metadata.get("from_file")
  if tf is None:
    return []
  raw = load_mesh_file(path)
  raw.merge_vertices()
  bodies = raw.split(only_watertight=False)
  if not bodies or not all(b.is_watertight and np.all(np.isfinite(b.vertices)) for b in bodies):
    return []
  return [tf["factor"] * (tf["unit"] * np.asarray(b.vertices) - np.asarray(tf["centre"]))
          for b in bodies]
