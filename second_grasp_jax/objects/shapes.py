"""Watertight solid primitives and a labelled boolean union (manifold3d).

Every part of a procedural object is built as a closed, outward-oriented solid
(`manifold3d.Manifold`). `assemble` unions the parts and labels every face of the
result with the part it came from: manifold3d keeps the provenance of each output
triangle (`run_original_id`), so the labels are exact, not guessed from geometry.
Units are metres; z is up.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import manifold3d as mf
import numpy as np
import trimesh

# Resolution defaults: enough for smooth renders, small enough for CoACD / MJX.
REVOLVE_SEGMENTS = 48
TUBE_SIDES = 16
SPHERE_SEGMENTS = 16
MAX_SPECK_FRACTION = 1e-3  # bodies smaller than this share of the solid are dropped


class ShapeError(ValueError):
  """A part solid is empty or not a valid manifold (a generator bug or bad params)."""


def _check(solid: mf.Manifold, what: str) -> mf.Manifold:
  if solid.status() != mf.Error.NoError:
    raise ShapeError(f"{what}: manifold3d status {solid.status()}")
  if solid.is_empty():
    raise ShapeError(f"{what}: empty solid")
  return solid


def from_arrays(vertices: np.ndarray, faces: np.ndarray, what: str = "mesh") -> mf.Manifold:
  """Builds a Manifold from `(N, 3)` vertices and `(F, 3)` faces (closed, oriented)."""
  mesh = mf.Mesh(vert_properties=np.ascontiguousarray(vertices, np.float32),
                 tri_verts=np.ascontiguousarray(faces, np.uint32))
  return _check(mf.Manifold(mesh), what)


def _ccw(points: np.ndarray) -> np.ndarray:
  x, y = points[:, 0], points[:, 1]
  area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
  return points if area > 0 else points[::-1]


def revolve(profile_rz: Sequence[Sequence[float]], segments: int = REVOLVE_SEGMENTS) -> mf.Manifold:
  """Solid of revolution about z of a closed `(K, 2)` profile of (radius, z) points."""
  pts = _ccw(np.asarray(profile_rz, np.float64))
  if np.any(pts[:, 0] < -1e-12):
    raise ShapeError("revolve: profile has negative radii")
  return _check(mf.CrossSection([pts.tolist()]).revolve(segments), "revolve")


def extrude(polygon_xy: Sequence[Sequence[float]], thickness: float,
            axis: str = "z") -> mf.Manifold:
  """Extrudes a closed `(K, 2)` polygon by `thickness`, centred on the plane.

  axis "z": the polygon lies in xy; "x": the polygon's (u, v) map to (y, z) and it
  is extruded along x; "y": (u, v) map to (x, z), extruded along y.
  """
  pts = _ccw(np.asarray(polygon_xy, np.float64))
  solid = mf.CrossSection([pts.tolist()]).extrude(thickness).translate([0, 0, -thickness / 2])
  if axis == "x":  # (u, v, w) -> (w, u, v)
    solid = solid.transform(np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0]], np.float64))
  elif axis == "y":  # (u, v, w) -> (u, w, v); det -1 fixed by negating w
    solid = solid.transform(np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0]], np.float64))
  elif axis != "z":
    raise ShapeError(f"extrude: axis must be x, y or z, got {axis!r}")
  return _check(solid, "extrude")


def box(size: Sequence[float], center: Sequence[float] = (0, 0, 0)) -> mf.Manifold:
  """Axis-aligned box of full `size` (3,) centred at `center` (3,)."""
  return _check(mf.Manifold.cube(list(map(float, size)), True).translate(list(map(float, center))),
                "box")


def cylinder(radius: float, z0: float, z1: float, radius_top: float | None = None,
             segments: int = REVOLVE_SEGMENTS) -> mf.Manifold:
  """Cylinder (or cone frustum) on the z axis from z0 to z1."""
  rt = radius if radius_top is None else radius_top
  return _check(mf.Manifold.cylinder(float(z1 - z0), float(radius), float(rt), segments)
                .translate([0, 0, float(z0)]), "cylinder")


def sphere(radius: float, center: Sequence[float] = (0, 0, 0),
           segments: int = SPHERE_SEGMENTS) -> mf.Manifold:
  return _check(mf.Manifold.sphere(float(radius), segments).translate(list(map(float, center))),
                "sphere")


def hull(solids: Sequence[mf.Manifold]) -> mf.Manifold:
  return _check(mf.Manifold.batch_hull(list(solids)), "hull")


def capsule(p0: Sequence[float], p1: Sequence[float], radius: float) -> mf.Manifold:
  """Convex hull of two spheres: a capsule from p0 to p1."""
  return hull([sphere(radius, p0), sphere(radius, p1)])


def rounded_box(size: Sequence[float], radius: float,
                center: Sequence[float] = (0, 0, 0)) -> mf.Manifold:
  """Box of full `size` with edges rounded by `radius` (hull of 8 corner spheres)."""
  half = np.asarray(size, np.float64) / 2 - radius
  if np.any(half <= 0):
    raise ShapeError(f"rounded_box: radius {radius} too large for size {list(size)}")
  c = np.asarray(center, np.float64)
  corners = [c + half * (2 * np.array(s) - 1) for s in np.ndindex(2, 2, 2)]
  return hull([sphere(radius, p, 12) for p in corners])


def bezier(p0, p1, p2, p3, n: int = 24) -> np.ndarray:
  """`(n, 3)` points of the cubic Bezier curve with control points p0..p3."""
  t = np.linspace(0.0, 1.0, n)[:, None]
  p0, p1, p2, p3 = (np.asarray(p, np.float64) for p in (p0, p1, p2, p3))
  return ((1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t ** 2 * p2
          + t ** 3 * p3)


def tube(path: np.ndarray, radius: float | np.ndarray, sides: int = TUBE_SIDES,
         aspect: float = 1.0) -> mf.Manifold:
  """A closed tube swept along a smooth `(K, 3)` path, capped with flat discs.

  Args:
    path: `(K, 3)` centre-line points; its curvature radius must exceed the tube
      radius (else the sweep self-intersects).
    radius: scalar or `(K,)` radii along the path.
    sides: vertices per ring.
    aspect: cross-section ellipse ratio (binormal / normal semi-axis).
  """
  path = np.asarray(path, np.float64)
  k = len(path)
  radii = np.broadcast_to(np.asarray(radius, np.float64), (k,))
  tangents = np.gradient(path, axis=0)
  tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
  # Parallel-transport frames: no twist along the sweep.
  axis = np.eye(3)[np.argmin(np.abs(tangents[0]))]
  normal = np.cross(tangents[0], axis)
  normal /= np.linalg.norm(normal)
  phi = 2 * np.pi * np.arange(sides) / sides
  rings = []
  for p, t, r in zip(path, tangents, radii):
    normal = normal - normal.dot(t) * t
    normal /= np.linalg.norm(normal)
    binormal = np.cross(t, normal)
    rings.append(p + r * (np.cos(phi)[:, None] * normal
                          + aspect * np.sin(phi)[:, None] * binormal))
  verts = np.concatenate([np.concatenate(rings), path[[0, -1]]])
  faces = []
  for i in range(k - 1):
    a, b = i * sides, (i + 1) * sides
    for j in range(sides):
      jn = (j + 1) % sides
      faces += [[a + j, b + jn, b + j], [a + j, a + jn, b + jn]]
  start, end = k * sides, k * sides + 1
  last = (k - 1) * sides
  for j in range(sides):
    jn = (j + 1) % sides
    faces += [[start, jn, j], [end, last + j, last + jn]]
  faces = np.asarray(faces)
  if trimesh.Trimesh(verts, faces, process=False).volume < 0:
    faces = faces[:, ::-1]
  return from_arrays(verts, faces, "tube")


@dataclasses.dataclass(frozen=True)
class Relabel:
  """Faces of part `src` whose centroid coordinate `axis` lies in [lo, hi] -> `dst`."""
  src: str
  dst: str
  axis: int
  lo: float = -np.inf
  hi: float = np.inf


@dataclasses.dataclass
class LabelledMesh:
  vertices: np.ndarray   # (N, 3) float64
  faces: np.ndarray      # (F, 3) int64
  face_part: np.ndarray  # (F,) int32, index into part_names
  part_names: list[str]

  def to_trimesh(self) -> trimesh.Trimesh:
    return trimesh.Trimesh(self.vertices, self.faces, process=False)


def assemble(parts: Sequence[tuple[str, mf.Manifold]], part_names: Sequence[str],
             relabel: Sequence[Relabel] = ()) -> LabelledMesh:
  """Unions labelled part solids into one watertight mesh with a label per face.

  Args:
    parts: (part name, solid) pairs; several solids may share a name.
    part_names: the object's part names, in label order.
    relabel: geometric re-labelling rules applied after the union (for parts that
      are regions of one solid, such as a mug's base).

  Returns:
    The labelled mesh, centred on its bounding-box centre.

  Raises:
    ShapeError: if the union is not a single closed solid or a part got no faces.
  """
  names = list(part_names)
  originals, id_to_part = [], {}
  for name, solid in parts:
    if name not in names:
      raise ShapeError(f"part {name!r} not in part_names {names}")
    solid = solid.as_original()
    id_to_part[solid.original_id()] = names.index(name)
    originals.append(solid)
  union = _check(mf.Manifold.batch_boolean(originals, mf.OpType.Add), "union")
  bodies = union.decompose()
  if len(bodies) > 1:
    # Float round-off can leave a speck (a few triangles) beside the solid: drop
    # specks, but a real second body means the parts did not touch.
    volumes = np.array([b.volume() for b in bodies])
    main = int(np.argmax(volumes))
    if np.sum(np.delete(volumes, main)) > MAX_SPECK_FRACTION * volumes[main]:
      raise ShapeError(f"union has {len(bodies)} disconnected bodies")
    union = bodies[main]
  mesh = union.to_mesh()
  verts = np.asarray(mesh.vert_properties[:, :3], np.float64)
  faces = np.asarray(mesh.tri_verts, np.int64)
  face_part = np.full(len(faces), -1, np.int32)
  run_index = np.asarray(mesh.run_index) // 3  # offsets into the flat triVerts array
  for run, oid in enumerate(np.asarray(mesh.run_original_id)):
    face_part[run_index[run]:run_index[run + 1]] = id_to_part[int(oid)]
  centroids = verts[faces].mean(axis=1)
  for rule in relabel:
    sel = ((face_part == names.index(rule.src)) & (centroids[:, rule.axis] >= rule.lo)
           & (centroids[:, rule.axis] <= rule.hi))
    face_part[sel] = names.index(rule.dst)
  missing = [n for i, n in enumerate(names) if not np.any(face_part == i)]
  if missing or np.any(face_part < 0):
    raise ShapeError(f"parts without faces: {missing}")
  lo, hi = verts.min(axis=0), verts.max(axis=0)
  verts = verts - (lo + hi) / 2
  return LabelledMesh(verts, faces, face_part, names)
