"""Multi-view renders of an object by CPU ray casting (trimesh + Embree).

One primary ray per pixel through the pixel centre, first hit only, so the output
is deterministic. Per view: a shaded RGB a VLM can read (Lambertian key + fill
light and ambient, on a light background, in a part-agnostic colour), the camera
z depth (0 on background), the object mask, the face index hit by each pixel and
the ground-truth part id (evaluation only: nothing downstream of the renders may
use it to make proposals).

Outputs per object (`renders/<object_id>/`): `views.npz` with the arrays of
docs/architecture.md (stage 2) and PNGs `<view>_{rgb,depth,mask,part}.png`;
`renders/manifest.json` lists the rendered and the skipped objects.
"""

from __future__ import annotations

import colorsys
import hashlib
import pathlib
import time
from typing import Any, Mapping

import numpy as np
import trimesh

from second_grasp_jax import config as config_lib
from second_grasp_jax import io
from second_grasp_jax.contact import camera
from second_grasp_jax.progress import progress, warn

VIEWS_FILE = "views.npz"
VIEW_KEYS = ("rgb", "depth", "mask", "face_index", "part_id", "K", "world_to_cam",
             "cam_to_world")


def default_config() -> config_lib.ConfigDict:
  """Render settings (the cpu-smoke preset may lower the resolution to 128)."""
  return config_lib.locked({
      "width": 256,
      "height": 256,
      "fov_deg": 40.0,
      "elevation_deg": 20.0,
      "margin": 1.1,
      # "neutral": one grey-blue for every object; "per_object": a hue hashed
      # from the object id. Never per part (the proposer must not see labels).
      "color": "neutral",
      "background": (235, 235, 235),
      "ambient": 0.3,
      "write_png": True,
  })


def _intersector(mesh: trimesh.Trimesh):
  try:
    from trimesh.ray import ray_pyembree
    return ray_pyembree.RayMeshIntersector(mesh)
  except Exception:  # embreex missing: trimesh's pure-Python fallback (slow)
    from trimesh.ray import ray_triangle
    return ray_triangle.RayMeshIntersector(mesh)


