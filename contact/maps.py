"""Precomputed contact maps: proposals -> masks -> SGCR for every (object, intent).

`build_contact_maps(objects_dir, renders_dir, out_dir, cfg)` writes

  out_dir/objects/<object_id>.npz   per object (resumable; written last, atomically)
  out_dir/proposals/<object_id>.json  the cleaned proposal
  out_dir/contact_maps.npz          all rows merged (M rows, N points each)
  out_dir/manifest.json             per row: object id, part, description,
                                    confidence; the config, skipped objects,
                                    timings

`contact_maps.npz` (M = all (object, intent) pairs, N = `sgcr.num_points`):
  points (M, N, 3) float32   object frame, lifted mask pixels (one fixed set of
                             points per row, shared by every stage below)
  normals (M, N, 3) float32  outward unit normals (mesh face normals)
  scores (M, N) float32      final SGCR score (S_norm on kept points, else 0)
  valid (M, N) bool          kept by full SGCR (Q_final)
  valid_raw (M, N) bool      lifted from the raw proposal masks (Q); False = padding
  valid_semantic (M, N) bool valid_raw & S_norm >= sgcr.semantic_threshold
  scores_raw (M, N) float32  S0 = calibrated confidence (before cross-view support)
  scores_semantic (M, N)     S_norm (after cross-view refinement, before geometry)
  seed (M, N) bool           the seed points Q_seed
  face (M, N) int32          mesh face each point was lifted from (-1 padding)
  view (M, N) int8           view it was lifted from (-1 padding)
  object_index (M,) int32    row in the objects manifest
  intent_index (M,) int32    intent number within its object's proposal
"""

from __future__ import annotations

import pathlib
import time
import numpy as np

from second_grasp_jax import config as config_lib
from second_grasp_jax import io
from second_grasp_jax.progress import progress, warn

MAPS_FILE = "contact_maps.npz"
ROW_KEYS = ("points", "normals", "scores", "valid", "valid_raw", "valid_semantic",
            "scores_raw", "scores_semantic", "seed", "face", "view")


def default_config() -> config_lib.ConfigDict:
  """Contact-map settings: `proposals` (backends, masks) and `sgcr` sections."""
  from second_grasp_jax.contact import proposals, sgcr
  return config_lib.locked({
      "proposals": proposals.default_config().to_dict(),
      "sgcr": sgcr.default_config().to_dict(),
      "seed": 0,  # PRNG seed of the point subsampling
  })


class ObjectMaps(dict):
  """Per-object result: arrays (K rows) + `intents` + `timings`."""


def _box_areas(intents) -> np.ndarray:
  from second_grasp_jax.contact import proposals
  boxes = proposals.boxes_array(intents)  # (K, I, 4), NaN where no box
  area = (boxes[..., 2] - boxes[..., 0]) * (boxes[..., 3] - boxes[..., 1])
  return np.where(np.isfinite(area) & (area > 0), area, 0.0).astype(np.float32)


_RUNNERS: dict = {}


def _runner(params):
  """A jitted SGCR over the K (padded) intents of one object, cached per params."""
  if params not in _RUNNERS:
    import functools
    import jax
    from second_grasp_jax.contact import sgcr
    object_axes = sgcr.SgcrInputs(mask=0, confidence=0, box_area=0, depth=None, K=None,
                                  world_to_cam=None, cam_to_world=None, normals=None,
                                  volume=None)
    fn = jax.vmap(functools.partial(sgcr.sgcr, params=params),
                  in_axes=(object_axes, 0))
    _RUNNERS[params] = jax.jit(fn)
  return _RUNNERS[params]


def object_inputs(mesh, views, masks, confidences, box_areas, cfg):
  """SgcrInputs of one object with K intents (object arrays unbatched).

  Args:
    mesh: trimesh.Trimesh (object frame); views: `views.npz` arrays;
    masks: (K, I, H, W) bool; confidences, box_areas: (K, I);
    cfg: the `sgcr` config section.

  Returns:
    (SgcrInputs with mask (K, I, H, W), confidence and box_area (K, I) and the
    object's arrays without a batch axis, seconds spent on the volume grid).
  """
  import jax.numpy as jnp
  from second_grasp_jax.contact import sgcr, volume
  t0 = time.perf_counter()
  vol = volume.build_volume(mesh, cfg.grid_resolution, cfg.grid_margin_voxels)
  t_vol = time.perf_counter() - t0
  normals = sgcr.pixel_normals(jnp.asarray(views["face_index"]),
                               jnp.asarray(mesh.face_normals, jnp.float32),
                               jnp.asarray(views["depth"]), jnp.asarray(views["K"]),
                               jnp.asarray(views["cam_to_world"]))
  inputs = sgcr.SgcrInputs(
      mask=jnp.asarray(masks), confidence=jnp.asarray(confidences, jnp.float32),
      box_area=jnp.asarray(box_areas, jnp.float32),
      depth=jnp.asarray(views["depth"]), K=jnp.asarray(views["K"]),
      world_to_cam=jnp.asarray(views["world_to_cam"]),
      cam_to_world=jnp.asarray(views["cam_to_world"]), normals=normals,
      volume=volume.Volume(*map(jnp.asarray, vol)))
  return inputs, t_vol


