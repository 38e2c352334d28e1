"""Pictures of contact maps: the paper's SGCR figure, per (object, intent).

Each picture is a grid: one row per view, columns raw (lifted proposal masks,
scored by the calibrated confidence S0), semantic (after cross-view refinement,
S_norm) and refined (after the local-convexity geometric stage, the final map).
The contact points are projected into the rendered RGB views with the camera
functions, depth-tested against the view's depth map (so only points the camera
sees are drawn) and coloured by score (heat map) over a faded render.
"""

from __future__ import annotations

import pathlib
import re
from typing import Mapping, Sequence

import numpy as np

from second_grasp_jax import config as config_lib
from second_grasp_jax import io
from second_grasp_jax.contact import camera
from second_grasp_jax.progress import progress, warn

# (title, valid key, score key) in contact_maps.npz.
STAGES = (("raw", "valid_raw", "scores_raw"),
          ("semantic", "valid_semantic", "scores_semantic"),
          ("refined", "valid", "scores"))


def default_config() -> config_lib.ConfigDict:
  return config_lib.locked({
      "point_radius": 1,          # splat half size in pixels
      "depth_tolerance": 0.03,    # relative to the pixel's depth
      "fade": 0.55,               # how much the render is faded toward white
      "colormap": "inferno",
      "scale": 2,                 # upsampling of each panel
  })


def _colormap(name: str):
  import matplotlib
  return matplotlib.colormaps[name]


def draw_points(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray,
                world_to_cam: np.ndarray, points: np.ndarray, scores: np.ndarray,
                cfg: config_lib.ConfigDict | None = None) -> np.ndarray:
  """Heat-map splats of visible points over a faded render.

  Args:
    rgb: (H, W, 3) uint8; depth: (H, W) camera z (0 background).
    K: (3, 3); world_to_cam: (4, 4).
    points: (N, 3) object frame; scores: (N,) in [0, 1].

  Returns:
    (H, W, 3) uint8 picture.
  """
  cfg = cfg or default_config()
  H, W = depth.shape
  img = rgb.astype(np.float64) * (1 - cfg.fade) + 255.0 * cfg.fade
  if len(points):
    uv, z = camera.project_np(np.asarray(points, np.float64), K, world_to_cam)
    d, inside = camera.sample_depth_np(depth, uv)
    seen = inside & (z > 0) & (d > 0) & (np.abs(d - z) < cfg.depth_tolerance * d)
    colors = _colormap(cfg.colormap)(np.clip(scores[seen], 0, 1) * 0.85 + 0.15)[:, :3]
    pix = np.round(uv[seen]).astype(int)
    order = np.argsort(scores[seen])  # high scores drawn last, on top
    r = int(cfg.point_radius)
    for (u, v), c in zip(pix[order], colors[order] * 255):
      img[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1] = c
  return np.clip(np.round(img), 0, 255).astype(np.uint8)


def contact_figure(views: Mapping[str, np.ndarray], row: Mapping[str, np.ndarray],
                   title: str = "", cfg: config_lib.ConfigDict | None = None,
                   stages: Sequence[tuple[str, str, str]] = STAGES) -> np.ndarray:
  """(rows = views) x (columns = stages) picture of one contact map row.

  Args:
    views: the object's `views.npz` arrays.
    row: one row of `contact_maps.npz`: `points (N, 3)` and the valid/score keys
      of `stages` (missing stages are left out).
    title: text drawn at the top.
  """
  from PIL import Image, ImageDraw
  cfg = cfg or default_config()
  stages = [s for s in stages if s[1] in row and s[2] in row]
  n_views = len(views["depth"])
  H, W = views["depth"].shape[1:]
  s = int(cfg.scale)
  panels = []
  for i in range(n_views):
    line = []
    for _, valid_key, score_key in stages:
      valid = np.asarray(row[valid_key], bool)
      scores = np.asarray(row[score_key], np.float64)[valid]
      peak = scores.max() if scores.size and scores.max() > 0 else 1.0
      pic = draw_points(views["rgb"][i], views["depth"][i], views["K"][i],
                        views["world_to_cam"][i], np.asarray(row["points"])[valid],
                        scores / peak, cfg)
      line.append(np.kron(pic, np.ones((s, s, 1), np.uint8)))
    panels.append(np.concatenate(line, 1))
  grid = np.concatenate(panels, 0)
  header = 32
  canvas = Image.new("RGB", (grid.shape[1] + 60, grid.shape[0] + header), "white")
  canvas.paste(Image.fromarray(grid), (60, header))
  draw = ImageDraw.Draw(canvas)
  for j, (name, _, _) in enumerate(stages):
    draw.text((60 + j * W * s + 4, 17), name, fill="black")
  for i, view in enumerate(camera.VIEW_NAMES[:n_views]):
    draw.text((4, header + i * H * s + H * s // 2), view, fill="black")
  if title:
    draw.text((4, 2), title[:120], fill="black")
  return np.asarray(canvas)


def _safe(name: str) -> str:
  return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_") or "part"


def show_contacts(objects_dir, maps_dir, out_dir,
                  cfg: config_lib.ConfigDict | None = None,
                  renders_dir=None) -> list[pathlib.Path]:
  """Writes `<out>/<object_id>_<k>_<part>.png` for every contact-map row.

  Args:
    objects_dir: the objects folder (used for nothing but naming checks).
    maps_dir: the folder with `contact_maps.npz` and `manifest.json`.
    out_dir: where the PNGs go.
    renders_dir: the renders folder (default `<maps_dir>/../renders`).

  Returns:
    The written paths; a row whose renders are missing is skipped with a warning.
  """
  from second_grasp_jax.contact import render
  cfg = cfg or default_config()
  maps_dir, out_dir = pathlib.Path(maps_dir), pathlib.Path(out_dir)
  renders_dir = pathlib.Path(renders_dir) if renders_dir else maps_dir.parent / "renders"
  maps = io.read_npz(maps_dir / "contact_maps.npz")
  rows = io.read_json(maps_dir / "manifest.json")["rows"]
  if len(rows) != len(maps["object_index"]):
    raise ValueError(f"{maps_dir}: manifest has {len(rows)} rows but "
                     f"contact_maps.npz has {len(maps['object_index'])}")
  written, skipped, cache = [], [], {}
  for m, meta in progress(list(enumerate(rows)), desc="show contacts", unit="map"):
    oid = meta["object_id"]
    try:
      if oid not in cache:
        cache.clear()  # one object's views at a time
        cache[oid] = render.load_views(renders_dir / oid)
      row = {k: v[m] for k, v in maps.items() if v.ndim >= 2 and len(v) == len(rows)}
      title = f"{oid}: {meta['part']}"
      pic = contact_figure(cache[oid], row, title, cfg)
      path = out_dir / f"{oid}_{meta.get('intent_index', m)}_{_safe(meta['part'])}.png"
      render.write_png(path, pic)
      written.append(path)
    except Exception as e:  # a missing render never stops the others
      warn(f"show-contacts: skipping {oid!r} row {m}: {type(e).__name__}: {e}")
      skipped.append(oid)
  return written
