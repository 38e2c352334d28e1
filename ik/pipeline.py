"""contact_maps.npz -> pseudo_poses.npz for one hand (batched, resumable).

`run_ik(maps_dir, hand, out_dir=None, cfg=None) -> Path` reads
`maps_dir/contact_maps.npz` (+ `manifest.json` when present) and writes, under
`out_dir` (default `maps_dir/../ik/<hand>`, the run-directory layout):

  pseudo_poses.npz, rows aligned with contact_maps.npz (M rows):
    h (M, nq)                 full hand configuration (wrist 6 + joints)
    theta (M, n_joints)       finger joints, the pseudo-pose label theta*
    wrist_pos (M, 3)          wrist slides (= palm-site position, object frame)
    wrist_rot (M, 3)          wrist hinge angles (intrinsic X-Y-Z)
    residual (M,)             RMS fingertip-to-target distance (m) at h
    fingertip_targets (M, F, 3)  nearest region point of each finger at h
                              (moved out along its normal by `tip_offset`)
    fingertips (M, F, 3)      fingertip pad positions at h
    h0 (M, nq)                the initial pose
    status (M,) int8          0 ok, 1 empty map, 2 single point, 3 collinear
  manifest.json: hand, joint/finger names, config, input sha256, fingerprint,
    counts per status, rows that used a fallback (with object id), timings.

With `object_sdf` on, the keep-out / contact rows are judged against each
object's signed-distance grid (`metrics.sdf_grid`, `sdf_resolution` cells along
the longest side) instead of the contact map's tangent planes; that needs the
objects folder the maps refer to (`objects_dir`, rows matched by the maps'
`object_index`). A mesh that cannot be loaded or gridded gets a grid that is
"far outside" everywhere (no surface rows for its maps, a warning naming it).
With `proxy_surface` on, the map points are first moved onto the objects'
collision proxies (`proxy_surface.py`; same objects folder; an object without
readable proxies keeps its maps, with a warning); the manifest records how far.
With `clearance_weight` > 0, the hand's collision geoms are kept out of those
proxies (solver.py, "Clearance"); the proxies are then the distance field of
every surface row, so `object_sdf` must be off. The manifest records how deep
the hand is in the proxies at the poses.

Rows are solved in chunks of `batch_size` (one jit compile, padded last chunk);
each finished chunk is saved under `chunks/`, so an interrupted run resumes.
A finished output whose fingerprint matches is left as is.
"""

from __future__ import annotations

import functools
import pathlib
import time

import numpy as np

from second_grasp_jax import config as config_lib
from second_grasp_jax import io
from second_grasp_jax.progress import progress, warn

OUT_FILE = "pseudo_poses.npz"
MAPS_FILE = "contact_maps.npz"


def default_config() -> config_lib.ConfigDict:
  """IK settings (see solver.SolverParams for their meaning)."""
  return config_lib.locked({
      "iterations": 12,
      "damping": 0.05,
      "step_size": 1.0,
      "adaptive_damping": True,
      "damping_down": 0.5,
      "damping_up": 4.0,
      "damping_min": 0.002,
      "damping_max": 0.2,
      "limit_passes": 1,
      "wrist_weight": 0.5,
      "standoff": 0.01,
      # Fingertip targets lifted off the surface along the normal; 0 = off
      # (solver.SolverParams.tip_offset).
      "tip_offset": 0.0,
      # Rows turning the fingertip pads to face the surface; 0 = off
      # (solver.SolverParams.pad_facing_weight).
      "pad_facing_weight": 0.0,
      # Map points moved out along their normals onto the objects' collision
      # proxies before the IK (ik/proxy_surface.py); needs the objects folder.
      "proxy_surface": False,
      # Rows keeping the hand's collision geoms out of the objects' collision
      # proxies; 0 = off (solver.SolverParams.clearance_weight). Needs the
      # objects folder.
      "clearance_weight": 0.0,
      "clearance_slack": 0.001,
      "keepout_weight": 0.0,
      "keepout_margin": 0.005,
      "keepout_radius": 0.05,
      "contact_weight": 0.0,
      "contact_band": 0.03,
      "contact_points": 0,
      "min_spread": 0.001,
      # Approach normals tilted to at least 17 degrees above horizontal
      # (assign.limit_approach): on the real SGCR maps of 119 objects this cut
      # the hand points below the table from 4.1 % to 0.65 % at the same
      # residual (docs/benchmarks/ik.md). -1 = the paper's unconstrained h0.
      "min_approach_z": 0.3,
      # Two-phase schedule, off: see solver.SolverParams.finish_iterations.
      "finish_iterations": 0,
      "finish_damping": 0.05,
      "finish_wrist_weight": 0.5,
      "batch_size": 1024,
      # Object SDF grids for the surface rows (module docstring); off. With
      # contact_weight 0.5, contact_points 64, keepout_weight 1, damping 0.02,
      # wrist_weight 1, finish_iterations 4 this is the bench's 12+sdf+finish.
      "object_sdf": False,
      "sdf_resolution": 24,
  })


