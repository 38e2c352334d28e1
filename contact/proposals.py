"""Grasp-intent proposals: the paper's JSON schema, its post-processing, backends.

A proposal file (one per object) holds 2-4 grasp intents:

```json
{"intents": [{"part": "handle", "description": "the mug's side handle",
              "confidence": 0.8,
              "visibility": {"front": true, "back": true, "left": false, "right": true},
              "boxes": {"front": [x0, y0, x1, y1], "back": [...], "right": [...]}}]}
```

Boxes are in pixels of the rendered views (x = column, y = row, x1/y1 exclusive).
`confidence` may also be a per-view mapping. Post-processing (paper, appendix):
invalid boxes are clipped to the image or removed (non-numeric, NaN, zero area,
outside the image), confidences clipped to [0, 1], visibility derived from box
existence (a view is visible iff it keeps a valid box: the prompt forbids boxes on
hidden views, so a flag that disagrees with the boxes is unreliable), part names
normalised. Malformed answers never raise: they produce no intents and a warning
naming the object.

Backends (`Proposer.propose(object_id, views, mesh) -> raw answer`):
`geometric` (offline, `proposer_geometric.py`, the default), `vlm` (Qwen3-VL,
`vlm.py`) and `json` (a folder of `<object_id>.json` made elsewhere).
"""

from __future__ import annotations

import abc
import json
import math
import pathlib
import re
from typing import Any, Mapping, Sequence

import numpy as np

from second_grasp_jax import config as config_lib
from second_grasp_jax import io
from second_grasp_jax.contact import camera
from second_grasp_jax.progress import warn


def default_config() -> config_lib.ConfigDict:
  """Proposal + mask settings (backends have their own sub-sections)."""
  return config_lib.locked({
      "backend": "geometric",  # geometric | vlm | json
      "min_intents": 2,
      "max_intents": 4,
      "default_confidence": 0.5,  # when an intent has none (or NaN)
      "min_box_px": 2.0,          # boxes thinner than this (after clipping) go
      "json_dir": "",             # json backend: folder of <object_id>.json
      "geometric": {
          "max_parts": 4,
          # of the surface area; 3 % until the thirteenth session, which left
          # small kettle lids and wine-glass stems inside their neighbours
          # (docs/benchmarks/part_names.md)
          "min_part_fraction": 0.02,
          "slices": 24,               # principal-axis profile resolution
          "jump_ratio": 0.12,         # relative radius jump that cuts a part
          # m above the object's lowest point that a part's top must reach to
          # be proposed: a fingertip (the Shadow hand's finger capsules are
          # 1.8 cm across) cannot hold a foot ring or flat bottom lying on the
          # table (a wine glass's 0.3-0.5 cm base)
          "min_top_height": 0.02,
          "seed": 0,
      },
      "vlm": {
          "model": "Qwen/Qwen3-VL-8B-Instruct",  # hub id (cache only) or local path
          "temperature": 0.2,
          "repetition_penalty": 1.1,
          "max_new_tokens": 3000,
          "box_coords": "relative1000",  # Qwen3-VL grounding: 0..1000 per axis
          "device": "auto",
          "dtype": "auto",
          "seed": 0,
      },
      "segment": {
          "backend": "grabcut",  # grabcut | box | sam2
          "grabcut_iters": 3,
          "min_mask_fraction": 0.05,  # of the box's silhouette; else fall back
          "sam2_checkpoint": "",
          "sam2_config": "",
          "device": "cpu",
      },
  })


class ProposalError(ValueError):
  """An answer that holds no usable JSON object."""


# ---------------------------------------------------------------------------
# Parsing.

_FENCE = re.compile(r"```(?:json|JSON)?\s*(.*?)```", re.DOTALL)


def _balanced_objects(text: str):
  """Yields every top-level balanced `{...}` substring (string-aware)."""
  depth, start, in_str, escape = 0, None, False, False
  for i, ch in enumerate(text):
    if in_str:
      if escape:
        escape = False
      elif ch == "\\":
        escape = True
      elif ch == '"':
        in_str = False
      continue
    if ch == '"':
      in_str = depth > 0
    elif ch == "{":
      if depth == 0:
        start = i
      depth += 1
    elif ch == "}" and depth > 0:
      depth -= 1
      if depth == 0:
        yield text[start:i + 1]