def pad_intents(masks, confidences, box_areas, k_max):
  """Pads the intent axis to `k_max` (empty masks, zero confidence) so one
  compiled function serves every object."""
  k = masks.shape[0]
  if k > k_max:
    raise ValueError(f"{k} intents exceed max_intents={k_max}")
  pad = k_max - k
  return (np.pad(masks, ((0, pad), (0, 0), (0, 0), (0, 0))),
          np.pad(confidences, ((0, pad), (0, 0))), np.pad(box_areas, ((0, pad), (0, 0))))


def run_sgcr_object(mesh, views, intents, masks, confidences, cfg, key) -> ObjectMaps:
  """SGCR for every intent of one object.

  Args:
    mesh: trimesh; views: `views.npz` arrays; intents: cleaned intents (K);
    masks: (K, I, H, W) bool; confidences: (K, I); cfg: `default_config()`;
    key: PRNG key.

  Returns:
    ObjectMaps with the ROW_KEYS arrays (K, N, ...) and `timings`.
  """
  import jax
  from second_grasp_jax.contact import sgcr
  params = sgcr.params_from_config(config_lib.from_dict(cfg.sgcr.to_dict()))
  k = len(intents)
  box_areas = _box_areas(intents)
  m, c, b = pad_intents(np.asarray(masks, bool), np.asarray(confidences, np.float32),
                        box_areas, max(k, cfg.proposals.max_intents))
  inputs, t_vol = object_inputs(mesh, views, m, c, b, cfg.sgcr)
  t0 = time.perf_counter()
  keys = jax.random.split(key, m.shape[0])
  out = jax.block_until_ready(_runner(params)(inputs, keys))
  t_sgcr = time.perf_counter() - t0
  res = ObjectMaps({name: np.asarray(getattr(out, name))[:k] for name in
                    ("points", "normals", "scores", "valid", "valid_raw",
                     "valid_semantic", "scores_raw", "scores_semantic", "seed")})
  src = np.asarray(out.source_pixel)[:k]
  n_views, height, width = np.shape(views["depth"])
  face_flat = np.asarray(views["face_index"]).reshape(-1)
  res["face"] = np.where(src >= 0, face_flat[np.maximum(src, 0)], -1).astype(np.int32)
  res["view"] = np.where(src >= 0, src // (height * width), -1).astype(np.int8)
  res["timings"] = {"volume_s": t_vol, "sgcr_s": t_sgcr}
  return res


def _object_fingerprint(cfg, views_path: pathlib.Path) -> str:
  return io.tree_fingerprint(cfg.to_dict(), io.file_sha256(views_path), "maps-v1")


def _load_done(path: pathlib.Path, fingerprint: str) -> dict | None:
  if not path.exists():
    return None
  try:
    data = io.read_npz(path)
  except Exception:  # unreadable: redo it
    return None
  if str(data.get("fingerprint", "")) != fingerprint:
    return None
  return data


class BackendError(RuntimeError):
  """The proposer or segmenter could not be built: a setup problem (missing
  weights or packages), the same for every object, so it stops the stage."""
  user_facing = True  # the CLI prints the message without a traceback


def _backends(proposal_cfg):
  """(proposer, segmenter) built once for the stage.

  Raises:
    BackendError: naming the backend and why.
  """
  from second_grasp_jax.contact import proposals, segment
  try:
    proposer = proposals.make_proposer(proposal_cfg)
    segmenter = segment.make_segmenter(proposal_cfg.segment)
  except (ImportError, OSError, ValueError) as e:
    # Setup problems only (missing packages, weights, files, a bad key); any
    # other error (a bug, out of memory) keeps its traceback.
    raise BackendError(
        f"contact maps: the proposals backend {proposal_cfg.backend!r} (segmenter "
        f"{proposal_cfg.segment.backend!r}) could not be built: "
        f"{type(e).__name__}: {e}") from e
  return proposer, segmenter


def build_contact_maps(objects_dir, renders_dir, out_dir,
                       cfg: config_lib.ConfigDict | None = None,
                       object_ids: list[str] | None = None) -> pathlib.Path:
  """Proposals, masks and SGCR for every object and intent; merged padded arrays.

  Args:
    objects_dir: the objects folder (its `manifest.json`).
    renders_dir: the renders folder (`<object_id>/views.npz`).
    out_dir: receives the files listed in the module docstring.
    cfg: `default_config()` or an override of it.
    object_ids: optional subset.

  Returns:
    The path of `contact_maps.npz`. Objects already done with the same config and
    renders are not redone; an object that fails (no render, no valid intent, a
    backend error) is skipped with a warning and listed under `skipped`.

  Raises:
    RuntimeError: when every object is skipped (naming the first one's reason).
  """
  import jax
  from second_grasp_jax import objects as objects_lib
  from second_grasp_jax.contact import proposals, render, segment
  cfg = cfg or default_config()
  out_dir = pathlib.Path(out_dir)
  renders_dir = pathlib.Path(renders_dir)
  records = objects_lib.load_manifest(objects_dir).objects
  index_of = {r.id: n for n, r in enumerate(records)}
  if object_ids is not None:
    wanted = set(object_ids)
    records = [r for r in records if r.id in wanted]
  proposal_cfg = config_lib.from_dict(cfg.proposals.to_dict())
  proposer = segmenter = None
  rows_meta, arrays, skipped, timings = [], {k: [] for k in ROW_KEYS}, [], {}
  obj_index, intent_index = [], []
  reused = 0
  for record in progress(records, desc="contact maps", unit="obj"):
    try:
      views_path = renders_dir / record.id / render.VIEWS_FILE
      if not views_path.exists():
        raise FileNotFoundError(f"no render at {views_path}")
      fingerprint = _object_fingerprint(cfg, views_path)
      obj_path = out_dir / "objects" / f"{record.id}.npz"
      prop_path = out_dir / "proposals" / f"{record.id}.json"
      done = _load_done(obj_path, fingerprint)
      if done is not None and prop_path.exists():
        intents = io.read_json(prop_path)["intents"]
        result = {k: done[k] for k in ROW_KEYS}
        timings[record.id] = io.read_json(obj_path.with_suffix(".json"))
        reused += 1
      else:
        views = render.load_views(views_path)
        if proposer is None:
          proposer, segmenter = _backends(proposal_cfg)
        t0 = time.perf_counter()
        intents, masks, conf = proposals.propose_and_segment(
            record, views, proposal_cfg, proposer=proposer, segmenter=segmenter)
        t_prop = time.perf_counter() - t0
        if not intents:
          raise ValueError("no valid grasp intent in the proposal")
        proposals.write_proposals(prop_path, {"object_id": record.id,
                                              "intents": intents})
        key = jax.random.fold_in(jax.random.key(cfg.seed), index_of[record.id])
        result = run_sgcr_object(record.load_mesh(), views, intents, masks, conf,
                                 cfg, key)
        t = dict(result.pop("timings"), propose_segment_s=t_prop)
        timings[record.id] = t
        io.write_json(obj_path.with_suffix(".json"), t)
        io.write_npz(obj_path, fingerprint=np.array(fingerprint),
                     **{k: result[k] for k in ROW_KEYS})
      for k_, intent in enumerate(intents):
        rows_meta.append({"object_id": record.id, "part": intent["part"],
                          "description": intent.get("description", ""),
                          "confidence": float(intent["confidence"]),
                          "view_confidence": intent.get("view_confidence", {}),
                          "intent_index": k_})
        obj_index.append(index_of[record.id])
        intent_index.append(k_)
      for k in ROW_KEYS:
        arrays[k].append(np.asarray(result[k]))
    except BackendError:
      raise
    except Exception as e:  # one bad object never kills the batch
      warn(f"contact maps: skipping object {record.id!r}: {type(e).__name__}: {e}")
      skipped.append({"id": record.id, "reason": f"{type(e).__name__}: {e}"})
  if records and not rows_meta:
    # Every object failed the same way, as a renders folder trimmed for
    # transfer does (scripts/pack_run.sh): an empty map would only fail later,
    # in the IK stage, with nothing naming the cause.
    first = skipped[0]
    raise RuntimeError(
        f"contact maps: all {len(records)} objects of {objects_dir} were skipped "
        f"(renders {renders_dir}); the first, {first['id']!r}: {first['reason']}")
  n = cfg.sgcr.num_points
  empty = {"points": (0, n, 3), "normals": (0, n, 3)}
  merged = {}
  for k in ROW_KEYS:
    if arrays[k]:
      merged[k] = np.concatenate(arrays[k])
    else:
      dtype = {"face": np.int32, "view": np.int8}.get(
          k, bool if k.startswith("valid") or k == "seed" else np.float32)
      merged[k] = np.zeros(empty.get(k, (0, n)), dtype)
  path = out_dir / MAPS_FILE
  io.write_npz(path, object_index=np.asarray(obj_index, np.int32),
               intent_index=np.asarray(intent_index, np.int32), **merged)
  io.write_json(out_dir / "manifest.json", {
      "rows": rows_meta, "config": cfg.to_dict(), "skipped": skipped,
      "objects_manifest": str(pathlib.Path(objects_dir) / "manifest.json"),
      "timings": timings, "reused": reused,
      "arrays": {k: list(v.shape) for k, v in merged.items()}})
  if skipped:
    warn(f"contact maps: {len(skipped)} object(s) skipped: "
         + ", ".join(s["id"] for s in skipped))
  return path


def load_contact_maps(path) -> dict[str, np.ndarray]:
  """Reads `contact_maps.npz` (a file or its folder)."""
  path = pathlib.Path(path)
  if path.is_dir():
    path = path / MAPS_FILE
  return io.read_npz(path)
