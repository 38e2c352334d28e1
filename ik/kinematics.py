"""Hand forward kinematics and point Jacobians on MJX (impl="jax").

A `HandKinematics` holds an MJX model of one hand (from `second_grasp_jax.hands`)
and a static table of points rigidly attached to bodies: the fingertip pad sites,
the palm site, optionally surface samples of the collision geoms (for the
coverage metric and the keep-out term), and one "core" point per fingertip
(`fingertip_cores`, for the IK's pad-facing rows). Traced code only indexes
these arrays.

Positions come from `mjx.kinematics`; the Jacobian of a point p on body b is the
MJX/MuJoCo one (`mj_jac`): column j is `xaxis_j x (p - xanchor_j)` for a hinge and
`xaxis_j` for a slide, for every joint j on b's kinematic chain, else 0.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from second_grasp_jax.hands import HandSpec


@dataclasses.dataclass(frozen=True, eq=False)
class HandKinematics:
  """Static description of a hand for IK (build with `make_kinematics`).

  Attributes:
    spec: the HandSpec.
    model: the compiled mujoco.MjModel of the hand alone.
    mx: its MJX model (impl="jax").
    point_body: (P,) int32 body of each tracked point.
    point_local: (P, 3) float32 position of each point in its body frame.
    chain: (P, nq) float32, 1 where joint j moves point p.
    is_hinge: (nq,) bool.
    tip_slice, palm_index: rows of fingertips (F) and of the palm site in the
      point table; inner-surface samples (`contact_slice`), surface samples
      (`surface_slice`) and the fingertip cores (`core_slice`, F) follow.
    tip_depth: (F,) float32 distance from each pad site to its core point.
    lower, upper: (nq,) joint limits.
    clearance_slice: rows of the collision-geom cores (`geom_cores`), last in
      the table; empty unless built with `clearance=True`.
    clearance_radius: (K,) float32 radius of each of those cores.
  """
  spec: HandSpec
  model: mujoco.MjModel
  mx: mjx.Model
  point_body: np.ndarray
  point_local: np.ndarray
  chain: np.ndarray
  is_hinge: np.ndarray
  tip_slice: slice
  palm_index: int
  contact_slice: slice
  surface_slice: slice
  core_slice: slice
  tip_depth: np.ndarray
  lower: np.ndarray
  upper: np.ndarray
  clearance_slice: slice = dataclasses.field(default_factory=lambda: slice(0, 0))
  clearance_radius: np.ndarray = dataclasses.field(
      default_factory=lambda: np.zeros(0, np.float32))

  @property
  def nq(self) -> int:
    return self.model.nq

  @property
  def n_fingers(self) -> int:
    return self.spec.n_fingers


def _chain_mask(m: mujoco.MjModel, bodies: np.ndarray) -> np.ndarray:
  """(P, njnt) 1 where joint j is on the path from the world to body b."""
  mask = np.zeros((len(bodies), m.njnt), np.float32)
  for p, b in enumerate(bodies):
    while b > 0:
      for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
        mask[p, j] = 1.0
      b = m.body_parentid[b]
  return mask


def sample_geom_surface(m: mujoco.MjModel, n_points: int, seed: int = 0
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """Area-uniform samples on the hand's collision primitives, in body frames.

  Supports spheres, capsules and boxes (the only hand geom types).

  Returns:
    body: (n_points,) int32 body ids; local: (n_points, 3) float32 positions;
    normal: (n_points, 3) float32 outward surface normals (body frame).
  """
  rng = np.random.default_rng(seed)
  areas, geoms = [], []
  for g in range(m.ngeom):
    t, s = m.geom_type[g], m.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
      a = 4 * np.pi * s[0] ** 2
    elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
      a = 4 * np.pi * s[0] ** 2 + 2 * np.pi * s[0] * 2 * s[1]
    elif t == mujoco.mjtGeom.mjGEOM_BOX:
      a = 8 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2])
    else:
      raise ValueError(f"hand geom {g} has unsupported type {t} for sampling")
    areas.append(a)
    geoms.append(g)
  areas = np.asarray(areas)
  pick = rng.choice(len(geoms), size=n_points, p=areas / areas.sum())
  body = np.zeros(n_points, np.int32)
  local = np.zeros((n_points, 3))
  normal = np.zeros((n_points, 3))
  for i, k in enumerate(pick):
    g = geoms[k]
    t, s = m.geom_type[g], m.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
      v = rng.normal(size=3)
      nv = v / np.linalg.norm(v)
      p = s[0] * nv
    elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
      r, h = s[0], s[1]
      if rng.uniform() < (4 * np.pi * r * r) / (4 * np.pi * r * r + 4 * np.pi * r * h):
        v = rng.normal(size=3)
        nv = v / np.linalg.norm(v)
        p = r * nv + np.array([0, 0, h * np.sign(nv[2])])
      else:
        phi = rng.uniform(0, 2 * np.pi)
        nv = np.array([np.cos(phi), np.sin(phi), 0.0])
        p = np.array([r * np.cos(phi), r * np.sin(phi), rng.uniform(-h, h)])
    else:  # box: pick a face by area
      face_area = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]])
      axis = rng.choice(3, p=face_area / face_area.sum())
      p = rng.uniform(-s[:3], s[:3])
      side = rng.choice([-1.0, 1.0])
      p[axis] = s[axis] * side
      nv = np.zeros(3)
      nv[axis] = side
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    local[i] = m.geom_pos[g] + rot.reshape(3, 3) @ p
    normal[i] = rot.reshape(3, 3) @ nv
    body[i] = m.geom_bodyid[g]
  return body, local.astype(np.float32), normal.astype(np.float32)


def _surface_normal_and_depth(m: mujoco.MjModel, g: int, p: np.ndarray
                              ) -> tuple[float, np.ndarray, float]:
  """Signed distance of body-frame point p to geom g, its outward normal there
  (body frame), and the geom's depth below its surface along that normal
  (sphere / capsule: the radius; box: the half-size across the face)."""
  rot = np.zeros(9)
  mujoco.mju_quat2Mat(rot, m.geom_quat[g])
  rot = rot.reshape(3, 3)
  q = rot.T @ (p - m.geom_pos[g])                 # geom frame
  t, s = int(m.geom_type[g]), m.geom_size[g]
  sphere, capsule = int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)
  if t in (sphere, capsule):
    half = s[1] if t == capsule else 0.0
    axis_point = np.array([0.0, 0.0, np.clip(q[2], -half, half)])
    v = q - axis_point
    n = v / max(np.linalg.norm(v), 1e-9)
    return float(np.linalg.norm(v) - s[0]), rot @ n, float(s[0])
  if t == int(mujoco.mjtGeom.mjGEOM_BOX):
    k = int(np.argmax(np.abs(q) / s[:3]))         # the face the point is on
    n = np.zeros(3)
    n[k] = np.sign(q[k]) or 1.0
    return float(abs(q[k]) - s[k]), rot @ n, float(s[k])
  raise ValueError(f"fingertip geom {g} has unsupported type {t}")


def fingertip_cores(m: mujoco.MjModel, site_ids: list[int]
                    ) -> tuple[np.ndarray, np.ndarray]:
  """A point inside each fingertip, straight below its pad site.

  For the collision geom of the site's body whose surface is nearest the site,
  core = site - depth * n, n the geom's outward normal at the site and depth
  its radius (sphere, capsule) or half-thickness across the face (box). The
  pad faces a surface point y with normal n_y when the site is on y and the
  core on y + depth * n_y: then that geom touches the surface there instead of
  lying behind it.

  Returns:
    local: (F, 3) float32 core positions in the site bodies' frames;
    depth: (F,) float32.
  """
  local, depth = [], []
  for sid in site_ids:
    b = int(m.site_bodyid[sid])
    p = np.asarray(m.site_pos[sid], np.float64)
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b
             and (m.geom_contype[g] or m.geom_conaffinity[g])]
    if not geoms:
      raise ValueError(f"fingertip site {m.site(sid).name!r} has no collision "
                       "geom on its body")
    fits = [_surface_normal_and_depth(m, g, p) for g in geoms]
    dist, n, d = min(fits, key=lambda f: abs(f[0]))
    local.append(p - d * n)
    depth.append(d)
  return np.asarray(local, np.float32), np.asarray(depth, np.float32)


def _grid(half: float, spacing: float) -> np.ndarray:
  """Evenly spaced points over [-half, half], no further apart than `spacing`."""
  if half <= 0:
    return np.zeros(1)
  return np.linspace(-half, half, int(np.ceil(2 * half / spacing - 1e-9)) + 1)


def geom_cores(m: mujoco.MjModel, max_spacing: float = 0.01, hand: str = ""
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
  """Spheres that fill each collision geom of the hand, for clearance rows.

  A geom is stood in for by spheres on its medial set: a sphere by itself; a
  capsule (radius r, half-length h) by spheres of radius r on its axis, no
  further apart than r; a box by spheres of radius s_min (its least half-size)
  on its mid-plane across that axis, inset s_min from the box's sides (so
  every sphere lies inside the box and the box is read with rounded edges),
  no further apart than max(s_min, `max_spacing`). A geom is then clear of an
  object when every sphere centre is at least its radius from it (exact for
  spheres and capsules up to the spacing; between a thin box's spheres a
  sharp object corner can pass through).

  Returns:
    body: (K,) int32 body ids; local: (K, 3) float32 centres in body frames;
    radius: (K,) float32; geom: (K,) int32 the geom each sphere stands in for.
  """
  body, local, radius, geom = [], [], [], []
  for g in range(m.ngeom):
    if not (m.geom_contype[g] or m.geom_conaffinity[g]):
      continue
    t, s = int(m.geom_type[g]), np.asarray(m.geom_size[g], np.float64)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
      pts, r = np.zeros((1, 3)), s[0]
    elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
      z = _grid(s[1], s[0])
      pts, r = np.stack([np.zeros_like(z), np.zeros_like(z), z], 1), s[0]
    elif t == mujoco.mjtGeom.mjGEOM_BOX:
      k = int(np.argmin(s[:3]))
      r = s[k]
      a, b = [i for i in range(3) if i != k]
      spacing = max(r, max_spacing)
      ua, ub = np.meshgrid(_grid(max(s[a] - r, 0.0), spacing),
                           _grid(max(s[b] - r, 0.0), spacing), indexing="ij")
      pts = np.zeros((ua.size, 3))
      pts[:, a], pts[:, b] = ua.ravel(), ub.ravel()
    else:
      raise ValueError(f"hand {hand or '?'}: collision geom {m.geom(g).name or g!r} "
                       f"has type {t}; clearance supports spheres, capsules and boxes")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    local.append(m.geom_pos[g] + pts @ rot.reshape(3, 3).T)
    body.append(np.full(len(pts), m.geom_bodyid[g], np.int32))
    radius.append(np.full(len(pts), r))
    geom.append(np.full(len(pts), g, np.int32))
  return (np.concatenate(body).astype(np.int32),
          np.concatenate(local).astype(np.float32),
          np.concatenate(radius).astype(np.float32),
          np.concatenate(geom).astype(np.int32))


def inner_surface_samples(spec: HandSpec, m: mujoco.MjModel, n_points: int,
                          seed: int = 0, min_cos: float = 0.3
                          ) -> tuple[np.ndarray, np.ndarray]:
  """Samples on the grasping side of the hand: palm front and finger pads.

  A surface sample is "inner" when, at the open pose, its outward normal has a
  component > min_cos along the palm normal (the palm frame's +z), or (thumb) points
  towards the palm's centre line. Returns (body (K,), local (K, 3)) spread by
  farthest-point sampling.
  """
  body, local, normal = sample_geom_surface(m, 40 * n_points, seed + 1)
  d = mujoco.MjData(m)
  d.qpos[:] = spec.default_qpos
  mujoco.mj_kinematics(m, d)
  xmat = d.xmat.reshape(-1, 3, 3)[body]
  world_p = d.xpos[body] + np.einsum("pij,pj->pi", xmat, local)
  world_n = np.einsum("pij,pj->pi", xmat, normal)
  to_axis = -world_p * np.array([0.0, 1.0, 1.0])   # towards the palm's x axis
  to_axis /= np.linalg.norm(to_axis, axis=1, keepdims=True) + 1e-9
  inner = (world_n[:, 2] > min_cos) | (np.sum(world_n * to_axis, 1) > 0.7)
  idx = np.flatnonzero(inner)
  # Farthest-point sampling for an even spread.
  chosen = [idx[0]]
  dmin = np.linalg.norm(world_p[idx] - world_p[idx[0]], axis=1)
  for _ in range(min(n_points, len(idx)) - 1):
    k = int(np.argmax(dmin))
    chosen.append(idx[k])
    dmin = np.minimum(dmin, np.linalg.norm(world_p[idx] - world_p[idx[k]], axis=1))
  chosen = np.asarray(chosen)
  return body[chosen], local[chosen]


def make_kinematics(spec: HandSpec, n_surface: int = 0, n_contact: int = 0,
                    seed: int = 0, clearance: bool = False) -> HandKinematics:
  """Builds the static IK tables of a hand.

  Point table rows: F fingertip pads, the palm site, n_contact inner-surface
  samples (`inner_surface_samples`, for the contact term), n_surface area-uniform
  surface samples (for coverage), F fingertip cores (`fingertip_cores`), and
  with `clearance` the collision-geom cores (`geom_cores`).

  Args:
    spec: from `hands.load`.
    n_surface: number of collision-surface samples to track (0 = none).
    n_contact: number of inner-surface samples for the contact term (0 = none).
    seed: sampling seed (the samples are a fixed part of the table).
    clearance: add the geom cores (for the IK's clearance rows).
  """
  m = spec.model()
  sites = list(spec.fingertip_sites) + [spec.palm_site]
  site_ids = [m.site(s).id for s in sites]
  body = [int(m.site_bodyid[s]) for s in site_ids]
  local = [np.asarray(m.site_pos[s], np.float32) for s in site_ids]
  body = np.asarray(body, np.int32)
  local = np.stack(local)
  if n_contact:
    cb, cl = inner_surface_samples(spec, m, n_contact, seed)
    n_contact = len(cb)
    body = np.concatenate([body, cb])
    local = np.concatenate([local, cl])
  if n_surface:
    sb, sl, _ = sample_geom_surface(m, n_surface, seed)
    body = np.concatenate([body, sb])
    local = np.concatenate([local, sl])
  f = spec.n_fingers
  core_local, tip_depth = fingertip_cores(m, site_ids[:f])
  n_rows = len(body)
  body = np.concatenate([body, body[:f]])
  local = np.concatenate([local, core_local])
  clear_radius = np.zeros(0, np.float32)
  if clearance:
    gb, gl, clear_radius, _ = geom_cores(m, hand=spec.name)
    body = np.concatenate([body, gb])
    local = np.concatenate([local, gl])
  chain = _chain_mask(m, body)
  # qpos index = joint index for hinge/slide-only hands.
  if not np.array_equal(m.jnt_qposadr, np.arange(m.njnt)):
    raise ValueError(f"hand {spec.name!r} has joints with more than one qpos")
  return HandKinematics(
      spec=spec, model=m, mx=mjx.put_model(m, impl="jax"),
      point_body=body, point_local=local, chain=chain,
      is_hinge=np.asarray(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE),
      tip_slice=slice(0, f), palm_index=f,
      contact_slice=slice(f + 1, f + 1 + n_contact),
      surface_slice=slice(f + 1 + n_contact, f + 1 + n_contact + n_surface),
      core_slice=slice(n_rows, n_rows + f), tip_depth=tip_depth,
      lower=m.jnt_range[:, 0].astype(np.float32),
      upper=m.jnt_range[:, 1].astype(np.float32),
      clearance_slice=slice(n_rows + f, n_rows + f + len(clear_radius)),
      clearance_radius=clear_radius)


def _data(kin: HandKinematics, h: jax.Array) -> mjx.Data:
  d = mjx.make_data(kin.mx)
  return mjx.kinematics(kin.mx, d.replace(qpos=h))


def points(kin: HandKinematics, h: jax.Array,
           rows: np.ndarray | slice | None = None) -> jax.Array:
  """World positions of tracked points.

  Args:
    kin: the hand tables.
    h: (nq,) hand configuration.
    rows: which points (default all).

  Returns:
    (P, 3) positions.
  """
  d = _data(kin, h)
  return _points_from(kin, d, rows)


def _points_from(kin, d, rows):
  sel = slice(None) if rows is None else rows
  b = kin.point_body[sel]
  loc = jnp.asarray(kin.point_local[sel])
  return d.xpos[b] + jnp.einsum("pij,pj->pi", d.xmat[b], loc)


def points_and_jacobian(kin: HandKinematics, h: jax.Array,
                        rows: np.ndarray | slice | None = None
                        ) -> tuple[jax.Array, jax.Array]:
  """Positions and Jacobians of tracked points.

  Args:
    kin: the hand tables.
    h: (nq,) hand configuration.
    rows: which points (default all).

  Returns:
    p: (P, 3) positions; jac: (P, 3, nq) with jac[p, :, j] = d p / d h_j.
  """
  d = _data(kin, h)
  p = _points_from(kin, d, rows)
  sel = slice(None) if rows is None else rows
  chain = jnp.asarray(kin.chain[sel])                       # (P, nq)
  axis = d.xaxis                                            # (nq, 3)
  lever = p[:, None, :] - d.xanchor[None, :, :]             # (P, nq, 3)
  hinge_col = jnp.cross(jnp.broadcast_to(axis, lever.shape), lever)
  col = jnp.where(jnp.asarray(kin.is_hinge)[None, :, None], hinge_col,
                  jnp.broadcast_to(axis, lever.shape))
  jac = (col * chain[:, :, None]).transpose(0, 2, 1)        # (P, 3, nq)
  return p, jac


@functools.lru_cache(maxsize=None)
def load_kinematics(hand: str, n_surface: int = 0, n_contact: int = 0,
                    seed: int = 0, clearance: bool = False) -> HandKinematics:
  """Cached `make_kinematics(hands.load(hand), ...)`."""
  from second_grasp_jax import hands
  return make_kinematics(hands.load(hand), n_surface=n_surface,
                         n_contact=n_contact, seed=seed, clearance=clearance)
