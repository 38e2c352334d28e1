"""Precomputed contact maps (shapes, resume, skipping) and the quality metrics."""

import json
import pathlib

import numpy as np
import pytest
import trimesh

from second_grasp_jax import io, objects
from second_grasp_jax.contact import camera, maps, quality, render, segment


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
  root = tmp_path_factory.mktemp("maps")
  objects.make_dataset(root / "objects", 1, categories=["mug", "box", "hammer"],
                       config_overrides={"collision.method": "hull"})
  rcfg = render.default_config()
  rcfg.width = rcfg.height = 32
  rcfg.write_png = False
  render.render_dataset(root / "objects", root / "renders", rcfg)
  # Proposals: oracle boxes of the ground-truth parts for the mug and the hammer, a
  # malformed answer for the box (it must be skipped, not kill the batch).
  (root / "json").mkdir()
  for record in objects.load_manifest(root / "objects").objects:
    if record.id.startswith("box"):
      (root / "json" / f"{record.id}.json").write_text("{not json")
      continue
    views = render.load_views(root / "renders" / record.id)
    intents = []
    for p, name in enumerate(record.part_names):
      boxes = {}
      for i, view in enumerate(camera.VIEW_NAMES):
        box = segment.box_of_mask(views["part_id"][i] == p)
        if box:
          boxes[view] = box
      if boxes:
        intents.append({"part": name, "description": f"the {name}",
                        "confidence": 0.9, "boxes": boxes})
    io.write_json(root / "json" / f"{record.id}.json", {"intents": intents})
  cfg = maps.default_config()
  cfg.proposals.backend = "json"
  cfg.proposals.json_dir = str(root / "json")
  cfg.proposals.segment.backend = "box"
  cfg.proposals.min_intents = 1
  cfg.sgcr.num_points = 64
  cfg.sgcr.grid_resolution = 20
  cfg.sgcr.grid_margin_voxels = 2
  path = maps.build_contact_maps(root / "objects", root / "renders", root / "contact",
                                 cfg)
  return root, cfg, path


def test_contact_maps_shapes_and_manifest(run_dir):
  root, cfg, path = run_dir
  data = maps.load_contact_maps(path)
  manifest = io.read_json(root / "contact" / "manifest.json")
  records = objects.load_manifest(root / "objects").objects
  m = len(manifest["rows"])
  expected = sum(len(r.part_names) for r in records if not r.id.startswith("box"))
  assert 0 < m <= expected
  n = cfg.sgcr.num_points
  shapes = {"points": (m, n, 3), "normals": (m, n, 3), "scores": (m, n),
            "valid": (m, n), "valid_raw": (m, n), "valid_semantic": (m, n),
            "scores_raw": (m, n), "scores_semantic": (m, n), "seed": (m, n),
            "face": (m, n), "view": (m, n), "object_index": (m,), "intent_index": (m,)}
  for key, shape in shapes.items():
    assert data[key].shape == shape, key
  assert data["valid"].dtype == bool and data["points"].dtype == np.float32
  assert data["object_index"].dtype == np.int32
  # Stages nest: final and semantic sets are subsets of the raw lifted points.
  assert not (data["valid"] & ~data["valid_raw"]).any()
  assert not (data["valid_semantic"] & ~data["valid_raw"]).any()
  assert np.all(data["scores"][~data["valid"]] == 0)
  assert np.all((data["face"] >= 0) == data["valid_raw"])
  # Normals of valid points are unit length.
  nrm = np.linalg.norm(data["normals"][data["valid_raw"]], axis=-1)
  np.testing.assert_allclose(nrm, 1.0, atol=1e-4)
  for row, meta in enumerate(manifest["rows"]):
    record = records[data["object_index"][row]]
    assert record.id == meta["object_id"]
    assert meta["part"] in record.part_names and meta["confidence"] == pytest.approx(0.9)
  # Points lie on the mesh they were lifted from.
  row = 0
  mesh = records[data["object_index"][row]].load_mesh()
  pts = data["points"][row][data["valid_raw"][row]]
  assert np.abs(trimesh.proximity.signed_distance(mesh, pts)).max() < 1e-3
  # The malformed proposal is skipped and listed.
  assert [s["id"] for s in manifest["skipped"]] == [r.id for r in records
                                                    if r.id.startswith("box")]