def extract_json(text: str | Mapping[str, Any]) -> dict:
  """The JSON object in a model answer: plain, ```json fenced, or in chat text.

  Tries the whole text, then fenced blocks, then every balanced `{...}`; a top
  level list of intents is wrapped as `{"intents": [...]}`. NaN/Infinity literals
  are accepted (and cleaned later).

  Raises:
    ProposalError: when no JSON object can be found.
  """
  if isinstance(text, Mapping):
    return dict(text)
  if not isinstance(text, str):
    raise ProposalError(f"answer is a {type(text).__name__}, not text")
  candidates = [text.strip()]
  candidates += [m.group(1).strip() for m in _FENCE.finditer(text)]
  candidates += list(_balanced_objects(text))
  for cand in candidates:
    try:
      obj = json.loads(cand)
    except (json.JSONDecodeError, ValueError):
      continue
    if isinstance(obj, list) and all(isinstance(x, dict) for x in obj):
      return {"intents": obj}
    if isinstance(obj, dict):
      if "intents" not in obj and "part" in obj:
        return {"intents": [obj]}
      return obj
  snippet = text.strip().replace("\n", " ")[:80]
  raise ProposalError(f"no JSON object in the answer (starts {snippet!r})")


_ARTICLES = {"the", "a", "an", "its", "object", "objects"}


def normalise_name(name: Any) -> str:
  """Lower case, ASCII letters/digits and single spaces, no leading article:
  `"The Mug's  Handle!"` -> `"mug s handle"` -> `"mug handle"` (possessive s
  dropped). Returns "" for anything unusable."""
  if not isinstance(name, str):
    return ""
  text = name.lower().replace("'s ", " ").replace("_", " ").replace("-", " ")
  words = re.sub(r"[^a-z0-9 ]+", " ", text).split()
  while len(words) > 1 and words[0] in _ARTICLES:
    words = words[1:]
  return " ".join(words[:4])


def _number(x: Any) -> float | None:
  if isinstance(x, bool):
    return None
  if isinstance(x, (int, float, np.number)):
    x = float(x)
  elif isinstance(x, str):
    try:
      x = float(x.strip())
    except ValueError:
      return None
  else:
    return None
  return x if math.isfinite(x) else None


def clean_box(box: Any, width: int, height: int,
              min_size: float = 2.0) -> tuple[list[float] | None, str | None]:
  """Validates one box `[x0, y0, x1, y1]` (pixels).

  Swapped corners are sorted; the box is clipped to `[0, width] x [0, height]`.

  Returns:
    (box or None, why it was changed/removed or None).
  """
  if isinstance(box, Mapping):  # {"x0":..} or {"bbox": [...]}
    box = box.get("bbox", box.get("box", [box.get(k) for k in ("x0", "y0", "x1", "y1")]))
  if not isinstance(box, (list, tuple, np.ndarray)) or len(box) != 4:
    return None, "not four numbers"
  vals = [_number(x) for x in box]
  if any(v is None for v in vals):
    return None, "non-numeric or NaN coordinate"
  x0, y0, x1, y1 = vals
  x0, x1 = min(x0, x1), max(x0, x1)
  y0, y1 = min(y0, y1), max(y0, y1)
  note = None
  cx0, cy0 = min(max(x0, 0.0), width), min(max(y0, 0.0), height)
  cx1, cy1 = min(max(x1, 0.0), width), min(max(y1, 0.0), height)
  if (cx0, cy0, cx1, cy1) != (x0, y0, x1, y1):
    note = "clipped to the image"
  if cx1 - cx0 < min_size or cy1 - cy0 < min_size:
    return None, "zero area or outside the image"
  return [cx0, cy0, cx1, cy1], note


def _view_mapping(value: Any, views: Sequence[str]) -> dict:
  """A per-view field as a dict: accepts {"front": ..}, or a list in view order."""
  if isinstance(value, Mapping):
    return {str(k).strip().lower(): v for k, v in value.items()}
  if isinstance(value, (list, tuple)) and len(value) == len(views) and not (
      len(value) == 4 and all(_number(v) is not None for v in value)):
    return dict(zip(views, value))
  return {}


def _confidence(value: Any, default: float) -> tuple[float, bool]:
  c = _number(value)
  if c is None:
    return default, value is not None
  return float(np.clip(c, 0.0, 1.0)), False