def object_color(object_id: str | None, mode: str) -> np.ndarray:
  """Base albedo (3,) in [0, 1]: neutral, or a hue hashed from the object id."""
  if mode == "neutral" or object_id is None:
    return np.array([0.70, 0.74, 0.80])
  if mode != "per_object":
    raise ValueError(f"render color must be 'neutral' or 'per_object', got {mode!r}")
  h = int(hashlib.sha256(object_id.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
  return np.array(colorsys.hsv_to_rgb(h, 0.45, 0.85))


def _check_mesh(mesh: trimesh.Trimesh, face_part: np.ndarray | None) -> None:
  if not isinstance(mesh, trimesh.Trimesh):
    raise ValueError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
  if len(mesh.faces) == 0:
    raise ValueError("mesh has no faces")
  if not np.all(np.isfinite(mesh.vertices)):
    raise ValueError("mesh has non-finite vertices")
  if face_part is not None and np.shape(face_part) != (len(mesh.faces),):
    raise ValueError(f"face_part must have shape ({len(mesh.faces)},), got "
                     f"{np.shape(face_part)}")


def render_views(mesh: trimesh.Trimesh, face_part: np.ndarray | None = None,
                 cfg: config_lib.ConfigDict | None = None,
                 object_id: str | None = None) -> dict[str, np.ndarray]:
  """Renders the four fixed views of a mesh.

  Args:
    mesh: the object (object frame, metres).
    face_part: (F,) int part label per face (ground truth, only copied into
      `part_id`); None gives -1 everywhere.
    cfg: `default_config()` or an override of it.
    object_id: used only for the per-object colour.

  Returns:
    dict with `rgb (I, H, W, 3) uint8`, `depth (I, H, W) float32`,
    `mask (I, H, W) bool`, `face_index (I, H, W) int32` (-1 background),
    `part_id (I, H, W) int32`, `K (I, 3, 3)`, `world_to_cam (I, 4, 4)`,
    `cam_to_world (I, 4, 4)` (float32), I = 4 in `camera.VIEW_NAMES` order.
  """
  cfg = cfg or default_config()
  _check_mesh(mesh, face_part)
  cams = camera.views_for_mesh(mesh, cfg.width, cfg.height, cfg.fov_deg,
                               cfg.elevation_deg, cfg.margin)
  H, W = cams.height, cams.width
  n_views = len(camera.VIEW_NAMES)
  intersector = _intersector(mesh)
  albedo = object_color(object_id, cfg.color)
  background = np.asarray(cfg.background, np.float64) / 255.0
  face_normals = np.asarray(mesh.face_normals, np.float64)
  vertex0 = np.asarray(mesh.triangles[:, 0], np.float64)
  part_lut = (np.asarray(face_part, np.int32) if face_part is not None
              else np.full(len(mesh.faces), -1, np.int32))

  v, u = np.mgrid[0:H, 0:W]
  # Every view shares the intrinsics: unit ray directions in the camera frame
  # once, rotated per view (rotations keep them unit).
  K = cams.K[0].astype(np.float64)
  rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1],
                       np.ones((H, W))], -1).reshape(-1, 3)
  rays_cam /= np.linalg.norm(rays_cam, axis=1, keepdims=True)
  out = {k: [] for k in ("rgb", "depth", "mask", "face_index", "part_id")}
  for i in range(n_views):
    c2w = cams.cam_to_world[i].astype(np.float64)
    # einsum, not @: small BLAS products oversubscribe threads on a busy CPU.
    directions = np.einsum("nj,ij->ni", rays_cam, c2w[:3, :3])
    origins = np.broadcast_to(c2w[:3, 3], directions.shape)
    # First hit per ray (Embree), then the exact distance along the ray to the
    # hit face's plane, from which the camera z follows.
    face_index = np.asarray(intersector.intersects_first(origins, directions),
                            np.int64)
    hit_rays = np.flatnonzero(face_index >= 0)
    f = face_index[hit_rays]
    n_f = face_normals[f]
    t_hit = (((vertex0[f] - c2w[:3, 3]) * n_f).sum(1)
             / np.where(np.abs((directions[hit_rays] * n_f).sum(1)) > 1e-12,
                        (directions[hit_rays] * n_f).sum(1), 1e-12))
    depth = np.zeros(H * W, np.float64)
    depth[hit_rays] = t_hit * np.einsum("nj,j->n", directions[hit_rays], c2w[:3, 2])
    face_index = face_index.astype(np.int32)
    hit = (face_index >= 0) & (depth > 0)
    face_index[~hit] = -1
    depth[~hit] = 0.0

    # Shading: two directional lights fixed to the camera (key from the upper
    # left, fill from the right) and ambient; two-sided normals.
    rgb = np.broadcast_to(background, (H * W, 3)).copy()
    n = face_normals[face_index[hit]]
    view_dir = -directions[hit]
    n = np.where(((n * view_dir).sum(1) < 0)[:, None], -n, n)
    key = c2w[:3, :3] @ _unit([-0.5, -0.7, -0.6])
    fill = c2w[:3, :3] @ _unit([0.7, -0.2, -0.7])
    shade = (cfg.ambient + (1 - cfg.ambient) *
             (0.85 * np.clip(np.einsum("nj,j->n", n, key), 0, None)
              + 0.35 * np.clip(np.einsum("nj,j->n", n, fill), 0, None)))
    rgb[hit] = np.clip(albedo[None] * shade[:, None], 0, 1)
    out["rgb"].append(np.round(rgb.reshape(H, W, 3) * 255).astype(np.uint8))
    out["depth"].append(depth.reshape(H, W).astype(np.float32))
    out["mask"].append(hit.reshape(H, W))
    out["face_index"].append(face_index.reshape(H, W))
    out["part_id"].append(np.where(hit, part_lut[np.maximum(face_index, 0)],
                                   -1).reshape(H, W).astype(np.int32))
  arrays = {k: np.stack(val) for k, val in out.items()}
  arrays.update(K=cams.K, world_to_cam=cams.world_to_cam,
                cam_to_world=cams.cam_to_world)
  return arrays


def _unit(x) -> np.ndarray:
  x = np.asarray(x, np.float64)
  return x / np.linalg.norm(x)


# ---------------------------------------------------------------------------
# Pictures.

_PART_PALETTE = np.array([
    [228, 26, 28], [55, 126, 184], [77, 175, 74], [152, 78, 163], [255, 127, 0],
    [255, 255, 51], [166, 86, 40], [247, 129, 191], [153, 153, 153],
    [102, 194, 165]], np.uint8)


def depth_picture(depth: np.ndarray) -> np.ndarray:
  """(H, W) depth -> (H, W, 3) uint8: near bright, far dark, background black."""
  on = depth > 0
  img = np.zeros(depth.shape + (3,), np.uint8)
  if on.any():
    lo, hi = depth[on].min(), depth[on].max()
    t = 1.0 - (depth - lo) / max(hi - lo, 1e-9)
    g = np.round(55 + 200 * np.clip(t, 0, 1)).astype(np.uint8)
    img[on] = np.stack([g, g, g], -1)[on]
  return img


def part_picture(part_id: np.ndarray) -> np.ndarray:
  """(H, W) part ids -> (H, W, 3) uint8 palette; background white, -1 grey."""
  img = np.full(part_id.shape + (3,), 255, np.uint8)
  labelled = part_id >= 0
  img[labelled] = _PART_PALETTE[part_id[labelled] % len(_PART_PALETTE)]
  img[part_id == -1] = 255
  return img


