"""Collision geometry: vertex cap, box proxies, quaternions, mass and inertia."""

import mujoco
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from second_grasp_jax.objects import categories as cats
from second_grasp_jax.objects import collision as coll
from second_grasp_jax.objects import dataset


@pytest.fixture(scope="module")
def cfg():
  return dataset.default_config()


def test_matrix_to_quat_matches_mujoco():
  half_turns = [Rotation.from_rotvec(np.pi * np.array(a) / np.linalg.norm(a)).as_matrix()
                for a in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, -1, 0], [1, 2, -3])]
  for rot in list(Rotation.random(20, random_state=0).as_matrix()) + half_turns:
    ref = np.zeros(4)
    mujoco.mju_mat2Quat(ref, rot.reshape(-1))
    got = coll.matrix_to_quat(rot)
    # q and -q are the same rotation (w = 0 leaves the sign free).
    assert min(np.abs(got - ref).max(), np.abs(got + ref).max()) < 1e-9, (got, ref)
    assert got[0] >= 0


def test_cap_vertices_shrinks_only():
  sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)  # 642 vertices
  capped = coll.cap_vertices(sphere.vertices, 64)
  assert 4 <= len(capped) <= 64
  assert np.all(sphere.convex_hull.contains(capped * 0.999))  # inside the original hull
  small = coll.cap_vertices(trimesh.creation.box().vertices, 64)
  assert len(small) == 8


def test_oriented_box_of_a_rotated_box():
  rot = Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_matrix()
  half = np.array([0.05, 0.02, 0.01])
  corners = (np.array(list(np.ndindex(2, 2, 2))) * 2 - 1) * half
  points = corners @ rot.T + [0.1, 0.2, -0.3]
  c, q, h = coll.oriented_box(points)
  np.testing.assert_allclose(np.sort(h), np.sort(half), atol=1e-6)
  np.testing.assert_allclose(c, [0.1, 0.2, -0.3], atol=1e-6)
  r = np.zeros(9)
  mujoco.mju_quat2Mat(r, q)
  local = (points - c) @ r.reshape(3, 3)  # object -> box frame
  np.testing.assert_allclose(np.abs(local), np.broadcast_to(h, local.shape), atol=1e-6)


def test_box_mass_and_inertia_match_trimesh_and_analytic(cfg):
  ext = np.array([0.1, 0.06, 0.04])
  box = trimesh.creation.box(extents=ext)
  box.apply_translation([0.01, -0.02, 0.03])
  props = coll.mass_properties(box, 500.0, 0.0, 10.0)
  m = 500.0 * np.prod(ext)
  np.testing.assert_allclose(props["mass"], m, rtol=1e-6)
  np.testing.assert_allclose(props["com"], [0.01, -0.02, 0.03], atol=1e-7)
  analytic = m / 12 * np.diag([ext[1] ** 2 + ext[2] ** 2, ext[0] ** 2 + ext[2] ** 2,
                               ext[0] ** 2 + ext[1] ** 2])
  np.testing.assert_allclose(props["inertia"], analytic, rtol=1e-5, atol=1e-12)
  box.density = 500.0
  np.testing.assert_allclose(props["inertia"], box.moment_inertia, rtol=1e-5, atol=1e-12)
  # The mass clamp changes the density: inertia / mass stays the same.
  clamped = coll.mass_properties(box, 500.0, 1.0, 10.0)
  np.testing.assert_allclose(clamped["mass"], 1.0)
  np.testing.assert_allclose(clamped["inertia"] / clamped["mass"], analytic / m, rtol=1e-5,
                             atol=1e-12)


def _check_arrays(arrays, cfg):
  p, v = cfg.collision.max_pieces, cfg.collision.max_piece_verts
  assert arrays["piece_verts"].shape == (p, v, 3) and arrays["piece_nverts"].shape == (p,)
  assert arrays["box_center"].shape == (p, 3) and arrays["box_quat"].shape == (p, 4)
  assert arrays["box_half"].shape == (p, 3) and arrays["inertia"].shape == (3, 3)
  n = arrays["piece_nverts"]
  assert n.max() <= v and n[0] > 0
  np.testing.assert_allclose(np.linalg.norm(arrays["box_quat"], axis=1), 1, atol=1e-6)
  for i in np.flatnonzero(n):
    verts = arrays["piece_verts"][i, :n[i]].astype(np.float64)
    assert np.all(arrays["piece_verts"][i, n[i]:] == 0)
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, arrays["box_quat"][i].astype(np.float64))
    local = (verts - arrays["box_center"][i]) @ r.reshape(3, 3)
    assert np.all(np.abs(local) <= arrays["box_half"][i] + 1e-5)  # the box holds its piece
  assert np.all(np.linalg.eigvalsh(arrays["inertia"]) > 0)


