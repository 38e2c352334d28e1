"""ObjectBank: every per-object array the env needs, stacked over objects.

MJX keeps meshes static, so a world cannot get its own mesh. Instead the object
body carries `P` box geoms (the oriented-box proxies of its convex pieces) whose
sizes and poses, together with the body's mass, COM and inertia, are batchable
model fields. Each bank row is one (object, intent) pair (a row of
contact_maps.npz); `write_object(model, bank, row, index)` writes a row into the
model (traced, so under `vmap` every world holds its own object).

Unused box slots are shrunk to a 0.1 mm cube at the centre of box 0, i.e. inside
the object, so they never touch anything.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any, Mapping, Sequence

from flax import struct
import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from second_grasp_jax.progress import warn

PARKED_HALF = 1e-4  # metres; the half-size of an unused box slot
GEO_PER_BOX = 10    # centre (3), sorted half-sizes (3), long axis (3), valid (1)


@struct.dataclass
class ObjectBank:
  """Per-row object data, leading dimension K (bank rows), all float32.

  Attributes:
    box_center: (K, P, 3) proxy box centres, object frame.
    box_quat: (K, P, 4) proxy box orientations (w, x, y, z), object frame.
    box_half: (K, P, 3) proxy box half-sizes (parked slots: PARKED_HALF).
    box_valid: (K, P) 1 for real boxes, 0 for parked slots.
    mass: (K,) kg.
    com: (K, 3) centre of mass, object frame.
    inertia_diag: (K, 3) principal moments about the COM.
    inertia_quat: (K, 4) principal frame in the object frame.
    invweight: (K, 2) MuJoCo's body_invweight0 for the free object (1/m, rot).
    dof_invweight: (K, 2) MuJoCo's dof_invweight0 of its free joint (trans, rot).
    contact_points: (K, N, 3) refined contact-map points, object frame.
    contact_valid: (K, N) 1 where a point is real.
    region: (K, 9) contact-region summary in the object frame: centroid (3),
      principal axis (3, unit, sign fixed so its largest entry is positive),
      extent (3: standard deviations along the principal axes).
    pseudo_h: (K, nq_hand) pseudo pose h* = (wrist 6, theta), object frame.
    fingertip_targets: (K, F, 3) IK fingertip targets, object frame.
    geo: (K, P * GEO_PER_BOX) the geometry features x_geo (see `geo_features`).
    bottom: (K,) the lowest z of the proxies in the object frame (<= 0).
    top: (K,) the highest z of the proxies in the object frame (>= 0).
    object_index: (K,) int32 row in the objects manifest.
    intent_index: (K,) int32 intent of this row.
  """

  box_center: jax.Array
  box_quat: jax.Array
  box_half: jax.Array
  box_valid: jax.Array
  mass: jax.Array
  com: jax.Array
  inertia_diag: jax.Array
  inertia_quat: jax.Array
  invweight: jax.Array
  dof_invweight: jax.Array
  contact_points: jax.Array
  contact_valid: jax.Array
  region: jax.Array
  pseudo_h: jax.Array
  fingertip_targets: jax.Array
  geo: jax.Array
  bottom: jax.Array
  top: jax.Array
  object_index: jax.Array
  intent_index: jax.Array

  @property
  def size(self) -> int:
    return int(self.mass.shape[0])

  @property
  def max_boxes(self) -> int:
    return int(self.box_half.shape[1])

  def take(self, rows) -> "ObjectBank":
    """Returns the bank restricted to `rows` (an int array)."""
    return jax.tree_util.tree_map(lambda x: x[rows], self)


# ----------------------------------------------------------------------------
# NumPy construction (float64 maths, float32 storage).


def principal_inertia(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Diagonalises a (3, 3) inertia about the COM.

  Returns:
    (diag (3,), quat (4,) w-first) with R(quat) @ diag(diag) @ R.T == inertia.
  """
  inertia = 0.5 * (np.asarray(inertia, np.float64) + np.asarray(inertia).T)
  vals, vecs = np.linalg.eigh(inertia)
  if np.linalg.det(vecs) < 0:
    vecs[:, 0] = -vecs[:, 0]
  xyzw = Rotation.from_matrix(vecs).as_quat()
  return vals, np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])


