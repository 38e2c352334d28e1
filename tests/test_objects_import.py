"""User meshes: loaders round-trip, bad meshes are repaired or rejected by name."""

import json
import re
import pathlib

import numpy as np
import pytest
import trimesh

from second_grasp_jax.objects import dataset, meshio
from second_grasp_jax.objects.meshio import MeshError

FAST = {"collision.method": "hull"}


def _box(extents=(2.0, 1.0, 0.5), offset=(3.0, -1.0, 2.0)):
  m = trimesh.creation.box(extents=extents)
  m.apply_translation(offset)
  return m


def _imports_cfg(**overrides):
  cfg = dataset.default_config()
  return dataset.apply_overrides(cfg, {f"imports.{k}": v for k, v in overrides.items()}).imports


def _obj_text(vertices, faces):
  lines = [f"v {x} {y} {z}" for x, y, z in vertices]
  lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
  return "\n".join(lines) + "\n"


@pytest.mark.parametrize("suffix", ["obj", "stl", "ply", "glb"])
def test_loader_round_trip_and_normalisation(tmp_path, suffix):
  box = _box()
  path = tmp_path / f"box.{suffix}"
  if suffix == "glb":  # a scene of two boxes with node transforms: concatenated
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="a",
                       transform=trimesh.transformations.translation_matrix([0, 0, 0]))
    scene.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="b",
                       transform=trimesh.transformations.translation_matrix([3, 0, 0]))
    scene.export(path)
    raw = meshio.load_mesh_file(path)
    np.testing.assert_allclose(raw.bounds, [[-0.5, -0.5, -0.5], [3.5, 0.5, 0.5]], atol=1e-6)
    assert len(raw.faces) == 24
    return
  box.export(path)
  raw = meshio.load_mesh_file(path)
  np.testing.assert_allclose(raw.bounds, box.bounds, atol=1e-6)
  mesh, notes = meshio.load_user_mesh(path, _imports_cfg(), 0.1)
  assert notes == []
  assert mesh.is_watertight
  np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0, atol=1e-9)  # bbox-centred
  np.testing.assert_allclose(np.linalg.norm(mesh.extents) / 2, 0.1, rtol=1e-9)
  s = 0.1 / (np.linalg.norm(box.extents) / 2)
  np.testing.assert_allclose(mesh.volume, box.volume * s ** 3, rtol=1e-6)


@pytest.mark.parametrize("extent", ["max_extent", "diagonal"])
def test_scale_extent_modes(extent):
  mesh = meshio.normalise(_box(), 0.12, extent)
  got = mesh.extents.max() if extent == "max_extent" else np.linalg.norm(mesh.extents)
  np.testing.assert_allclose(got, 0.12, rtol=1e-9)
  with pytest.raises(ValueError, match="scale_extent"):
    meshio.normalise(_box(), 0.1, "radius")


def test_native_scale_keeps_the_files_size(tmp_path):
  box = _box((0.06, 0.06, 0.12), (0.3, 0.0, 0.05))  # metres, off-centre
  path = tmp_path / "tall.stl"
  box.export(path)
  cfg = _imports_cfg(scale_extent="native")
  mesh, _ = meshio.load_user_mesh(path, cfg, 0.15)  # the 0.15 is not used
  np.testing.assert_allclose(mesh.extents, [0.06, 0.06, 0.12], rtol=1e-6)
  np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0, atol=1e-9)
  _box((60, 60, 120)).export(tmp_path / "mm.stl")  # millimetres: still metres out
  mm, notes = meshio.load_user_mesh(tmp_path / "mm.stl", cfg, 0.15)
  np.testing.assert_allclose(mm.extents, [0.06, 0.06, 0.12], rtol=1e-6)
  assert any("millimetres" in n for n in notes)
  src = tmp_path / "src"
  src.mkdir()
  path.rename(src / "tall.stl")
  manifest = dataset.import_meshes(src, tmp_path / "out", config_overrides={
      **FAST, "imports.scale_extent": "native"})
  (o,) = dataset.load_manifest(manifest).objects
  assert o.scale_extent == "native"
  np.testing.assert_allclose(o.scale, np.linalg.norm([0.06, 0.06, 0.12]) / 2, rtol=1e-6)
  np.testing.assert_allclose(o.load_mesh().extents, [0.06, 0.06, 0.12], rtol=1e-6)


