"""Contact-map quality against the ground-truth parts of procedural objects.

Each row of `contact_maps.npz` (one intent of one object) is matched to one
ground-truth part: by name when the intent's part name equals one of the object's
`part_names` (after lower-casing and stripping), else to the part that holds the
most raw contact points (largest overlap); `match` records which rule was used
(`"name"`, `"overlap"` or `"none"` when no raw point has a labelled face).

Per row and per stage (`raw` = every lifted proposal point `valid_raw`,
`semantic` = `valid_semantic`, `sgcr` = `valid`), over the same lifted points:
- precision: the share of the stage's points whose source face (`face`) belongs
  to the matched part (`face_part[face] == part`);
- IoU with the part's surface, on a dense area-uniform surface sampling of the
  mesh (`iou_samples` points): a sample is predicted when a stage point lies
  within `radius` of it, ground truth when its face belongs to the part;
  IoU = |pred & gt| / |pred | gt| (so it is area-weighted). Only the four side
  views see the object, so unseen surface caps the IoU alike for every stage;
- components: connected components of the stage's points under a radius graph
  (points closer than `radius` are linked).
`radius = radius_factor * sqrt(mesh.area / num_points)`, i.e. a few typical point
spacings.
"""

from __future__ import annotations

import pathlib

import numpy as np

from second_grasp_jax import config as config_lib

STAGES = {"raw": "valid_raw", "semantic": "valid_semantic", "sgcr": "valid"}


def default_config() -> config_lib.ConfigDict:
  return config_lib.locked({
      # "name": by part name, else by largest overlap; "overlap": always by the
      # largest overlap (measures localisation even when the proposer's names
      # are guesses, as the geometric proposer's are).
      "match": "name",
      "iou_samples": 20000,
      "radius_factor": 2.0,
      "seed": 0,
  })


def match_part(intent_part: str, part_names, raw_faces: np.ndarray,
               face_part: np.ndarray, rule: str = "name") -> tuple[int, str]:
  """The ground-truth part of an intent: (part index or -1, "name"|"overlap"|"none").

  Args:
    intent_part: the proposal's part name; part_names: the object's parts;
    raw_faces: (P,) source faces of the raw points; face_part: (F,) labels;
    rule: "name" (name first, else overlap) or "overlap".
  """
  if rule not in ("name", "overlap"):
    raise ValueError(f"quality match rule must be 'name' or 'overlap', got {rule!r}")
  names = [str(p).strip().lower() for p in part_names]
  wanted = str(intent_part).strip().lower()
  if rule == "name" and wanted in names:
    return names.index(wanted), "name"
  labels = face_part[raw_faces[raw_faces >= 0]]
  labels = labels[labels >= 0]
  if labels.size == 0:
    return -1, "none"
  return int(np.bincount(labels).argmax()), "overlap"


def segment_name_match(face_segment: np.ndarray, segment_names, areas: np.ndarray,
                       face_part: np.ndarray, part_names) -> dict[str, dict[str, float]]:
  """How well a segmentation's names point at the ground-truth parts.

  Args:
    face_segment: (F,) segment index per face; segment_names: name per segment;
    areas: (F,) face areas; face_part: (F,) ground-truth part per face;
    part_names: the object's ground-truth part names.
  Returns:
    {name shared by a segment and a ground-truth part: {"precision": share of
    that segment's area on the ground-truth part of the same name, "recall":
    share of that part's area inside the segment}}. A name given to several
    segments scores the first of them.
  """
  out = {}
  for k, name in enumerate(segment_names):
    if name in part_names and name not in out:
      sel = face_segment == k
      gt = face_part == list(part_names).index(name)
      hit = areas[sel & gt].sum()
      out[name] = {"precision": float(hit / max(areas[sel].sum(), 1e-12)),
                   "recall": float(hit / max(areas[gt].sum(), 1e-12))}
  return out


def count_components(points: np.ndarray, radius: float) -> int:
  """Connected components of a radius graph over points (P, 3); 0 for no point."""
  from scipy.sparse import csgraph
  from scipy.spatial import cKDTree
  if len(points) == 0:
    return 0
  graph = cKDTree(points).sparse_distance_matrix(cKDTree(points), radius,
                                                 output_type="coo_matrix")
  n, _ = csgraph.connected_components(graph, directed=False)
  return int(n)