def box_corners(center: np.ndarray, quat: np.ndarray, half: np.ndarray) -> np.ndarray:
  """(P, 8, 3) corners of boxes given (P, 3) centres, (P, 4) quats, (P, 3) halves."""
  signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                    for sz in (-1, 1)], np.float64)
  rot = Rotation.from_quat(np.asarray(quat)[:, [1, 2, 3, 0]]).as_matrix()
  local = signs[None] * np.asarray(half)[:, None, :]
  return np.einsum("pij,pkj->pki", rot, local) + np.asarray(center)[:, None, :]


def geo_features(center: np.ndarray, quat: np.ndarray, half: np.ndarray,
                 valid: np.ndarray) -> np.ndarray:
  """The fixed-size geometry encoding x_geo of one object.

  Boxes sorted by volume (largest first, parked slots last); per box: centre (3),
  half-sizes sorted descending (3), the direction of the longest side (3, sign
  fixed so its largest-magnitude entry is positive), valid flag (1).

  Args:
    center, quat, half: (P, 3), (P, 4), (P, 3) proxies in the object frame.
    valid: (P,) 1 for real boxes.

  Returns:
    (P * GEO_PER_BOX,) float32.
  """
  vol = np.prod(half, axis=-1) * valid
  order = np.argsort(-vol, kind="stable")
  rot = Rotation.from_quat(np.asarray(quat)[:, [1, 2, 3, 0]]).as_matrix()
  rows = []
  for p in order:
    long_axis = rot[p][:, int(np.argmax(half[p]))]
    long_axis = long_axis * np.sign(long_axis[np.argmax(np.abs(long_axis))])
    feat = np.concatenate([center[p], np.sort(half[p])[::-1], long_axis,
                           [valid[p]]])
    rows.append(feat * valid[p])
  return np.concatenate(rows).astype(np.float32)