def test_contact_maps_resume_skips_done_objects(run_dir):
  root, cfg, path = run_dir
  done = sorted((root / "contact" / "objects").glob("*.npz"))
  assert done
  stamps = [p.stat().st_mtime_ns for p in done]
  before = maps.load_contact_maps(path)
  maps.build_contact_maps(root / "objects", root / "renders", root / "contact", cfg)
  assert [p.stat().st_mtime_ns for p in done] == stamps
  manifest = io.read_json(root / "contact" / "manifest.json")
  assert manifest["reused"] == len(done)
  after = maps.load_contact_maps(path)
  for key in before:
    np.testing.assert_array_equal(before[key], after[key], err_msg=key)


def test_contact_maps_name_the_cause_when_every_object_fails(run_dir, tmp_path):
  # A renders folder without its views (one trimmed for transfer) used to give
  # an empty map and an IndexError in the IK stage.
  root, cfg, _ = run_dir
  (tmp_path / "renders").mkdir()
  with pytest.raises(RuntimeError, match=r"all 3 objects .* no render at"):
    maps.build_contact_maps(root / "objects", tmp_path / "renders",
                            tmp_path / "contact", cfg)
  assert not (tmp_path / "contact" / maps.MAPS_FILE).exists()


def test_a_backend_that_cannot_be_built_stops_at_the_first_object(run_dir, tmp_path):
  # Missing weights (here: a json proposer without its folder) are the same for
  # every object: one clear error, not a retry and a warning per object.
  root, cfg, _ = run_dir
  bad = maps.config_lib.from_dict(cfg.to_dict())
  bad.proposals.json_dir = ""
  with pytest.raises(maps.BackendError, match=r"backend 'json' .*json_dir") as e:
    maps.build_contact_maps(root / "objects", root / "renders", tmp_path / "c", bad)
  assert e.value.user_facing


def test_quality_on_oracle_proposals(run_dir):
  root, _, _ = run_dir
  result = quality.evaluate(root / "objects", root / "contact")
  assert result["match_rules"].get("name", 0) == result["rows_total"]
  for stage in ("raw", "semantic", "sgcr"):
    s = result["summary"][stage]
    assert 0 <= s["precision"] <= 1 and 0 <= s["iou"] <= 1 and s["components"] >= 1
  # Oracle boxes cut from the ground truth: most raw points are on the part.
  assert result["summary"]["raw"]["precision"] > 0.6


def test_match_part_rules():
  face_part = np.array([0, 0, 1, 1, 1, -1])
  assert quality.match_part("Handle", ["body", "handle"], np.array([0, 1]), face_part) \
      == (1, "name")
  assert quality.match_part("grip", ["body", "handle"], np.array([0, 2, 3, 4, 5]),
                            face_part) == (1, "overlap")
  assert quality.match_part("Handle", ["body", "handle"], np.array([0, 1, 2]),
                            face_part, "overlap") == (0, "overlap")
  assert quality.match_part("grip", ["body"], np.array([5, -1]), face_part) == (-1, "none")
  with pytest.raises(ValueError, match="match rule"):
    quality.match_part("grip", ["body"], np.array([0]), face_part, "closest")


def test_components_and_iou():
  rng = np.random.default_rng(0)
  a = rng.normal(0, 0.002, (50, 3))
  b = rng.normal(0.1, 0.002, (30, 3))
  assert quality.count_components(np.concatenate([a, b]), 0.02) == 2
  assert quality.count_components(np.zeros((0, 3)), 0.02) == 0
  mesh = trimesh.creation.box((0.1, 0.1, 0.1))
  face_part = (mesh.triangles_center[:, 2] > 0.049).astype(np.int32)  # the top face
  sampling = quality.SurfaceSampling(mesh, face_part, 5000, 0)
  top = sampling.points[sampling.labels == 1]
  # Predictions are the samples within `radius` of a point, so a little spills
  # over the top face's edges onto the sides.
  assert 0.9 < sampling.iou(top, 1, 0.001) <= 1.0
  assert sampling.iou(top[:, :] - [0, 0, 0.2], 1, 0.005) == 0.0
  half = top[top[:, 0] > 0]
  assert 0.4 < sampling.iou(half, 1, 0.002) < 0.6