def postprocess(answer: Any, width: int, height: int, object_id: str = "?",
                views: Sequence[str] = camera.VIEW_NAMES,
                cfg: config_lib.ConfigDict | None = None) -> dict:
  """Parses and cleans a raw answer into the proposal schema.

  Args:
    answer: model text (possibly chatty or fenced) or an already parsed dict.
    width, height: image size, for the boxes.
    object_id: named in every warning.
    views: the view names, in order.
    cfg: `default_config()` (intents limits, default confidence, min box size).

  Returns:
    `{"object_id", "intents": [...], "warnings": [...]}`; each intent has
    `part` (normalised), `description`, `confidence` in [0, 1] (the intent's
    maximum over views), `view_confidence` {view: float}, `visibility`
    {view: bool} (all views) and `boxes` {view: [x0, y0, x1, y1]} (visible views
    only). Never raises on malformed input; problems go to `warnings` and are
    printed with the object id.
  """
  cfg = cfg or default_config()
  notes: list[str] = []

  def note(msg):
    notes.append(msg)
    warn(f"proposals for {object_id!r}: {msg}")

  try:
    data = extract_json(answer)
  except ProposalError as e:
    note(str(e))
    return {"object_id": object_id, "intents": [], "warnings": notes}
  raw_intents = data.get("intents", data.get("parts", data.get("grasp_intents")))
  if not isinstance(raw_intents, list):
    note("no 'intents' list in the answer")
    return {"object_id": object_id, "intents": [], "warnings": notes}

  intents = []
  seen = set()
  for n, raw in enumerate(raw_intents):
    if not isinstance(raw, Mapping):
      note(f"intent {n} is not an object; dropped")
      continue
    name = normalise_name(raw.get("part", raw.get("name", raw.get("part_name"))))
    if not name:
      note(f"intent {n} has no usable part name; dropped")
      continue
    if name in seen:
      note(f"intent {n}: duplicate part {name!r}; dropped")
      continue
    boxes_in = _view_mapping(raw.get("boxes", raw.get("bbox", raw.get("bboxes"))),
                             views)
    vis_in = _view_mapping(raw.get("visibility", raw.get("visible")), views)
    conf_in = raw.get("confidence", raw.get("score"))
    conf_views = _view_mapping(conf_in, views) if isinstance(conf_in, Mapping) else {}
    base_conf, bad = _confidence(None if conf_views else conf_in,
                                 cfg.default_confidence)
    if bad:
      note(f"intent {name!r}: confidence {conf_in!r} is not a number; using "
           f"{cfg.default_confidence}")
    boxes, visibility, view_conf = {}, {}, {}
    for view in views:
      box, why = (None, None)
      if boxes_in.get(view) is not None:
        box, why = clean_box(boxes_in[view], width, height, cfg.min_box_px)
        if why:
          note(f"intent {name!r}, view {view!r}: box {boxes_in[view]!r} {why}"
               + ("" if box else "; removed"))
      flag = vis_in.get(view)
      if box is not None and flag is False:
        note(f"intent {name!r}, view {view!r}: marked not visible but has a box; "
             "visibility taken from the box")
      visibility[view] = box is not None
      if box is not None:
        boxes[view] = box
        c, bad = (_confidence(conf_views[view], base_conf) if view in conf_views
                  else (base_conf, False))
        view_conf[view] = c
      else:
        view_conf[view] = 0.0
    if not boxes:
      note(f"intent {name!r} has no valid box in any view; dropped")
      continue
    seen.add(name)
    desc = raw.get("description", "")
    intents.append({
        "part": name,
        "description": desc.strip() if isinstance(desc, str) else "",
        "confidence": max(view_conf.values()),
        "view_confidence": view_conf,
        "visibility": visibility,
        "boxes": boxes,
    })
  if len(intents) > cfg.max_intents:
    note(f"{len(intents)} intents; keeping the {cfg.max_intents} most confident")
    order = sorted(range(len(intents)), key=lambda k: -intents[k]["confidence"])
    intents = [intents[k] for k in sorted(order[:cfg.max_intents])]
  if len(intents) < cfg.min_intents:
    note(f"only {len(intents)} valid intent(s) (wanted {cfg.min_intents}-"
         f"{cfg.max_intents})")
  return {"object_id": object_id, "intents": intents, "warnings": notes}


def boxes_array(intents: Sequence[Mapping], views: Sequence[str] = camera.VIEW_NAMES
                ) -> np.ndarray:
  """(K, I, 4) float32 boxes, NaN where the part has no box in that view."""
  out = np.full((len(intents), len(views), 4), np.nan, np.float32)
  for k, intent in enumerate(intents):
    for i, view in enumerate(views):
      if view in intent["boxes"]:
        out[k, i] = intent["boxes"][view]
  return out


def confidences_array(intents: Sequence[Mapping],
                      views: Sequence[str] = camera.VIEW_NAMES) -> np.ndarray:
  """(K, I) float32 per-view confidences c_i^(k) (0 where not visible)."""
  out = np.zeros((len(intents), len(views)), np.float32)
  for k, intent in enumerate(intents):
    for i, view in enumerate(views):
      if intent["visibility"].get(view):
        out[k, i] = intent["view_confidence"].get(view, intent["confidence"])
  return out


