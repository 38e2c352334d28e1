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


def _frustum_on_block(taper: float = 0.5) -> np.ndarray:
  """Vertices of a 10 x 10 x 10 cm block with a 10 cm frustum on top whose top
  face is `taper` of the block's width: one convex piece whose box is loose."""
  lo = np.array([[x, y, 0.0] for x in (-0.05, 0.05) for y in (-0.05, 0.05)])
  mid = lo + [0, 0, 0.1]
  top = np.array([[x * taper, y * taper, 0.2] for x, y, _ in lo])
  return np.concatenate([lo, mid, top])


def test_clip_convex_halves_a_cube_exactly():
  cube = trimesh.creation.box(extents=(0.1, 0.2, 0.3)).vertices
  below, above = coll.clip_convex(cube, np.array([0.0, 0.0, 1.0]), 0.05)
  for part, (zlo, zhi) in ((below, (-0.15, 0.05)), (above, (0.05, 0.15))):
    assert np.isclose(part[:, 2].min(), zlo) and np.isclose(part[:, 2].max(), zhi)
    assert np.isclose(trimesh.convex.convex_hull(part).volume, 0.1 * 0.2 * (zhi - zlo))


def test_best_box_cut_finds_the_taper_and_a_cylinder_has_none():
  saved, below, above = coll.best_box_cut(_frustum_on_block())
  whole = 0.1 * 0.1 * 0.2
  # Reference: a horizontal cut at height c in the frustum (c >= 0.1 m) leaves
  # boxes 0.1 x 0.1 x c and w(c)^2 x (0.2 - c), w shrinking from 0.1 to 0.05 m.
  c = np.linspace(0.1, 0.2, 2001)
  width = 0.1 - 0.05 * (c - 0.1) / 0.1
  best_saving = whole - np.min(0.01 * c + width ** 2 * (0.2 - c))
  cut_height = c[np.argmin(0.01 * c + width ** 2 * (0.2 - c))]
  assert 0.95 * best_saving <= saved <= best_saving + 1e-9
  assert abs(min(below[:, 2].max(), above[:, 2].max()) - cut_height) < 0.0125  # one grid step
  # Halves cover the piece: every vertex is in one of them.
  both = np.concatenate([below, above])
  assert all(np.min(np.linalg.norm(both - v, axis=1)) < 1e-9 for v in _frustum_on_block())
  cylinder = trimesh.creation.cylinder(radius=0.04, height=0.2, sections=32).vertices
  saved, _, _ = coll.best_box_cut(cylinder)
  # A chord cut off a round prism saves a little (a half-radius cut: 3.4 % of
  # its box, analytically), under the 5 % a split needs.
  assert 0 < saved < 0.05 * 0.08 * 0.08 * 0.2


def test_split_loose_pieces_respects_gain_and_budget():
  block = [_frustum_on_block()]
  assert len(coll.split_loose_pieces(block, 8, 0.0)) == 1  # off
  assert len(coll.split_loose_pieces(block, 1, 0.05)) == 1  # no room
  split = coll.split_loose_pieces(block, 8, 0.05)
  assert 2 <= len(split) <= 8
  vol = lambda ps: sum(float(np.prod(2 * coll.oriented_box(p)[2])) for p in ps)
  assert vol(split) < 0.9 * vol(block)
  # Each accepted cut saved >= 5 %: fewer cuts with a higher bar.
  assert len(coll.split_loose_pieces(block, 8, 0.3)) <= len(split)
  cylinder = [trimesh.creation.cylinder(radius=0.04, height=0.2, sections=32).vertices]
  assert len(coll.split_loose_pieces(cylinder, 8, 0.05)) == 1


def test_build_collision_splits_only_when_asked(cfg):
  mesh = trimesh.convex.convex_hull(_frustum_on_block(0.3))
  off, _ = coll.build_collision(mesh, None, dict_cfg(cfg, method="hull"), cfg.mass)
  on, _ = coll.build_collision(mesh, None, dict_cfg(cfg, method="hull", split_min_gain=0.05),
                               cfg.mass)
  assert (off["piece_nverts"] > 0).sum() == 1
  assert 2 <= (on["piece_nverts"] > 0).sum() <= cfg.collision.max_pieces
  box_vol = lambda a: float(np.prod(2 * a["box_half"][a["piece_nverts"] > 0], axis=1).sum())
  assert box_vol(on) < 0.9 * box_vol(off)
  assert on["mass"] == off["mass"]  # mass comes from the mesh, not the pieces


def test_split_setting_off_leaves_record_and_cache_keys_alone(cfg):
  from second_grasp_jax.config import apply_overrides
  on = apply_overrides(cfg, {"collision.split_min_gain": 0.05})
  assert "split_min_gain" not in dataset._collision_key(cfg)  # pylint: disable=protected-access
  assert dataset._collision_key(on)["split_min_gain"] == 0.05  # pylint: disable=protected-access
  mesh = trimesh.creation.box()
  assert coll._cache_key(mesh, cfg.collision) == coll._cache_key(mesh, on.collision)  # pylint: disable=protected-access


def dict_cfg(cfg, **collision):
  from second_grasp_jax.config import apply_overrides
  return apply_overrides(cfg, {f"collision.{k}": v for k, v in collision.items()}).collision