def region_summary(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
  """(9,) centroid, principal axis and extent (PCA std devs) of contact points."""
  pts = np.asarray(points, np.float64)[np.asarray(valid, bool)]
  if len(pts) == 0:
    return np.zeros(9, np.float32)
  c = pts.mean(0)
  if len(pts) < 2:
    return np.concatenate([c, [1.0, 0.0, 0.0], np.zeros(3)]).astype(np.float32)
  cov = np.cov((pts - c).T) + 1e-12 * np.eye(3)
  vals, vecs = np.linalg.eigh(cov)
  axis = vecs[:, -1]
  axis = axis * np.sign(axis[np.argmax(np.abs(axis))])
  extent = np.sqrt(np.maximum(vals[::-1], 0.0))
  return np.concatenate([c, axis, extent]).astype(np.float32)


def subsample_points(points: np.ndarray, valid: np.ndarray,
                     max_points: int) -> tuple[np.ndarray, np.ndarray]:
  """(max_points, 3) points and (max_points,) valid: farthest-point sampling of
  the valid points (deterministic: starts at the first valid point)."""
  pts = np.asarray(points, np.float64)[np.asarray(valid, bool)]
  out = np.zeros((max_points, 3))
  out_valid = np.zeros(max_points)
  if len(pts) <= max_points:
    out[:len(pts)], out_valid[:len(pts)] = pts, 1.0
    return out, out_valid
  chosen = [0]
  dist = np.linalg.norm(pts - pts[0], axis=1)
  for _ in range(max_points - 1):
    i = int(np.argmax(dist))
    chosen.append(i)
    dist = np.minimum(dist, np.linalg.norm(pts - pts[i], axis=1))
  return pts[chosen], np.ones(max_points)


def free_body_invweight(mass: float, inertia_diag: np.ndarray) -> np.ndarray:
  """MuJoCo's body_invweight0 of a lone free body: (1/m, mean(1/I))."""
  return np.array([1.0 / mass, np.mean(1.0 / np.asarray(inertia_diag))])


def free_joint_dof_invweight(mass: float, com: np.ndarray,
                             inertia: np.ndarray) -> np.ndarray:
  """MuJoCo's dof_invweight0 of a free joint at the body origin (2,): the mean
  diagonal of the translational and of the rotational block of M^-1, where the
  COM sits at `com` and `inertia` (3, 3) is about the COM (body frame)."""
  c = np.asarray(com, np.float64)
  cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
  m6 = np.zeros((6, 6))
  m6[:3, :3] = mass * np.eye(3)
  m6[:3, 3:] = -mass * cx
  m6[3:, :3] = mass * cx
  m6[3:, 3:] = np.asarray(inertia, np.float64) - mass * cx @ cx
  inv = np.diag(np.linalg.inv(m6))
  return np.array([inv[:3].mean(), inv[3:].mean()])


def _pad_boxes(center, quat, half, max_boxes: int, name: str):
  """Keeps the `max_boxes` largest boxes and parks the rest inside box 0."""
  center = np.asarray(center, np.float64).reshape(-1, 3)
  quat = np.asarray(quat, np.float64).reshape(-1, 4)
  half = np.asarray(half, np.float64).reshape(-1, 3)
  keep = half.min(axis=1) > 0
  center, quat, half = center[keep], quat[keep], half[keep]
  if len(half) == 0:
    raise ValueError(f"object {name!r}: collision.npz has no box with positive size")
  if len(half) > max_boxes:
    warn(f"object {name!r}: {len(half)} convex pieces, keeping the {max_boxes} "
         "largest boxes (raise env.max_boxes to keep more)")
    order = np.argsort(-np.prod(half, axis=1), kind="stable")[:max_boxes]
    center, quat, half = center[order], quat[order], half[order]
  n = len(half)
  out_c = np.repeat(center[:1], max_boxes, 0)
  out_q = np.repeat(quat[:1], max_boxes, 0)
  out_h = np.full((max_boxes, 3), PARKED_HALF)
  out_c[:n], out_q[:n], out_h[:n] = center, quat, half
  out_q /= np.linalg.norm(out_q, axis=1, keepdims=True)
  valid = np.zeros(max_boxes)
  valid[:n] = 1.0
  return out_c, out_q, out_h, valid


def _box_inertia(center, quat, half, valid, density: float):
  """Mass, COM and inertia (3, 3) about the COM of a union of boxes (overlaps
  counted twice; only used when collision.npz lacks mass properties)."""
  rot = Rotation.from_quat(np.asarray(quat)[:, [1, 2, 3, 0]]).as_matrix()
  m = density * 8.0 * np.prod(half, axis=1) * valid
  mass = m.sum()
  com = (m[:, None] * center).sum(0) / mass
  inertia = np.zeros((3, 3))
  for p in range(len(m)):
    a, b, c = 2 * half[p]
    local = m[p] / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    r = center[p] - com
    inertia += rot[p] @ local @ rot[p].T + m[p] * (r @ r * np.eye(3) - np.outer(r, r))
  return mass, com, inertia


def _stack(rows: Sequence[Mapping[str, np.ndarray]]) -> ObjectBank:
  def col(key, dtype=np.float32):
    return jnp.asarray(np.stack([r[key] for r in rows]).astype(dtype))
  return ObjectBank(
      box_center=col("box_center"), box_quat=col("box_quat"),
      box_half=col("box_half"), box_valid=col("box_valid"), mass=col("mass"),
      com=col("com"), inertia_diag=col("inertia_diag"),
      inertia_quat=col("inertia_quat"), invweight=col("invweight"),
      dof_invweight=col("dof_invweight"),
      contact_points=col("contact_points"), contact_valid=col("contact_valid"),
      region=col("region"), pseudo_h=col("pseudo_h"),
      fingertip_targets=col("fingertip_targets"), geo=col("geo"),
      bottom=col("bottom"), top=col("top"),
      object_index=col("object_index", np.int32),
      intent_index=col("intent_index", np.int32))


def make_row(name: str, collision: Mapping[str, Any], points: np.ndarray,
             valid: np.ndarray, pseudo_h: np.ndarray,
             fingertip_targets: np.ndarray, max_boxes: int,
             object_index: int = 0, intent_index: int = 0,
             density: float = 500.0,
             max_points: int | None = None) -> dict[str, np.ndarray]:
  """Builds one bank row (NumPy) from the stage files' arrays.

  Args:
    name: the object id (for messages).
    collision: the collision.npz arrays (box_center (P, 3), box_quat (P, 4),
      box_half (P, 3); mass (), com (3,), inertia (3, 3) optional).
    points: (N, 3) contact-map points, object frame; valid: (N,).
    pseudo_h: (nq_hand,) pseudo pose; fingertip_targets: (F, 3).
    max_boxes: P_max, the number of box slots of the env's object body.
    max_points: keep at most this many contact points (farthest-point sampling
      of the valid ones); None keeps all.

  Raises:
    ValueError: naming the object when its arrays are unusable.
  """
  c, q, h, v = _pad_boxes(collision["box_center"], collision["box_quat"],
                          collision["box_half"], max_boxes, name)
  if "mass" in collision and float(np.asarray(collision["mass"])) > 0:
    mass = float(np.asarray(collision["mass"]))
    com = np.asarray(collision["com"], np.float64).reshape(3)
    inertia = np.asarray(collision["inertia"], np.float64).reshape(3, 3)
  else:
    mass, com, inertia = _box_inertia(c, q, h, v, density)
  diag, iquat = principal_inertia(inertia)
  diag = np.maximum(diag, 1e-9)
  arrays = dict(points=points, pseudo_h=pseudo_h,
                fingertip_targets=fingertip_targets, mass=mass, com=com,
                inertia=diag)
  for key, arr in arrays.items():
    if not np.all(np.isfinite(np.asarray(arr, np.float64))):
      raise ValueError(f"object {name!r}: non-finite values in {key}")
  if not np.asarray(valid, bool).any():
    raise ValueError(f"object {name!r}: its contact map has no valid point")
  if max_points is not None:
    points, valid = subsample_points(points, valid, max_points)
  corners_z = box_corners(c, q, h)[v > 0][..., 2]
  bottom, top = corners_z.min(), corners_z.max()
  return dict(
      box_center=c, box_quat=q, box_half=h, box_valid=v, mass=np.float64(mass),
      com=com, inertia_diag=diag, inertia_quat=iquat,
      invweight=free_body_invweight(mass, diag),
      dof_invweight=free_joint_dof_invweight(mass, com, inertia),
      contact_points=np.asarray(points, np.float64),
      contact_valid=np.asarray(valid, np.float64),
      region=region_summary(points, valid),
      pseudo_h=np.asarray(pseudo_h, np.float64),
      fingertip_targets=np.asarray(fingertip_targets, np.float64),
      geo=geo_features(c, q, h, v), bottom=np.float64(min(bottom, 0.0)),
      top=np.float64(max(top, 0.0)),
      object_index=np.int64(object_index), intent_index=np.int64(intent_index))


def scaled_inputs(collision: Mapping[str, Any], points: np.ndarray,
                  valid: np.ndarray, pseudo_h: np.ndarray,
                  fingertip_targets: np.ndarray, scale: float):
  """`make_row`'s inputs for the object scaled uniformly by `scale` about its origin.

  Geometry, contact points and fingertip targets scale by s; a given mass by
  s^3, its COM by s and inertia by s^5 (constant density). The hand does not
  scale, so the pseudo pose is translated, not scaled: its wrist slides
  (`pseudo_h[:3]`, world-aligned translations at the root of the hand chain)
  move by (s - 1) x the valid contact points' centroid, which keeps the hand on
  the grasped region (a fingertip is then off its scaled target by (s - 1) x its
  offset from that centroid).

  Returns:
    (collision, points, pseudo_h, fingertip_targets), new arrays.
  """
  s = float(scale)
  col = {k: np.asarray(v) for k, v in collision.items()}
  col["box_center"] = col["box_center"] * s
  col["box_half"] = col["box_half"] * s
  if "piece_verts" in col:
    col["piece_verts"] = col["piece_verts"] * s
  if "mass" in col:
    col["mass"] = col["mass"] * s ** 3
  for key, power in (("com", 1), ("inertia", 5)):
    if key in col:
      col[key] = col[key] * s ** power
  good = np.asarray(valid, bool)
  centroid = (np.asarray(points)[good].mean(0) if good.any()
              else np.zeros(3))
  h = np.array(pseudo_h, np.float64)
  h[:3] += (s - 1.0) * centroid
  return col, np.asarray(points) * s, h, np.asarray(fingertip_targets) * s


def from_rows(rows: Sequence[Mapping[str, np.ndarray]]) -> ObjectBank:
  if not rows:
    raise ValueError("no usable object: the bank would be empty")
  return _stack(rows)


def synthetic(num_objects: int, max_boxes: int, nq_hand: int, num_fingers: int,
              num_points: int = 32, seed: int = 0) -> ObjectBank:
  """A bank of random box/capsule-like objects (tests and benchmarks).

  Even rows are stacks of 1..P boxes, odd rows "capsules" (bars of 1..P boxes
  along x). Box half-sizes 1.5-4 cm, objects at most 16 cm long; contact points on the top of box 0; the
  pseudo pose is the open hand palm-down (rx = pi) 10 cm above the object.
  """
  rng = np.random.default_rng(seed)
  rows = []
  for k in range(num_objects):
    n = int(rng.integers(1, max_boxes + 1))
    half = rng.uniform(0.015, 0.04, size=(n, 3))
    center = np.zeros((n, 3))
    if k % 2:  # capsule-like: a bar along x with caps, at most 16 cm long
      half[:, 1:] = half[:1, 1:]
      half[:, 0] = np.minimum(half[:, 0], 0.08 / n + 0.01)
      center[:, 0] = np.linspace(-1, 1, n) * (0.08 - half[0, 0]) if n > 1 else 0.0
    else:      # a stack along z, at most 16 cm tall
      half[:, 2] = np.minimum(half[:, 2], 0.08 / n)
      center[:, 2] = np.cumsum(np.concatenate([[0], half[:-1, 2] + half[1:, 2]]))
      center[:, 2] -= center[:, 2].mean()
    yaw = rng.uniform(-np.pi, np.pi, size=n) * (k % 3 == 0)
    quat = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
    top = center[0] + np.array([0, 0, half[0, 2]])
    pts = top + rng.uniform(-1, 1, size=(num_points, 3)) * np.r_[half[0, :2], 0]
    valid = np.ones(num_points)
    valid[num_points // 2 + int(rng.integers(0, num_points // 2)):] = 0
    h = np.zeros(nq_hand)
    h[2], h[3] = 0.1, np.pi  # palm down, 10 cm above the object origin
    targets = np.repeat(top[None], num_fingers, 0)
    rows.append(make_row(f"synthetic_{k}", dict(box_center=center, box_quat=quat,
                                               box_half=half), pts, valid, h,
                         targets, max_boxes, object_index=k))
  return _stack(rows)


# ----------------------------------------------------------------------------
# Loading from the pipeline's files.


def _manifest_objects(objects_dir: pathlib.Path) -> list[tuple[str, pathlib.Path]]:
  """(object id, collision.npz path) per manifest row, in manifest order."""
  try:  # the objects stage's loader, when present
    from second_grasp_jax import objects as objects_stage  # pylint: disable=g-import-not-at-top
  except ImportError:
    objects_stage = None
  if objects_stage is not None and hasattr(objects_stage, "load_manifest"):
    records = objects_stage.load_manifest(objects_dir).objects
    return [(r.id, r.path("collision")) for r in records]
  manifest = json.loads((objects_dir / "manifest.json").read_text())
  return [(o["id"], objects_dir / o.get("collision_path",
                                        f"{o['id']}/collision.npz"))
          for o in manifest["objects"]]


def row_parts(contact_dir, object_index: np.ndarray,
              intent_index: np.ndarray) -> list[str]:
  """The requested part's name ("" when unknown) of each bank row.

  Args:
    contact_dir: the contact stage's folder (contact_maps.npz and the
      manifest.json whose `rows` are aligned with the maps' rows).
    object_index, intent_index: (K,) the bank's `object_index`, `intent_index`.
  """
  contact_dir = pathlib.Path(contact_dir)
  manifest = contact_dir / "manifest.json"
  if not manifest.exists():
    return [""] * len(object_index)
  rows = json.loads(manifest.read_text()).get("rows", [])
  with np.load(contact_dir / "contact_maps.npz") as maps:
    keys = zip(maps["object_index"].tolist(), maps["intent_index"].tolist())
    part = {key: str(row.get("part", "")) for key, row in zip(keys, rows)}
  return [part.get((int(o), int(k)), "")
          for o, k in zip(np.asarray(object_index), np.asarray(intent_index))]


def part_row_weights(parts: Sequence[str],
                     part_weights: Sequence[tuple[str, float]]) -> np.ndarray:
  """(K,) float64 sampling weight of each row: its part's weight, else 1.

  Args:
    parts: (K,) each row's requested part (`row_parts`).
    part_weights: (part, weight > 0) pairs, e.g. (("handle", 3.0),).

  Raises:
    ValueError: naming a part that no row requests (a typo would otherwise
      silently weigh nothing).
  """
  lookup = {str(p): float(w) for p, w in part_weights}
  missing = sorted(set(lookup) - set(parts))
  if missing:
    known = sorted(set(parts) - {""})
    raise ValueError(f"randomize.part_weights: no row requests {missing}; "
                     f"the rows' parts are {known}")
  return np.array([lookup.get(p, 1.0) for p in parts], np.float64)


def half_diagonal(collision: Mapping[str, Any]) -> float:
  """Half the diagonal (m) of an object's axis-aligned bounding box.

  Measured over its convex pieces' vertices (`piece_verts`, `piece_nverts`),
  which span the mesh; without them over the boxes' corners, which overshoot
  a round body (the unseen kettles' boxes by 0.6-2.5 cm).
  """
  if "piece_verts" in collision and "piece_nverts" in collision:
    verts = np.asarray(collision["piece_verts"], np.float64)  # (P, V, 3)
    used = np.arange(verts.shape[1]) < np.asarray(collision["piece_nverts"])[:, None]
    pts = verts[used] if used.any() else np.zeros((1, 3))
  else:
    pts = box_corners(*(np.asarray(collision[k], np.float64)
                        for k in ("box_center", "box_quat", "box_half"))).reshape(-1, 3)
  return 0.5 * float(np.linalg.norm(pts.max(0) - pts.min(0)))


def _load_scales(collision: Mapping[str, Any], scales: Sequence[float],
                 max_extent: float, max_scaled_extent: float,
                 fit_extent: float = 0.0) -> list[float]:
  """The uniform scales one object's rows are loaded at (`load`'s rules)."""
  if max_extent <= 0 and max_scaled_extent <= 0 and fit_extent <= 0:
    return list(scales)
  extent = half_diagonal(collision)
  if fit_extent > 0 and extent > 0:
    fit = fit_extent / extent
  elif max_extent > 0 and extent > 0:
    fit = min(1.0, max_extent / extent)
  else:
    fit = 1.0
  return [copy * fit for copy in scales
          if copy == 1.0 or max_scaled_extent <= 0
          or copy * fit * extent <= max_scaled_extent]


def load(objects_dir, contact_dir, ik_dir, max_boxes: int, nq_hand: int,
         num_fingers: int, max_points: int = 64, scales: Sequence[float] = (1.0,),
         max_scaled_extent: float = 0.0, max_extent: float = 0.0,
         fit_extent: float = 0.0
         ) -> tuple[ObjectBank, list[str], list[str]]:
  """Builds the bank from a run's objects/, contact/ and ik/<hand>/ folders.

  Rows follow contact_maps.npz (one per (object, intent)); pseudo_poses.npz rows
  are aligned with it. A row whose files are missing or unusable is skipped with
  a warning naming it. With several `scales`, each row is repeated once per
  scale (`scaled_inputs`), scale-major within the row: K = M x len(scales).
  `max_scaled_extent` > 0 (m) leaves out the copies (scale != 1) whose
  `half_diagonal` would exceed it: x2 of a jar is a kettle-sized training
  object, x2 of a 30 cm hammer is no household object.
  `max_extent` > 0 (m) first scales each object whose half diagonal exceeds it
  down to it, as the paper's protocol rescales objects to 6-15 cm (0.15).
  `fit_extent` > 0 (m) instead scales every object, up or down, to exactly
  that half diagonal (one of the paper's scale factors 0.06-0.15).

  Returns:
    (bank, row_names "<object_id>#<intent>" ("...@x<s>" for s != 1), skipped
    names with reasons).
  """
  objects_dir, contact_dir, ik_dir = map(pathlib.Path, (objects_dir, contact_dir,
                                                        ik_dir))
  for key, p in (("env.objects_dir", objects_dir / "manifest.json"),
                 ("env.contact_dir", contact_dir / "contact_maps.npz"),
                 ("env.pseudo_pose_dir", ik_dir / "pseudo_poses.npz")):
    if not p.exists():
      raise ValueError(f"{key}: {p} does not exist")
  records = _manifest_objects(objects_dir)
  ids = [r[0] for r in records]
  maps = dict(np.load(contact_dir / "contact_maps.npz"))
  poses = dict(np.load(ik_dir / "pseudo_poses.npz"))
  m = len(maps["object_index"])
  if len(poses["h"]) != m:
    raise ValueError(f"env.pseudo_pose_dir: pseudo_poses.npz has {len(poses['h'])} "
                     f"rows but contact_maps.npz has {m}")
  if poses["h"].shape[1] != nq_hand:
    raise ValueError(f"env.pseudo_pose_dir: h has {poses['h'].shape[1]} columns, "
                     f"the hand has {nq_hand} (wrong hand?)")
  rows, names, skipped = [], [], []
  cache: dict[int, dict] = {}
  sizes: dict[int, list[float]] = {}  # per object: the scales its rows load at
  for r in range(m):
    oi, ki = int(maps["object_index"][r]), int(maps["intent_index"][r])
    name = f"{ids[oi] if 0 <= oi < len(ids) else oi}#{ki}"
    try:
      if oi not in cache:
        collision = dict(np.load(records[oi][1]))
        sizes[oi] = _load_scales(collision, scales, max_extent, max_scaled_extent,
                                 fit_extent)
        cache[oi] = collision
      targets = poses.get("fingertip_targets")
      targets = (np.zeros((num_fingers, 3)) if targets is None
                 else targets[r][:num_fingers])
      for scale in sizes[oi]:
        col, pts, h, tgt = scaled_inputs(cache[oi], maps["points"][r],
                                         maps["valid"][r], poses["h"][r], targets,
                                         scale)
        rows.append(make_row(name, col, pts, maps["valid"][r], h, tgt, max_boxes,
                             oi, ki, max_points=max_points))
        names.append(name if scale == 1.0 else f"{name}@x{scale:g}")
    except (OSError, KeyError, ValueError, IndexError) as e:
      warn(f"skipping {name}: {e}")
      skipped.append(f"{name}: {e}")
  return from_rows(rows), names, skipped


# ----------------------------------------------------------------------------
# Writing a row into the MJX model (traced).


def write_object(model, bank: ObjectBank, row: jax.Array, geom_ids: np.ndarray,
                 body_id: int, dof_adr: int, mass_scale: jax.Array | float = 1.0):
  """Returns `model` with bank row `row` as its object.

  Args:
    model: an mjx.Model (unbatched inside vmap).
    bank: the ObjectBank.
    row: () int32 bank row.
    geom_ids: (P,) the object's box geom ids (static numpy).
    body_id: the object's body id; dof_adr: its first dof.
    mass_scale: () factor on the row's mass and inertia (same shape, another
      density: the inertia scales with the mass, the inverse weights with 1/s).
  """
  half = bank.box_half[row]
  rbound = jnp.linalg.norm(half, axis=-1)
  mass = bank.mass[row] * mass_scale
  inv = bank.invweight[row] / mass_scale
  fields = {
      "geom_size": model.geom_size.at[geom_ids].set(half),
      "geom_pos": model.geom_pos.at[geom_ids].set(bank.box_center[row]),
      "geom_quat": model.geom_quat.at[geom_ids].set(bank.box_quat[row]),
      "geom_rbound": model.geom_rbound.at[geom_ids].set(rbound),
      "body_mass": model.body_mass.at[body_id].set(mass),
      "body_subtreemass": model.body_subtreemass.at[body_id].set(mass),
      "body_inertia": model.body_inertia.at[body_id].set(
          bank.inertia_diag[row] * mass_scale),
      "body_ipos": model.body_ipos.at[body_id].set(bank.com[row]),
      "body_iquat": model.body_iquat.at[body_id].set(bank.inertia_quat[row]),
      "body_invweight0": model.body_invweight0.at[body_id].set(inv),
      "dof_invweight0": model.dof_invweight0.at[dof_adr:dof_adr + 6].set(
          jnp.repeat(bank.dof_invweight[row] / mass_scale, 3)),
  }
  fields.update(_aabb_field(model, geom_ids, half))
  return model.tree_replace(fields)


def _aabb_field(model, geom_ids: np.ndarray, half: jax.Array) -> dict[str, jax.Array]:
  """`geom_aabb` with the object's boxes written: centred on the geom frame,
  `half` (P, 3) wide.

  MJX's jax impl stores it as (ngeom, 6) (centre, half size) and MuJoCo Warp as
  (ngeom, 2, 3). Warp's broadphase culls pairs by it, so a stale entry (the
  template's 2 cm boxes) made the hand pass through every larger object there.
  """
  aabb = getattr(model, "geom_aabb", None)
  if aabb is None:
    return {}
  box = jnp.stack([jnp.zeros_like(half), half], -2)  # (P, 2, 3)
  if aabb.shape[1:] == (2, 3):
    return {"geom_aabb": aabb.at[geom_ids].set(box)}
  if aabb.shape[1:] == (6,):
    return {"geom_aabb": aabb.at[geom_ids].set(box.reshape(-1, 6))}
  raise ValueError(f"geom_aabb of shape {aabb.shape}: expected (ngeom, 6) or "
                   "(ngeom, 2, 3); this MJX version lays it out otherwise")