def _write_bad_files(d: pathlib.Path) -> dict[str, str]:
  """Writes one file per bad-mesh case; returns {file: expected error or note}."""
  box = trimesh.creation.box(extents=(1, 1, 1))
  v, f = box.vertices.tolist(), box.faces.tolist()
  (d / "empty.obj").write_text("# nothing here\n")
  (d / "garbage.stl").write_bytes(b"solid x\nthis is not an stl\n")
  (d / "flat.obj").write_text(_obj_text([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
                                        [[0, 1, 2], [0, 2, 3]]))
  (d / "allnan.obj").write_text(_obj_text([[np.nan] * 3] * 3, [[0, 1, 2]]))
  (d / "nan.obj").write_text(_obj_text(v + [[np.nan, 0, np.inf]], f + [[0, 1, 8]]))
  (d / "degenerate.obj").write_text(_obj_text(v + [[0.5, 0.5, 0.5]], f + [[0, 0, 1], [2, 2, 2]]))
  (d / "open.obj").write_text(_obj_text(v, f[:-1]))
  # A fin: a triangle hanging off one box edge makes that edge non-manifold.
  (d / "nonmanifold.obj").write_text(_obj_text(v + [[0, 0, 3]], f + [[0, 1, 8]]))
  mm = trimesh.creation.box(extents=(60.0, 40.0, 30.0))  # millimetres
  mm.export(d / "mm.stl")
  trimesh.creation.icosphere(subdivisions=4).export(d / "large.ply")  # 5120 faces
  return {
      "empty.obj": "empty mesh", "garbage.stl": "cannot read|empty mesh", "flat.obj": "flat mesh",
      "allnan.obj": "all vertices are NaN/inf",
      "nan.obj": "faces with NaN/inf", "degenerate.obj": "degenerate faces",
      "open.obj": "filled holes", "nonmanifold.obj": "open or non-manifold",
      "mm.stl": "millimetres", "large.ply": "decimated",
  }


REJECTED = ("empty.obj", "garbage.stl", "flat.obj", "allnan.obj")


def test_each_bad_mesh_gives_its_error_or_repair_note(tmp_path):
  expected = _write_bad_files(tmp_path)
  cfg = _imports_cfg(max_faces=2000)
  for name, text in expected.items():
    path = tmp_path / name
    if name in REJECTED:
      with pytest.raises(MeshError, match=text) as err:
        meshio.load_user_mesh(path, cfg, 0.1)
      assert err.value.path == str(path) and err.value.reason
    else:
      mesh, notes = meshio.load_user_mesh(path, cfg, 0.1)
      assert any(text in n for n in notes), (name, notes)
      assert np.all(np.isfinite(mesh.vertices))
      assert len(mesh.faces) <= 2000
      if name in ("nan.obj", "degenerate.obj", "open.obj", "mm.stl", "large.ply"):
        assert mesh.is_watertight, name
  with pytest.raises(MeshError, match="cannot close"):
    meshio.load_user_mesh(tmp_path / "nonmanifold.obj", _imports_cfg(require_watertight=True), 0.1)


def test_mm_units_convert_before_scaling(tmp_path):
  trimesh.creation.box(extents=(60.0, 40.0, 30.0)).export(tmp_path / "mm.stl")
  raw = meshio.load_mesh_file(tmp_path / "mm.stl")
  mesh, notes = meshio.repair_mesh(raw, "mm.stl", _imports_cfg())
  np.testing.assert_allclose(mesh.extents, [0.06, 0.04, 0.03], rtol=1e-9)


def test_mixed_folder_imports_good_and_names_each_bad(tmp_path):
  src = tmp_path / "src"
  (src / "sub").mkdir(parents=True)
  expected = _write_bad_files(src)
  _box().export(src / "sub" / "good.obj")
  out = tmp_path / "out"
  path = dataset.import_meshes(src, out, scale=None, seed=3,
                               config_overrides={**FAST, "imports.max_faces": 2000})
  m = dataset.load_manifest(path)
  skipped = {s["source"]: s["reason"] for s in m.skipped}
  assert set(skipped) == set(REJECTED)
  for name, reason in skipped.items():
    assert re.search(expected[name], reason), (name, reason)
  ids = {o.id for o in m.objects}
  assert "sub__good" in ids and len(ids) == len(expected) - len(REJECTED) + 1
  for o in m.objects:
    assert o.part_names == [] and o.scale in dataset.PAPER_SCALES
    assert np.all(o.face_part() == -1) and len(o.face_part()) == len(o.load_mesh().faces)
    assert o.files_ok()
  # Resume: a second run (in 2 processes) rewrites nothing and gives the same manifest.
  before = {o.id: (out / o.mesh_path).stat().st_mtime_ns for o in m.objects}
  path2 = dataset.import_meshes(src, out, scale=None, seed=3, workers=2,
                                config_overrides={**FAST, "imports.max_faces": 2000})
  assert path2.read_bytes() == path.read_bytes()
  m2 = dataset.load_manifest(path2)
  assert {o.id: (out / o.mesh_path).stat().st_mtime_ns for o in m2.objects} == before


def test_dexgraspnet_layout(tmp_path):
  code = "core-mug-8570d9a8d24cb0acbebd3c0c0c70fb03"
  d = tmp_path / "meshdata" / code / "coacd"
  d.mkdir(parents=True)
  # decomposed.obj holds overlapping convex pieces: they are unioned.
  pieces = trimesh.util.concatenate([_box((2, 2, 2), (0, 0, 0)), _box((2, 2, 2), (1, 1, 0))])
  pieces.export(d / "decomposed.obj")
  path = dataset.import_meshes(tmp_path, tmp_path / "out", scale=0.08, config_overrides=FAST)
  m = dataset.load_manifest(path)
  (o,) = m.objects
  assert o.id == code and o.category == "mug" and o.source.endswith("coacd/decomposed.obj")
  assert any("unioned 2 closed bodies" in w for w in o.warnings)
  mesh = o.load_mesh()
  assert mesh.is_watertight
  s = 0.08 / (np.linalg.norm([3, 3, 2]) / 2)
  np.testing.assert_allclose(mesh.volume, (8 + 8 - 1 * 1 * 2) * s ** 3, rtol=1e-4)
  # Its convex pieces are the collision pieces (no CoACD): two boxes of side 2 s.
  c = o.collision()
  assert o.collision_method == "source_pieces" and c["piece_nverts"].tolist()[:3] == [8, 8, 0]
  np.testing.assert_allclose(c["box_half"][:2], s, rtol=1e-5)
  manifest = json.loads(path.read_text())
  assert manifest["skipped"] == [] and manifest["kind"] == "import"


def test_cli_import(tmp_path, capsys):
  from second_grasp_jax import cli
  src = tmp_path / "src"
  src.mkdir()
  _box().export(src / "a.stl")
  (src / "b.obj").write_text("")
  rc = cli.main(["objects", "import", "--meshes", str(src), "--out", str(tmp_path / "o"),
                 "--scale", "0.1", "--set", "collision.method=hull"])
  assert rc == 0
  assert "1 meshes imported, 1 skipped" in capsys.readouterr().out
  (o,) = dataset.load_manifest(tmp_path / "o").objects
  assert o.scale == 0.1 and o.scale_extent == "half_diagonal"