def write_png(path: pathlib.Path, image: np.ndarray) -> None:
  """Atomic PNG write of (H, W) or (H, W, 3) uint8/bool."""
  from PIL import Image
  img = np.asarray(image)
  if img.dtype == bool:
    img = img.astype(np.uint8) * 255
  with io.atomic_path(path, suffix=".png") as tmp:
    Image.fromarray(img).save(tmp, format="PNG")


def write_views(out_dir: pathlib.Path, arrays: Mapping[str, np.ndarray],
                fingerprint: str, write_pngs: bool = True) -> None:
  """Writes `views.npz` (last, so its presence means the object is done) + PNGs."""
  out_dir = pathlib.Path(out_dir)
  if write_pngs:
    for i, name in enumerate(camera.VIEW_NAMES):
      write_png(out_dir / f"{name}_rgb.png", arrays["rgb"][i])
      write_png(out_dir / f"{name}_depth.png", depth_picture(arrays["depth"][i]))
      write_png(out_dir / f"{name}_mask.png", arrays["mask"][i])
      write_png(out_dir / f"{name}_part.png", part_picture(arrays["part_id"][i]))
  io.write_npz(out_dir / VIEWS_FILE, fingerprint=np.array(fingerprint),
               **{k: arrays[k] for k in VIEW_KEYS})


def load_views(path: pathlib.Path | str) -> dict[str, np.ndarray]:
  """Reads `views.npz` (a file or its object folder)."""
  path = pathlib.Path(path)
  if path.is_dir():
    path = path / VIEWS_FILE
  return io.read_npz(path)


# ---------------------------------------------------------------------------
# Dataset.


def _fingerprint(cfg: config_lib.ConfigDict, mesh_digest: str) -> str:
  return io.tree_fingerprint(cfg.to_dict(), mesh_digest, "render-v1")


def _is_done(obj_dir: pathlib.Path, fingerprint: str) -> bool:
  path = obj_dir / VIEWS_FILE
  if not path.exists():
    return False
  try:
    with np.load(path, allow_pickle=False) as z:
      return "fingerprint" in z.files and str(z["fingerprint"]) == fingerprint
  except Exception:  # unreadable file: render again
    return False


def _mesh_digest(record: Any) -> str:
  """What the render depends on: the mesh and face_part hashes of the record."""
  hashes = getattr(record, "hashes", None) or {}
  if hashes.get("mesh"):
    return f"{hashes['mesh']}:{hashes.get('face_part', '')}"
  if hasattr(record, "path"):
    try:
      return io.file_sha256(record.path("mesh"))
    except (OSError, TypeError, ValueError):
      pass
  return str(getattr(record, "id", ""))


def render_dataset(objects_dir: str | pathlib.Path, out_dir: str | pathlib.Path,
                   cfg: config_lib.ConfigDict | None = None,
                   object_ids: list[str] | None = None) -> pathlib.Path:
  """Renders every object of an objects folder (resumable, atomic).

  Args:
    objects_dir: a folder with the objects `manifest.json`.
    out_dir: receives `<object_id>/views.npz`, PNGs and `manifest.json`.
    cfg: `default_config()` or an override of it.
    object_ids: optional subset.

  Returns:
    The path of `out_dir/manifest.json`, listing `rendered` and `skipped`
    (object id + reason). An object already rendered with the same config and
    mesh is not rendered again; one broken object is skipped with a warning.
  """
  from second_grasp_jax import objects as objects_lib
  cfg = cfg or default_config()
  out_dir = pathlib.Path(out_dir)
  records = objects_lib.load_manifest(objects_dir).objects
  if object_ids is not None:
    wanted = set(object_ids)
    records = [r for r in records if r.id in wanted]
  rendered, skipped, reused = [], [], 0
  t0 = time.perf_counter()
  for record in progress(records, desc="render", unit="obj"):
    obj_dir = out_dir / record.id
    try:
      fingerprint = _fingerprint(cfg, _mesh_digest(record))
      if _is_done(obj_dir, fingerprint):
        rendered.append(record.id)
        reused += 1
        continue
      mesh = record.load_mesh()
      face_part = record.face_part()
      arrays = render_views(mesh, face_part, cfg, object_id=record.id)
      if not arrays["mask"].any():
        raise ValueError("object is not visible in any view")
      write_views(obj_dir, arrays, fingerprint, cfg.write_png)
      rendered.append(record.id)
    except Exception as e:  # one bad object never kills the batch
      warn(f"render: skipping object {record.id!r}: {type(e).__name__}: {e}")
      skipped.append({"id": record.id, "reason": f"{type(e).__name__}: {e}"})
  manifest = {"views": list(camera.VIEW_NAMES), "config": cfg.to_dict(),
              "rendered": rendered, "skipped": skipped,
              "seconds": time.perf_counter() - t0, "reused": reused}
  path = out_dir / "manifest.json"
  io.write_json(path, manifest)
  if skipped:
    warn(f"render: {len(skipped)} object(s) skipped: "
         + ", ".join(s["id"] for s in skipped))
  return path
