"""Box-prompted part masks M~ = segmenter(I_i, b_i^(k)) ∩ depth silhouette.

Backends (`make_segmenter(cfg.segment)`):
- `grabcut` (default, offline): OpenCV GrabCut on the RGB, initialised from the
  box (outside = background, inside = probable foreground on the silhouette and
  probable background off it), run on a crop around the box. When it degenerates
  (raises, or keeps less than `min_mask_fraction` of box ∩ silhouette) the mask
  falls back to box ∩ silhouette.
- `box`: box ∩ silhouette.
- `sam2`: SAM2's `SAM2ImagePredictor` (optional `sam2` package and a local
  checkpoint; a ready predictor object may be injected instead).
"""

from __future__ import annotations

import abc
from typing import Any, Mapping, Sequence

import numpy as np

from second_grasp_jax.contact import camera
from second_grasp_jax.progress import warn


def box_mask(box: Sequence[float], height: int, width: int) -> np.ndarray:
  """(H, W) bool: pixels (u, v) with x0 <= u < x1 and y0 <= v < y1.

  Box corners count pixel indices, x1/y1 exclusive (so a box of one pixel u is
  [u, v, u + 1, v + 1], as `box_of_mask` returns).
  """
  x0, y0, x1, y1 = box
  u = np.arange(width)
  v = np.arange(height)
  return ((v[:, None] >= y0) & (v[:, None] < y1) & (u[None] >= x0) & (u[None] < x1))


def box_of_mask(mask: np.ndarray) -> list[float] | None:
  """Tight pixel-edge box [x0, y0, x1, y1] of a (H, W) mask (None if empty)."""
  rows = np.flatnonzero(mask.any(1))
  cols = np.flatnonzero(mask.any(0))
  if rows.size == 0:
    return None
  return [float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)]


class Segmenter(abc.ABC):
  """Box -> mask for one view; `segment_intents` does every (intent, view)."""

  name = "base"

  def __init__(self, cfg=None):
    self.cfg = cfg

  @abc.abstractmethod
  def segment(self, rgb: np.ndarray, box: Sequence[float],
              silhouette: np.ndarray) -> np.ndarray:
    """Mask (H, W) bool of the part inside `box` (already ∩ silhouette).

    Args:
      rgb: (H, W, 3) uint8 view.
      box: [x0, y0, x1, y1] pixels.
      silhouette: (H, W) bool, depth > 0.
    """

  def segment_intents(self, views: Mapping[str, np.ndarray],
                      intents: Sequence[Mapping],
                      view_names: Sequence[str] = camera.VIEW_NAMES) -> np.ndarray:
    """(K, I, H, W) bool masks M~ for cleaned intents (empty where not visible)."""
    rgb = np.asarray(views["rgb"])
    silhouette = np.asarray(views["depth"]) > 0
    n_views, H, W = silhouette.shape
    out = np.zeros((len(intents), n_views, H, W), bool)
    for k, intent in enumerate(intents):
      for i, view in enumerate(view_names):
        box = intent.get("boxes", {}).get(view)
        if box is None:
          continue
        out[k, i] = self.segment(rgb[i], box, silhouette[i]) & silhouette[i]
    return out


class BoxSegmenter(Segmenter):
  """Box ∩ silhouette (the fallback, and an ablation)."""

  name = "box"

  def segment(self, rgb, box, silhouette):
    return box_mask(box, *silhouette.shape) & silhouette


