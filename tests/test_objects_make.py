"""Procedural objects: watertight, fully labelled, real-sized, deterministic, resumable."""

import numpy as np
import pytest

from second_grasp_jax.objects import categories as cats
from second_grasp_jax.objects import dataset

FAST = {"collision.method": "parts"}


@pytest.mark.parametrize("category", cats.CATEGORIES)
def test_every_category_is_watertight_and_labelled(category):
  for seed in range(4):
    lm, params = cats.generate(category, seed)
    mesh = lm.to_trimesh()
    assert mesh.is_watertight and mesh.is_winding_consistent, (category, seed)
    assert mesh.volume > 0 and len(mesh.split(only_watertight=False)) == 1
    assert lm.part_names == list(cats.PART_NAMES[category])
    assert lm.face_part.shape == (len(mesh.faces),) and lm.face_part.dtype == np.int32
    counts = np.bincount(lm.face_part, minlength=len(lm.part_names))
    assert lm.face_part.min() >= 0 and np.all(counts > 0), (category, seed, counts)
    # Real-world size (metres) and centred on the bounding-box centre.
    assert 0.04 < mesh.extents.max() < 0.45, (category, mesh.extents)
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0, atol=1e-6)
    assert params


def test_instances_vary_and_repeat():
  a, _ = cats.generate("mug", 1)
  b, _ = cats.generate("mug", 1)
  c, _ = cats.generate("mug", 2)
  np.testing.assert_array_equal(a.vertices, b.vertices)
  np.testing.assert_array_equal(a.face_part, b.face_part)
  assert a.vertices.shape != c.vertices.shape or not np.allclose(a.vertices, c.vertices)


def test_fixed_category_split():
  assert set(cats.SEEN_CATEGORIES).isdisjoint(cats.UNSEEN_CATEGORIES)
  assert len(cats.CATEGORIES) >= 12
  assert 0.6 <= len(cats.SEEN_CATEGORIES) / len(cats.CATEGORIES) <= 0.7
  with pytest.raises(ValueError, match="unknown category 'chair'"):
    cats.generate("chair", 0)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
  out = tmp_path_factory.mktemp("objs")
  path = dataset.make_dataset(out, 3, seed=7, categories=["mug", "hammer", "kettle"],
                              config_overrides=FAST)
  return path


def test_manifest_records_and_splits(small_dataset):
  m = dataset.load_manifest(small_dataset.parent)
  assert [o.id for o in m.objects] == [f"{c}_{i:04d}" for c in ("mug", "hammer", "kettle")
                                       for i in range(3)]
  splits = {o.id: o.split for o in m.objects}
  assert [splits[f"mug_{i:04d}"] for i in range(3)] == ["train", "train", "test_seen"]
  assert {splits[f"kettle_{i:04d}"] for i in range(3)} == {"test_unseen"}
  assert m.info["counts"] == {"train": 4, "test_seen": 2, "test_unseen": 3}
  for o in m.objects:
    assert o.files_ok() and o.part_names == list(cats.PART_NAMES[o.category])
    lm, _ = cats.generate(o.category, o.seed)
    mesh = o.load_mesh()  # face order survives the PLY round trip
    np.testing.assert_allclose(mesh.vertices[mesh.faces], lm.vertices[lm.faces], atol=1e-12)
    np.testing.assert_array_equal(o.face_part(), lm.face_part)
    assert o.mass > 0 and set(o.collision()) >= {"mass", "box_half", "piece_verts"}


def test_same_seed_same_bytes_and_resume(small_dataset, tmp_path):
  path = dataset.make_dataset(tmp_path, 3, seed=7, categories=["mug", "hammer", "kettle"],
                              config_overrides=FAST)
  assert path.read_bytes() == small_dataset.read_bytes()  # hashes of every file agree
  other = dataset.make_dataset(tmp_path / "b", 3, seed=8, categories=["mug"],
                               config_overrides=FAST)
  h7 = {o.id: o.hashes["mesh"] for o in dataset.load_manifest(path).objects}
  h8 = {o.id: o.hashes["mesh"] for o in dataset.load_manifest(other).objects}
  assert all(h7[k] != h8[k] for k in h8)
  # Resume: untouched objects are skipped; a corrupted file is rebuilt.
  mug = tmp_path / "mug_0000"
  stamp = (tmp_path / "hammer_0001" / "mesh.ply").stat().st_mtime_ns
  (mug / "face_part.npy").write_bytes(b"corrupt")
  again = dataset.make_dataset(tmp_path, 3, seed=7, categories=["mug", "hammer", "kettle"],
                               config_overrides=FAST)
  assert again.read_bytes() == small_dataset.read_bytes()
  assert (tmp_path / "hammer_0001" / "mesh.ply").stat().st_mtime_ns == stamp


def test_coacd_dataset_is_deterministic_for_any_worker_count(tmp_path):
  kw = dict(n_per_category=1, seed=0, categories=["hammer", "box"])
  a = dataset.make_dataset(tmp_path / "a", **kw)
  b = dataset.make_dataset(tmp_path / "b", **kw, workers=2)
  assert a.read_bytes() == b.read_bytes()
  m = dataset.load_manifest(a)
  assert {o.collision_method for o in m.objects} == {"coacd"}


def test_bad_arguments():
  with pytest.raises(ValueError, match="n_per_category"):
    dataset.make_dataset("/tmp/unused", 0)
  with pytest.raises(ValueError, match="unknown categories"):
    dataset.make_dataset("/tmp/unused", 1, categories=["mug", "sofa"])
  with pytest.raises(ValueError, match="unknown config key"):
    dataset.make_dataset("/tmp/unused", 1, config_overrides={"collision.nope": 1})


def test_cli_make(tmp_path, capsys):
  from second_grasp_jax import cli
  rc = cli.main(["objects", "make", "--out", str(tmp_path), "--n-per-category", "1",
                 "--categories", "can,knife", "--set", "collision.method=hull"])
  assert rc == 0
  assert "2 objects" in capsys.readouterr().out
  assert len(dataset.load_manifest(tmp_path).objects) == 2


def test_failed_draw_is_redrawn_deterministically(tmp_path, monkeypatch):
  real = cats.generate
  first = dataset.instance_seed(0, "can", 0)

  def flaky(category, seed):
    if seed == first:
      raise cats.S.ShapeError("union has 2 disconnected bodies")
    return real(category, seed)

  monkeypatch.setattr(cats, "generate", flaky)
  m = dataset.load_manifest(dataset.make_dataset(tmp_path, 1, categories=["can"],
                                                 config_overrides={"collision.method": "hull"}))
  (o,) = m.objects
  assert o.seed == dataset.instance_seed(first, "can", 1) and m.skipped == []


def test_assemble_rejects_disconnected_parts_and_drops_specks():
  S = cats.S
  with pytest.raises(S.ShapeError, match="disconnected"):
    S.assemble([("a", S.box([0.01] * 3)), ("b", S.box([0.01] * 3, [0.05, 0, 0]))], ["a", "b"])
  # This draw leaves a round-off speck beside the solid on x86-64: it is dropped.
  lm, _ = cats.generate("knife", 90106)
  mesh = lm.to_trimesh()
  assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
  assert set(np.unique(lm.face_part)) == {0, 1}