# Config keys of this stage that are not solver settings.
_NOT_SOLVER = ("batch_size", "object_sdf", "sdf_resolution", "proxy_surface")
# Options added after runs were made: left out of fingerprints at their "off"
# default, so those runs' pseudo poses stay cached.
_OFF_WHEN_UNSET = ("tip_offset", "pad_facing_weight", "proxy_surface",
                   "clearance_weight")
# Settings of an option that only matter while it is on: dropped with it.
_ONLY_WITH = {"clearance_slack": "clearance_weight"}


def fingerprint_config(cfg: config_lib.ConfigDict) -> dict:
  """The IK config as fingerprints see it (`_OFF_WHEN_UNSET` keys dropped at 0,
  with the settings that belong to them)."""
  d = cfg.to_dict()
  return {k: v for k, v in d.items()
          if not (k in _OFF_WHEN_UNSET and not v)
          and not (k in _ONLY_WITH and not d[_ONLY_WITH[k]])}


def solver_params(cfg: config_lib.ConfigDict):
  from second_grasp_jax.ik import solver
  d = {k: v for k, v in cfg.to_dict().items() if k not in _NOT_SOLVER}
  return solver.SolverParams(**d)


def _row_names(manifest: dict | None, m: int) -> list[str]:
  rows = (manifest or {}).get("rows")
  if isinstance(rows, list) and len(rows) == m:
    return [str(r.get("object_id", i)) + ":" + str(r.get("part", ""))
            if isinstance(r, dict) else str(i) for i, r in enumerate(rows)]
  return [f"row{i}" for i in range(m)]


def row_objects(objects_dir, object_index: np.ndarray):
  """The objects manifest's records, the distinct objects the rows use, and
  each row's index into those: (records, distinct (D,), row_object (M,)).

  Raises:
    ValueError: naming `objects_dir` when it has no readable manifest or an
      index is out of its range.
  """
  from second_grasp_jax import objects
  records = objects.load_manifest(objects_dir).objects
  index = np.asarray(object_index, np.int64)
  if index.size and (index.min() < 0 or index.max() >= len(records)):
    raise ValueError(f"{objects_dir}: contact-map object_index spans "
                     f"[{index.min()}, {index.max()}] but the manifest lists "
                     f"{len(records)} objects")
  distinct, row_object = np.unique(index, return_inverse=True)
  return records, distinct, row_object


def object_sdf_grids(objects_dir, object_index: np.ndarray, resolution: int = 24,
                     show_progress: bool = True) -> tuple[np.ndarray, ...]:
  """Per-row object SDF grids for `solve_arrays(..., sdf=...)`.

  Args:
    objects_dir: the objects folder (manifest.json) the maps' rows refer to.
    object_index: (M,) manifest index of each row's object.
    resolution: grid cells along each side.

  Returns:
    grid (M, G, G, G) float32 (positive outside), origin (M, 3), spacing (M,).
    An object whose mesh fails to load or grid gets a constant 1 m grid (no
    surface rows) and a warning naming it.

  Raises:
    ValueError: naming `objects_dir` when it has no readable manifest or an
      index is out of its range.
  """
  from second_grasp_jax.ik import metrics
  records, distinct, row_object = row_objects(objects_dir, object_index)
  grids = []
  it = progress(distinct, desc="object sdf", unit="obj") if show_progress else distinct
  for i in it:
    try:
      grids.append(metrics.sdf_grid(records[i].load_mesh(), resolution=resolution))
    except Exception as e:  # one broken mesh must not stop the stage
      warn(f"ik: object {records[i].id} ({objects_dir}): no SDF grid "
           f"({type(e).__name__}: {e}); its maps get no surface rows")
      grids.append({"grid": np.ones((resolution,) * 3, np.float32),
                    "origin": np.zeros(3, np.float32), "spacing": np.float32(1.0)})
  # one grid per distinct object, gathered to rows
  return tuple(np.stack([g[k] for g in grids]).astype(np.float32)[row_object]
               for k in ("grid", "origin", "spacing"))