class GrabCutSegmenter(Segmenter):
  """OpenCV GrabCut initialised from the box, ∩ silhouette, with a fallback."""

  name = "grabcut"

  def __init__(self, cfg=None, iters: int = 3, min_mask_fraction: float = 0.05,
               crop_margin: int = 8):
    super().__init__(cfg)
    self.iters = int(getattr(cfg, "grabcut_iters", iters))
    self.min_mask_fraction = float(getattr(cfg, "min_mask_fraction",
                                           min_mask_fraction))
    self.crop_margin = crop_margin
    self.fallbacks = 0  # how often GrabCut degenerated (for the benchmark)

  def segment(self, rgb, box, silhouette):
    import cv2
    H, W = silhouette.shape
    inside = box_mask(box, H, W)
    prior = inside & silhouette
    if prior.sum() < 4:
      return prior
    # Crop around the box so GrabCut sees some certain background around it.
    x0, y0, x1, y1 = (int(np.floor(box[0])), int(np.floor(box[1])),
                      int(np.ceil(box[2])), int(np.ceil(box[3])))
    m = self.crop_margin
    cx0, cy0, cx1, cy1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, W), min(y1 + m, H)
    crop = np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1, ::-1])  # BGR
    init = np.full(crop.shape[:2], cv2.GC_BGD, np.uint8)
    c_inside = inside[cy0:cy1, cx0:cx1]
    c_sil = silhouette[cy0:cy1, cx0:cx1]
    init[c_inside & ~c_sil] = cv2.GC_PR_BGD
    init[c_inside & c_sil] = cv2.GC_PR_FGD
    try:
      if not (init == cv2.GC_BGD).any() and not (init == cv2.GC_PR_BGD).any():
        raise ValueError("no background samples")
      bgd = np.zeros((1, 65), np.float64)
      fgd = np.zeros((1, 65), np.float64)
      cv2.grabCut(crop, init, None, bgd, fgd, self.iters, cv2.GC_INIT_WITH_MASK)
      fg = (init == cv2.GC_FGD) | (init == cv2.GC_PR_FGD)
      mask = np.zeros((H, W), bool)
      mask[cy0:cy1, cx0:cx1] = fg
      mask &= prior
    except (cv2.error, ValueError):
      mask = np.zeros((H, W), bool)
    if mask.sum() < self.min_mask_fraction * prior.sum():
      self.fallbacks += 1
      return prior
    return mask


class Sam2Segmenter(Segmenter):
  """SAM2 (`sam2.sam2_image_predictor.SAM2ImagePredictor`), box-prompted.

  Either pass `predictor` (anything with `set_image(rgb)` and
  `predict(box=..., multimask_output=False) -> (masks, scores, logits)`), or set
  `cfg.sam2_checkpoint` + `cfg.sam2_config` (local files; nothing is downloaded).
  """

  name = "sam2"

  def __init__(self, cfg=None, predictor: Any = None):
    super().__init__(cfg)
    self.predictor = predictor if predictor is not None else self._build(cfg)
    self._image_id = None

  @staticmethod
  def _build(cfg):
    checkpoint = getattr(cfg, "sam2_checkpoint", "")
    model_cfg = getattr(cfg, "sam2_config", "")
    if not checkpoint or not model_cfg:
      raise ValueError("sam2 segmenter needs segment.sam2_checkpoint (a local "
                       ".pt file) and segment.sam2_config (e.g. "
                       "configs/sam2.1/sam2.1_hiera_t.yaml)")
    try:
      from sam2.build_sam import build_sam2
      from sam2.sam2_image_predictor import SAM2ImagePredictor
    except ImportError as e:
      raise ValueError("sam2 segmenter needs the optional package: pip install "
                       f"sam2==1.1.0 ({e})") from None
    import os
    if not os.path.exists(checkpoint):
      raise ValueError(f"sam2 checkpoint {checkpoint!r} does not exist "
                       "(weights are never downloaded at run time)")
    model = build_sam2(model_cfg, checkpoint, device=getattr(cfg, "device", "cpu"))
    return SAM2ImagePredictor(model)

  def segment(self, rgb, box, silhouette):
    key = (id(rgb), rgb.shape, int(rgb[::17, ::13].sum()))
    if key != self._image_id:  # image embedding once per view
      self.predictor.set_image(np.ascontiguousarray(rgb))
      self._image_id = key
    masks, scores, _ = self.predictor.predict(
        box=np.asarray(box, np.float32), multimask_output=False)
    masks = np.asarray(masks)
    if masks.ndim == 4:  # (B, C, H, W) for batched boxes
      masks = masks[0]
    best = int(np.argmax(np.asarray(scores).reshape(-1))) if masks.shape[0] > 1 else 0
    return (masks[best] > 0.5 if masks.dtype != bool else masks[best]) & silhouette


def make_segmenter(cfg=None, predictor: Any = None) -> Segmenter:
  """The backend named by `cfg.backend` (grabcut | box | sam2)."""
  backend = getattr(cfg, "backend", "grabcut") if cfg is not None else "grabcut"
  if backend == "grabcut":
    return GrabCutSegmenter(cfg)
  if backend == "box":
    return BoxSegmenter(cfg)
  if backend == "sam2":
    return Sam2Segmenter(cfg, predictor)
  raise ValueError(f"segment backend must be grabcut, box or sam2; got {backend!r}")