# ---------------------------------------------------------------------------
# Backends.


class Proposer(abc.ABC):
  """Makes raw grasp-intent answers for one object; `propose` cleans them."""

  name = "base"

  def __init__(self, cfg: config_lib.ConfigDict | None = None):
    self.cfg = cfg or default_config()

  @abc.abstractmethod
  def propose_raw(self, object_id: str, views: Mapping[str, np.ndarray],
                  mesh=None) -> Any:
    """Returns the backend's raw answer (text or dict) for one object.

    Args:
      object_id: the object's id.
      views: the `views.npz` arrays (rgb (I, H, W, 3), depth, face_index, ...).
      mesh: the object's trimesh (needed by the geometric backend only).
    """

  def propose(self, object_id: str, views: Mapping[str, np.ndarray],
              mesh=None) -> dict:
    """Raw answer -> cleaned proposal dict (see `postprocess`); never raises on
    a malformed answer, only on a backend failure (missing weights...)."""
    height, width = np.shape(views["depth"])[1:3]
    raw = self.propose_raw(object_id, views, mesh)
    out = postprocess(raw, width, height, object_id, camera.VIEW_NAMES, self.cfg)
    out["backend"] = self.name
    return out


class JsonProposer(Proposer):
  """Proposals made elsewhere: `<json_dir>/<object_id>.json` (same schema)."""

  name = "json"

  def __init__(self, cfg: config_lib.ConfigDict | None = None,
               json_dir: str | pathlib.Path | None = None):
    super().__init__(cfg)
    self.json_dir = pathlib.Path(json_dir or self.cfg.json_dir)
    if not str(json_dir or self.cfg.json_dir):
      raise ValueError("json proposer: set json_dir (--set proposals.json_dir=DIR)")

  def propose_raw(self, object_id, views, mesh=None):
    path = self.json_dir / f"{object_id}.json"
    if not path.exists():
      return f"(no proposal file {path})"  # handled as malformed: no intents
    return path.read_text(encoding="utf-8", errors="replace")


def make_proposer(cfg: config_lib.ConfigDict | None = None) -> Proposer:
  """The backend named by `cfg.backend`."""
  cfg = cfg or default_config()
  if cfg.backend == "geometric":
    from second_grasp_jax.contact import proposer_geometric
    return proposer_geometric.GeometricProposer(cfg)
  if cfg.backend == "vlm":
    from second_grasp_jax.contact import vlm
    return vlm.VlmProposer(cfg)
  if cfg.backend == "json":
    return JsonProposer(cfg)
  raise ValueError(f"proposals backend must be geometric, vlm or json; got "
                   f"{cfg.backend!r}")


def write_proposals(path: str | pathlib.Path, proposal: Mapping) -> None:
  """Atomic JSON write of one object's cleaned proposal."""
  io.write_json(path, dict(proposal))


def propose_and_segment(record_or_mesh, views: Mapping[str, np.ndarray],
                        cfg: config_lib.ConfigDict | None = None,
                        object_id: str | None = None,
                        proposer: Proposer | None = None,
                        segmenter=None) -> tuple[list[dict], np.ndarray, np.ndarray]:
  """Proposals and their masks for one object: the input of SGCR.

  Args:
    record_or_mesh: an `objects.ObjectRecord` (its mesh is loaded) or a
      trimesh.Trimesh (then pass `object_id`).
    views: the object's `views.npz` arrays.
    cfg: `default_config()` or an override.
    object_id: id used in warnings (defaults to `record.id`).
    proposer, segmenter: reuse built backends across objects (the VLM is big).

  Returns:
    intents: the cleaned intents (K of them, possibly 0), as in `postprocess`.
    masks: (K, I, H, W) bool, M~ = segmenter mask ∩ depth silhouette, empty on
      views where the part is not visible.
    confidences: (K, I) float32 c_i^(k), 0 where not visible.
  """
  from second_grasp_jax.contact import segment
  cfg = cfg or default_config()
  if hasattr(record_or_mesh, "load_mesh"):
    object_id = object_id or record_or_mesh.id
    mesh = record_or_mesh.load_mesh()
  else:
    mesh = record_or_mesh
  object_id = object_id or "?"
  proposer = proposer or make_proposer(cfg)
  segmenter = segmenter or segment.make_segmenter(cfg.segment)
  proposal = proposer.propose(object_id, views, mesh)
  intents = proposal["intents"]
  masks = segmenter.segment_intents(views, intents)
  return intents, masks, confidences_array(intents)