def solve_arrays(hand: str, points: np.ndarray, normals: np.ndarray,
                 valid: np.ndarray, cfg: config_lib.ConfigDict | None = None,
                 chunk_dir: pathlib.Path | None = None, fingerprint: str = "",
                 show_progress: bool = True,
                 sdf=None, field: str = "grid") -> dict[str, np.ndarray]:
  """Solves every row of (M, N) contact-map arrays; returns the output arrays.

  Args:
    hand: hand name.
    points, normals: (M, N, 3); valid: (M, N) bool.
    cfg: `default_config()` with overrides.
    chunk_dir: where finished chunks are kept for resuming (None: no caching).
    fingerprint: tags the chunk files (a stale chunk is never reused).
    show_progress: progress bar on stderr.
    sdf: per-row object SDF grids (`object_sdf_grids`) for the surface rows,
      or a zero-argument function returning them, called at the first chunk
      that is not cached (a resumed run with every chunk done builds none);
      None: the contact map's tangent planes.
    field: what `sdf` holds: "grid" (grid, origin, spacing) or "boxes" (the
      proxies: center, quat, half, box_valid; `proxy_surface.load_boxes`).
  """
  from second_grasp_jax.ik import kinematics, solver
  cfg = cfg or default_config()
  params = solver_params(cfg)
  kin = kinematics.load_kinematics(hand, n_contact=params.contact_points,
                                   clearance=params.clearance_weight > 0)
  if field not in ("grid", "boxes"):
    raise ValueError(f"field {field!r}: must be 'grid' or 'boxes'")
  if params.clearance_weight > 0 and (sdf is None or field != "boxes"):
    raise ValueError("ik: clearance_weight > 0 needs the objects' proxy boxes "
                     "(sdf=..., field='boxes')")
  fn = solver.batched_solver(kin, params) if sdf is None \
      else (solver.batched_solver_sdf if field == "grid"
            else solver.batched_solver_boxes)(kin, params)
  m = points.shape[0]
  bs = max(1, min(int(cfg.batch_size), m))
  parts = []
  starts = range(0, m, bs)
  it = progress(starts, desc=f"ik {hand}", total=len(starts), unit="chunk") \
      if show_progress else starts
  for s in it:
    path = chunk_dir / f"chunk_{s:08d}_{fingerprint}.npz" if chunk_dir else None
    if path is not None and path.exists():
      parts.append(io.read_npz(path))
      continue
    e = min(s + bs, m)
    pad = bs - (e - s)
    def take(a):
      a = a[s:e]
      return np.concatenate([a, np.zeros((pad,) + a.shape[1:], a.dtype)]) if pad else a
    if callable(sdf):
      sdf = sdf()
    grids = () if sdf is None else tuple(take(a) for a in sdf)
    out = fn(take(points).astype(np.float32), take(normals).astype(np.float32),
             take(valid).astype(bool), *grids)
    tips = jax_points(kin, out["h"])
    part = {k: np.asarray(v)[:e - s] for k, v in out.items()
            if k in ("h", "h0", "residual", "targets", "status")}
    part["fingertips"] = np.asarray(tips)[:e - s]
    if path is not None:
      io.write_npz(path, **part)
    parts.append(part)
  cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
  h = cat["h"].astype(np.float32)
  return {
      "h": h, "theta": h[:, 6:], "wrist_pos": h[:, :3], "wrist_rot": h[:, 3:6],
      "residual": cat["residual"].astype(np.float32),
      "fingertip_targets": cat["targets"].astype(np.float32),
      "fingertips": cat["fingertips"].astype(np.float32),
      "h0": cat["h0"].astype(np.float32),
      "status": cat["status"].astype(np.int8),
  }