class SurfaceSampling:
  """A dense area-uniform sampling of one mesh with its ground-truth labels."""

  def __init__(self, mesh, face_part: np.ndarray, samples: int, seed: int):
    from scipy.spatial import cKDTree
    import trimesh
    pts, faces = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    self.points = np.asarray(pts)
    self.labels = np.asarray(face_part)[faces]
    self.tree = cKDTree(self.points)

  def iou(self, stage_points: np.ndarray, part: int, radius: float) -> float:
    gt = self.labels == part
    pred = np.zeros(len(self.points), bool)
    if len(stage_points):
      hits = self.tree.query_ball_point(stage_points, radius)
      idx = np.unique(np.concatenate([np.asarray(h, int) for h in hits]))
      pred[idx] = True
    union = (pred | gt).sum()
    return float((pred & gt).sum() / union) if union else 0.0


def evaluate_row(row: dict, part: int, face_part: np.ndarray, sampling: SurfaceSampling,
                 radius: float) -> dict:
  """Per-stage precision / IoU / components of one row (arrays of one (object, intent))."""
  out = {}
  for stage, key in STAGES.items():
    sel = np.asarray(row[key], bool)
    pts = np.asarray(row["points"])[sel]
    faces = np.asarray(row["face"])[sel]
    on_part = (faces >= 0) & (face_part[np.maximum(faces, 0)] == part)
    out[stage] = {
        "points": int(sel.sum()),
        "precision": float(on_part.mean()) if sel.any() else 0.0,
        "iou": sampling.iou(pts, part, radius),
        "components": count_components(pts, radius),
    }
  return out


def evaluate(objects_dir, maps_dir, cfg: config_lib.ConfigDict | None = None) -> dict:
  """Quality of every row of a contact-maps folder against ground truth.

  Returns:
    {"rows": [{object_id, part, gt_part, match, raw: {...}, semantic, sgcr}],
     "summary": {stage: {precision, iou, components} means over matched rows},
     "matched_rows", "rows_total", "match_rules": {"name": n, "overlap": n}}.
  """
  from second_grasp_jax import io
  from second_grasp_jax import objects as objects_lib
  from second_grasp_jax.contact import maps
  cfg = cfg or default_config()
  records = objects_lib.load_manifest(objects_dir).objects
  data = maps.load_contact_maps(maps_dir)
  manifest = io.read_json(pathlib.Path(maps_dir) / "manifest.json")
  n_points = data["points"].shape[1]
  rows_out, cache = [], {}
  for m, meta in enumerate(manifest["rows"]):
    record = records[int(data["object_index"][m])]
    if record.id not in cache:
      mesh = record.load_mesh()
      face_part = np.asarray(record.face_part())
      radius = cfg.radius_factor * float(np.sqrt(mesh.area / n_points))
      cache = {record.id: (face_part, SurfaceSampling(mesh, face_part, cfg.iou_samples,
                                                      cfg.seed), radius)}
    face_part, sampling, radius = cache[record.id]
    row = {k: data[k][m] for k in maps.ROW_KEYS}
    raw_faces = row["face"][row["valid_raw"]]
    part, rule = match_part(meta["part"], record.part_names, raw_faces, face_part,
                            cfg.match)
    entry = {"object_id": record.id, "part": meta["part"], "match": rule,
             "gt_part": record.part_names[part] if part >= 0 else None}
    if part >= 0:
      entry.update(evaluate_row(row, part, face_part, sampling, radius))
    rows_out.append(entry)
  return {"rows": rows_out, **summarize(rows_out)}


def summarize(rows: list[dict]) -> dict:
  matched = [r for r in rows if r["match"] != "none"]
  summary = {}
  for stage in STAGES:
    summary[stage] = {k: float(np.mean([r[stage][k] for r in matched])) if matched
                      else float("nan") for k in ("precision", "iou", "components")}
  rules = {}
  for r in rows:
    rules[r["match"]] = rules.get(r["match"], 0) + 1
  return {"summary": summary, "matched_rows": len(matched), "rows_total": len(rows),
          "match_rules": rules}