def test_coacd_collision_respects_caps_and_caches(cfg, tmp_path, monkeypatch):
  lm, _ = cats.generate("mug", 0)
  mesh = lm.to_trimesh()
  arrays, method = coll.build_collision(mesh, lm.face_part, cfg.collision, cfg.mass,
                                        cache_dir=tmp_path, name="mug")
  assert method == "coacd" and (arrays["piece_nverts"] > 0).sum() >= 2
  _check_arrays(arrays, cfg)
  np.testing.assert_allclose(arrays["mass"], 500.0 * mesh.volume, rtol=1e-5)
  np.testing.assert_allclose(arrays["com"], mesh.center_mass, atol=1e-6)

  def broken(*_):
    raise RuntimeError("boom")

  monkeypatch.setattr(coll, "_coacd_pieces", broken)
  cached, method = coll.build_collision(mesh, lm.face_part, cfg.collision, cfg.mass,
                                        cache_dir=tmp_path, name="mug")
  assert method == "coacd"  # from the cache: CoACD was not run
  for k in arrays:
    np.testing.assert_array_equal(cached[k], arrays[k])
  fallback, method = coll.build_collision(mesh, lm.face_part, cfg.collision, cfg.mass,
                                          cache_dir=None, name="mug")
  assert method == "parts" and (fallback["piece_nverts"] > 0).sum() == 3
  _check_arrays(fallback, cfg)


def test_more_pieces_than_cap_merge_neighbours_first(cfg):
  # 11 unit cubes on a line; pairs (0, 1), (4, 5), (7, 8) nearly touch.
  gaps = [0.001 if i in (0, 4, 7) else 0.05 for i in range(10)]
  x0 = np.concatenate([[0.0], np.cumsum(np.array(gaps) + 0.01)])
  corners = np.array(list(np.ndindex(2, 2, 2)), float) * 0.01
  pieces = [corners + [x, 0, 0] for x in x0]
  merged = coll._merge_extra(pieces, 8)
  spans = sorted((round(p[:, 0].min(), 4), round(p[:, 0].max(), 4)) for p in merged)
  groups = [[0, 1], [2], [3], [4, 5], [6], [7, 8], [9], [10]]
  expected = sorted((round(x0[g[0]], 4), round(x0[g[-1]] + 0.01, 4)) for g in groups)
  assert spans == expected
  with pytest.raises(ValueError, match="collision.method"):
    coll.convex_pieces(trimesh.creation.box(), None,
                       dataset.apply_overrides(cfg, {"collision.method": "vhacd"}).collision)


def test_flat_piece_gets_a_minimum_box(cfg):
  square = np.array([[0, 0, 0], [0.02, 0, 0], [0.02, 0.02, 0], [0, 0.02, 0]], float)
  mesh = trimesh.creation.box(extents=(0.02, 0.02, 0.01))
  arrays, method = coll.build_collision(mesh, None, cfg.collision, cfg.mass,
                                        pieces=[square])
  assert method == "source_pieces"
  assert arrays["box_half"][0].min() == pytest.approx(cfg.collision.min_box_half)
  np.testing.assert_allclose(np.sort(arrays["box_half"][0])[1:], 0.01, atol=1e-7)


def test_mass_properties_match_mujoco_exact_mesh_inertia(cfg):
  lm, _ = cats.generate("hammer", 3)  # non-convex, off-centre COM
  mesh = lm.to_trimesh()
  props = coll.mass_properties(mesh, 500.0, 0.0, 10.0)
  verts = " ".join(f"{x:.9g}" for x in mesh.vertices.reshape(-1))
  faces = " ".join(str(i) for i in mesh.faces.reshape(-1))
  xml = f"""<mujoco><asset><mesh name="m" vertex="{verts}" face="{faces}" inertia="exact"/>
    </asset><worldbody><body><freejoint/><geom type="mesh" mesh="m" density="500"/></body>
    </worldbody></mujoco>"""
  model = mujoco.MjModel.from_xml_string(xml)
  np.testing.assert_allclose(model.body_mass[1], props["mass"], rtol=1e-4)
  np.testing.assert_allclose(model.body_ipos[1], props["com"], atol=1e-6)
  np.testing.assert_allclose(np.sort(model.body_inertia[1]),
                             np.linalg.eigvalsh(props["inertia"].astype(np.float64)), rtol=1e-3)