def hand_depth_stats(hand: str, h: np.ndarray, boxes: tuple[np.ndarray, ...],
                     batch_size: int = 1024) -> dict:
  """How deep the hand's collision geoms are in the rows' proxy boxes at poses h.

  Args:
    hand: hand name; h: (M, nq) poses; boxes: center (M, P, 3), quat (M, P, 4),
      half (M, P, 3), box_valid (M, P) (`proxy_surface.load_boxes`).

  Returns:
    rows_over_5mm_pct: rows with some geom core more than 5 mm inside;
    median_depth_mm: median over rows of the deepest core's depth (0 where
    the hand is clear, or the row's object has no proxies).
  """
  m = len(h)
  if m == 0:
    return {"rows_over_5mm_pct": 0.0, "median_depth_mm": 0.0}
  fn = _depth_fn(hand)
  bs = max(1, min(batch_size, m))
  parts = []
  for s in range(0, m, bs):
    # the last chunk padded to bs rows: one compile
    chunk = [np.asarray(a[s:s + bs]) for a in (h, *boxes)]
    pad = bs - len(chunk[0])
    chunk = [np.concatenate([a, np.repeat(a[-1:], pad, 0)]) if pad else a for a in chunk]
    parts.append(np.asarray(fn(*chunk))[:bs - pad])
  depth = np.concatenate(parts)
  depth = np.where(np.isfinite(depth), np.maximum(depth, 0.0), 0.0)
  return {"rows_over_5mm_pct": float(100 * np.mean(depth > 5e-3)),
          "median_depth_mm": float(1000 * np.median(depth))}


@functools.lru_cache(maxsize=None)
def _depth_fn(hand: str):
  """jit(vmap) of the deepest geom core's depth in the boxes, per row."""
  import jax
  from second_grasp_jax.envs import rewards
  from second_grasp_jax.ik import kinematics
  kin = kinematics.load_kinematics(hand, clearance=True)
  radius = np.asarray(kin.clearance_radius)

  def deepest(q, center, quat, half, box_valid):
    # inf where the object has no valid box: hand_depth_stats reads it as 0
    c = kinematics.points(kin, q, kin.clearance_slice)
    return -jax.numpy.min(rewards.box_sdf(c, center, quat, half, box_valid) - radius)
  return jax.jit(jax.vmap(deepest))


def jax_points(kin, h):
  """(B, F, 3) fingertip pads for (B, nq) configurations (jitted, cached)."""
  import jax
  from second_grasp_jax.ik import kinematics
  fn = _TIP_FNS.get(id(kin))
  if fn is None:
    fn = jax.jit(jax.vmap(lambda q: kinematics.points(kin, q, kin.tip_slice)))
    _TIP_FNS[id(kin)] = fn
  return fn(h)


_TIP_FNS: dict = {}


