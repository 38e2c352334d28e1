"""Ray-cast renders: geometry against the mesh, determinism, dataset and CLI."""

import types

import numpy as np
import pytest
import trimesh

from second_grasp_jax import config as config_lib
from second_grasp_jax.contact import camera, render

SIZE = 64


def toy_mug():
  """A cylinder body with a box handle; parts 0 = body, 1 = handle."""
  body = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=24)
  handle = trimesh.creation.box((0.01, 0.02, 0.06))
  handle.apply_translation((0.035, 0.0, 0.0))
  mesh = trimesh.util.concatenate([body, handle])
  face_part = np.r_[np.zeros(len(body.faces)), np.ones(len(handle.faces))]
  return mesh, face_part.astype(np.int32)


@pytest.fixture(scope="module")
def cfg():
  return config_lib.apply_overrides(render.default_config(),
                                    {"width": SIZE, "height": SIZE})


@pytest.fixture(scope="module")
def mug_views(cfg):
  mesh, face_part = toy_mug()
  return mesh, face_part, render.render_views(mesh, face_part, cfg)


def test_shapes_and_dtypes(mug_views):
  _, _, v = mug_views
  assert v["rgb"].shape == (4, SIZE, SIZE, 3) and v["rgb"].dtype == np.uint8
  assert v["depth"].dtype == np.float32 and v["mask"].dtype == bool
  assert v["face_index"].dtype == np.int32 and v["part_id"].dtype == np.int32
  assert v["K"].shape == (4, 3, 3) and v["cam_to_world"].shape == (4, 4, 4)
  np.testing.assert_array_equal(v["mask"], v["depth"] > 0)
  np.testing.assert_array_equal(v["mask"], v["face_index"] >= 0)
  for i in range(4):  # object fills a good part of every view, not touching edges
    assert 0.1 < v["mask"][i].mean() < 0.7
    assert not v["mask"][i][[0, -1]].any() and not v["mask"][i][:, [0, -1]].any()


def test_backprojected_pixels_lie_on_their_faces(mug_views):
  mesh, face_part, v = mug_views
  for i in range(4):
    pts = camera.backproject_np(v["depth"][i], v["K"][i], v["cam_to_world"][i])
    on = v["mask"][i]
    p = pts[on].astype(np.float64)
    closest, dist, _ = trimesh.proximity.closest_point(mesh, p)
    assert np.max(dist) < 1e-4
    # The hit face's plane passes through the point.
    f = v["face_index"][i][on]
    plane = ((p - mesh.triangles_center[f]) * mesh.face_normals[f]).sum(-1)
    assert np.max(np.abs(plane)) < 1e-4
    np.testing.assert_array_equal(v["part_id"][i][on], face_part[f])
    assert np.all(v["part_id"][i][~on] == -1)


def test_handle_visible_from_the_expected_sides(mug_views):
  _, _, v = mug_views
  handle = (v["part_id"] == 1).sum((1, 2))
  # The handle sits at +x: seen from the right, from front/back at the side,
  # hidden from the left behind the body.
  assert handle[3] > handle[0] > 0 and handle[1] > 0 and handle[2] == 0


def test_render_is_deterministic(cfg, mug_views):
  mesh, face_part, v = mug_views
  again = render.render_views(mesh, face_part, cfg)
  for k in render.VIEW_KEYS:
    np.testing.assert_array_equal(again[k], v[k])


def test_background_and_bad_meshes(cfg, mug_views):
  _, _, v = mug_views
  bg = np.asarray(cfg.background, np.uint8)
  assert np.all(v["rgb"][~v["mask"]] == bg)
  assert np.all(v["rgb"][v["mask"]].astype(int).sum(-1) < bg.astype(int).sum())
  with pytest.raises(ValueError, match="face_part"):
    render.render_views(toy_mug()[0], np.zeros(3), cfg)
  with pytest.raises(ValueError, match="no faces"):
    render.render_views(trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), int)),
                        None, cfg)


def _fake_objects(monkeypatch, tmp_path):
  """Installs a fake `objects.load_manifest` with one good and one broken object."""
  from second_grasp_jax import objects as objects_lib
  mesh, face_part = toy_mug()

  def record(oid, broken=False):
    def load_mesh():
      if broken:
        raise OSError("mesh file is corrupt")
      return mesh
    return types.SimpleNamespace(id=oid, load_mesh=load_mesh,
                                 face_part=lambda: face_part, mesh_path=None)

  manifest = types.SimpleNamespace(objects=[record("mug_0"), record("bad_1", True)])
  monkeypatch.setattr(objects_lib, "load_manifest", lambda d: manifest,
                      raising=False)


def test_render_dataset_skips_broken_and_resumes(monkeypatch, tmp_path, cfg,
                                                 capsys):
  _fake_objects(monkeypatch, tmp_path)
  out = tmp_path / "renders"
  path = render.render_dataset(tmp_path, out, cfg)
  from second_grasp_jax import io
  manifest = io.read_json(path)
  assert manifest["rendered"] == ["mug_0"]
  assert [s["id"] for s in manifest["skipped"]] == ["bad_1"]
  assert "bad_1" in capsys.readouterr().err
  views = render.load_views(out / "mug_0")
  assert views["rgb"].shape == (4, SIZE, SIZE, 3)
  for name in camera.VIEW_NAMES:
    for kind in ("rgb", "depth", "mask", "part"):
      assert (out / "mug_0" / f"{name}_{kind}.png").exists()
  stamp = (out / "mug_0" / "views.npz").stat().st_mtime_ns
  manifest = io.read_json(render.render_dataset(tmp_path, out, cfg))
  assert manifest["reused"] == 1
  assert (out / "mug_0" / "views.npz").stat().st_mtime_ns == stamp
  # A different config renders again.
  cfg2 = config_lib.apply_overrides(cfg, {"elevation_deg": 10.0})
  manifest = io.read_json(render.render_dataset(tmp_path, out, cfg2))
  assert manifest["reused"] == 0


def test_cli_render(monkeypatch, tmp_path):
  _fake_objects(monkeypatch, tmp_path)
  from second_grasp_jax import cli
  rc = cli.main(["render", "--objects", str(tmp_path), "--out",
                 str(tmp_path / "r"), "--set", "width=32", "--set", "height=32"])
  assert rc == 0
  assert render.load_views(tmp_path / "r" / "mug_0")["depth"].shape == (4, 32, 32)


def test_reprojection_agrees_with_rendered_depth(mug_views):
  _, _, v = mug_views
  i, j = 0, 3  # front -> right
  rows, cols = np.nonzero(v["mask"][i])
  uv_i = np.stack([cols, rows], -1).astype(np.float32)
  uv_j, z_j, delta, valid = camera.reproject_np(
      uv_i, v["depth"][i], v["K"][i], v["cam_to_world"][i], v["K"][j],
      v["world_to_cam"][j], v["depth"][j])
  pix = np.round(uv_j[valid]).astype(int)
  same_face = (v["face_index"][j][pix[:, 1], pix[:, 0]]
               == v["face_index"][i][rows[valid], cols[valid]])
  assert same_face.sum() > 30  # both views see these points
  d = delta[valid][same_face]
  pixel = 2 * v["depth"][j][v["mask"][j]].mean() / v["K"][j][0, 0]  # ~2 px in metres
  assert np.median(d) < 0.25 * pixel and np.quantile(d, 0.9) < pixel
  # Points hidden in view j (another surface in front) are far from consistent.
  occluded = valid.copy()
  occluded[valid] = ~same_face
  assert np.median(delta[occluded]) > np.median(d)
