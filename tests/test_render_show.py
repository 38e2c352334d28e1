"""Contact-map pictures: visible points are drawn, hidden ones are not."""

import numpy as np
import trimesh

from second_grasp_jax import config as config_lib
from second_grasp_jax import io
from second_grasp_jax.contact import camera, render, show

SIZE = 48


def _views():
  body = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=24)
  handle = trimesh.creation.box((0.01, 0.02, 0.06))
  handle.apply_translation((0.035, 0.0, 0.0))
  mesh = trimesh.util.concatenate([body, handle])
  labels = np.r_[np.zeros(len(body.faces)), np.ones(len(handle.faces))].astype(np.int32)
  cfg = config_lib.apply_overrides(render.default_config(),
                                   {"width": SIZE, "height": SIZE})
  return render.render_views(mesh, labels, cfg)


def _handle_points(views):
  """Handle surface points lifted from the right view (the one that sees it)."""
  pts = camera.backproject_np(views["depth"][3], views["K"][3],
                              views["cam_to_world"][3])
  return pts[views["part_id"][3] == 1]


def test_draw_points_only_where_visible():
  views = _views()
  pts = _handle_points(views)
  scores = np.ones(len(pts))
  cfg = show.default_config()
  for i, visible in ((3, True), (2, False)):  # right sees the handle, left not
    base = show.draw_points(views["rgb"][i], views["depth"][i], views["K"][i],
                            views["world_to_cam"][i], pts[:0], scores[:0], cfg)
    pic = show.draw_points(views["rgb"][i], views["depth"][i], views["K"][i],
                           views["world_to_cam"][i], pts, scores, cfg)
    changed = (pic != base).any(-1)
    if visible:
      handle = views["part_id"][i] == 1
      assert changed[handle].mean() > 0.8
    else:
      assert not changed.any()


def test_show_contacts_writes_one_picture_per_row(tmp_path):
  views = _views()
  renders = tmp_path / "renders" / "mug_0"
  render.write_views(renders, views, "x", write_pngs=False)
  pts = _handle_points(views)[:50]
  n = 64
  row = {"points": np.zeros((n, 3), np.float32), "valid": np.zeros(n, bool),
         "scores": np.zeros(n, np.float32)}
  row["points"][:len(pts)] = pts
  row["valid"][:len(pts)] = True
  row["scores"][:len(pts)] = np.linspace(0, 1, len(pts))
  maps = {k: v[None] for k, v in row.items()}
  maps.update(valid_raw=maps["valid"], scores_raw=maps["scores"],
              object_index=np.zeros(1, np.int32), intent_index=np.zeros(1, np.int32))
  io.write_npz(tmp_path / "contact" / "contact_maps.npz", **maps)
  io.write_json(tmp_path / "contact" / "manifest.json",
                {"rows": [{"object_id": "mug_0", "part": "handle", "intent_index": 0}]})
  written = show.show_contacts(tmp_path, tmp_path / "contact", tmp_path / "show")
  assert [p.name for p in written] == ["mug_0_0_handle.png"]
  from PIL import Image
  img = np.asarray(Image.open(written[0]))
  # Two stages (raw, refined; semantic missing) x 4 views, upsampled x2.
  assert img.shape[0] > 4 * SIZE * 2 and img.shape[1] > 2 * SIZE * 2