def run_ik(maps_dir, hand: str, out_dir=None,
           cfg: config_lib.ConfigDict | None = None,
           objects_dir=None) -> pathlib.Path:
  """Writes pseudo_poses.npz + manifest.json for one hand (module docstring).

  `objects_dir` (the objects the maps refer to) is read only with
  `cfg.object_sdf` or `cfg.proxy_surface` on, or `cfg.clearance_weight` > 0.

  Raises:
    ValueError: naming the file or array when the contact maps are malformed,
      when `object_sdf`, `proxy_surface` or clearance is on without a usable
      `objects_dir`, or naming the key when a clearance setting is negative or
      clearance and `object_sdf` are both on.
  """
  from second_grasp_jax import hands
  from second_grasp_jax.ik import assign
  maps_dir = pathlib.Path(maps_dir)
  maps_path = maps_dir / MAPS_FILE
  if not maps_path.exists():
    raise ValueError(f"no {MAPS_FILE} in {maps_dir}")
  spec = hands.load(hand)
  cfg = cfg or default_config()
  out_dir = pathlib.Path(out_dir) if out_dir else maps_dir.parent / "ik" / spec.name
  maps = io.read_npz(maps_path)
  for key in ("points", "normals", "valid"):
    if key not in maps:
      raise ValueError(f"{maps_path}: missing array {key!r}")
  points, normals, valid = maps["points"], maps["normals"], maps["valid"]
  if points.ndim != 3 or points.shape[-1] != 3 or normals.shape != points.shape \
      or valid.shape != points.shape[:2]:
    raise ValueError(f"{maps_path}: expected points/normals (M, N, 3) and valid "
                     f"(M, N), got {points.shape}, {normals.shape}, {valid.shape}")
  manifest_in = None
  if (maps_dir / "manifest.json").exists():
    manifest_in = io.read_json(maps_dir / "manifest.json")
  in_sha = io.file_sha256(maps_path)
  objects_sha = ""
  for key in ("clearance_weight", "clearance_slack"):
    if cfg[key] < 0:
      raise ValueError(f"ik.{key}={cfg[key]}: must be >= 0")
  clearance = cfg.clearance_weight > 0
  if clearance and cfg.object_sdf:
    raise ValueError("ik: clearance_weight > 0 reads the objects' collision "
                     "proxies as the distance field; set object_sdf=false")
  if cfg.object_sdf or cfg.proxy_surface or clearance:
    what = ("object_sdf" if cfg.object_sdf else
            "proxy_surface" if cfg.proxy_surface else "clearance_weight")
    if objects_dir is None or not (pathlib.Path(objects_dir) / "manifest.json").exists():
      raise ValueError(f"ik: {what} needs the objects folder the maps in "
                       f"{maps_dir} refer to (objects_dir={objects_dir!r} has no "
                       "manifest.json)")
    if "object_index" not in maps:
      raise ValueError(f"{maps_path}: {what} needs the array 'object_index'")
    objects_sha = io.file_sha256(pathlib.Path(objects_dir) / "manifest.json")
  # the clearance spheres' layout (kinematics.geom_cores) is code, not config:
  # its version joins the fingerprint while clearance is on
  fp = io.tree_fingerprint(in_sha, spec.name, spec.mjcf, fingerprint_config(cfg), "ik-v1",
                           *([objects_sha] if objects_sha else []),
                           *(["clearance-cores-v2"] if clearance else []))
  out_path = out_dir / OUT_FILE
  man_path = out_dir / "manifest.json"
  if out_path.exists() and man_path.exists():
    try:
      if io.read_json(man_path).get("fingerprint") == fp:
        return out_path
    except (OSError, ValueError):
      pass
  t0 = time.time()
  proxy_stats, loaded = None, None
  if cfg.proxy_surface or clearance:
    from second_grasp_jax.ik import proxy_surface
    loaded = proxy_surface.load_boxes(objects_dir, maps["object_index"])
  if cfg.proxy_surface:
    points, normals, proxy_stats = proxy_surface.proxy_surface_maps(
        objects_dir, maps["object_index"], points, normals, valid, boxes=loaded)
  sdf, field = None, "grid"
  if cfg.object_sdf:
    sdf = lambda: object_sdf_grids(objects_dir, maps["object_index"],
                                   cfg.sdf_resolution)
  boxes = None
  if clearance:
    boxes = loaded[:4]
    sdf, field = boxes, "boxes"
  arrays = solve_arrays(spec.name, points, normals, valid, cfg,
                        chunk_dir=out_dir / "chunks", fingerprint=fp, sdf=sdf,
                        field=field)
  elapsed = time.time() - t0
  clearance_stats = hand_depth_stats(spec.name, arrays["h"], boxes) if clearance else None
  names = _row_names(manifest_in, points.shape[0])
  fallback = []
  for i, s in enumerate(arrays["status"]):
    if s != assign.OK:
      fallback.append({"row": i, "name": names[i],
                       "status": assign.STATUS_NAMES[int(s)]})
      if s == assign.EMPTY:
        warn(f"ik {spec.name}: contact map {names[i]} (row {i}) is empty; its "
             "pose is the initial pose (status 'empty')")
  io.write_npz(out_path, **arrays)
  io.write_json(man_path, {
      "hand": spec.name,
      "joint_names": list(spec.joint_names),
      "finger_names": list(spec.finger_names),
      "fingertip_sites": list(spec.fingertip_sites),
      "rows": int(points.shape[0]),
      "contact_maps": str(maps_path),
      "contact_maps_sha256": in_sha,
      "config": cfg.to_dict(),
      "fingerprint": fp,
      "status_counts": {n: int(np.sum(arrays["status"] == k))
                        for k, n in enumerate(assign.STATUS_NAMES)},
      "fallback_rows": fallback,
      "residual_mm": {"mean": float(1000 * np.mean(arrays["residual"])),
                      "median": float(1000 * np.median(arrays["residual"]))},
      "seconds": elapsed,
      **({"proxy_surface": proxy_stats} if proxy_stats else {}),
      **({"clearance": clearance_stats} if clearance_stats else {}),
  })
  for p in (out_dir / "chunks").glob("chunk_*.npz"):
    p.unlink()
  try:
    (out_dir / "chunks").rmdir()
  except OSError:
    pass
  return out_path
