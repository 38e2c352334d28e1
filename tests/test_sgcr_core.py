"""SGCR steps against float64 NumPy references on small synthetic scenes."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from second_grasp_jax.contact import camera, render, sgcr, volume

RES = 40  # render resolution: tiny, so compile and reference loops stay fast


def _render(mesh):
  cfg = render.default_config()
  cfg.width = cfg.height = RES
  return render.render_views(mesh, None, cfg)


def _two_boxes():
  a = trimesh.creation.box((0.04, 0.04, 0.04))
  b = trimesh.creation.box((0.04, 0.04, 0.04))
  a.apply_translation((-0.035, 0, 0))
  b.apply_translation((0.035, 0, 0))
  return trimesh.util.concatenate([a, b])


def _l_shape():
  # Two overlapping closed boxes (not a boolean union): also tests the
  # per-body occupancy of volume.py.
  a = trimesh.creation.box((0.08, 0.02, 0.02))
  b = trimesh.creation.box((0.02, 0.02, 0.08))
  a.apply_translation((0.03, 0, -0.03))
  b.apply_translation((-0.0, 0, 0.0))
  return trimesh.util.concatenate([a, b])


@pytest.fixture(scope="module")
def scene():
  mesh = trimesh.creation.capsule(height=0.06, radius=0.025, count=[16, 16])
  views = _render(mesh)
  rng = np.random.default_rng(0)
  # A synthetic "proposal": the upper half of the object in every view, with one
  # view's mask shifted (an inconsistent prediction) and random confidences.
  pts = np.stack([camera.backproject_np(views["depth"][i], views["K"][i],
                                        views["cam_to_world"][i]) for i in range(4)])
  mask = views["mask"] & (pts[..., 2] > 0.0)
  mask[3] = np.roll(mask[3], 6, axis=1) & views["mask"][3]
  conf = rng.uniform(0.5, 1.0, 4).astype(np.float32)
  box_area = (mask.sum((1, 2)) * rng.uniform(1.1, 2.0, 4)).astype(np.float32)
  vol = volume.build_volume(mesh, 24, 2)
  return dict(mesh=mesh, views=views, mask=mask, conf=conf, box_area=box_area, vol=vol)


def _inputs(scene, mask=None):
  v = scene["views"]
  normals = sgcr.pixel_normals(jnp.asarray(v["face_index"]),
                               jnp.asarray(scene["mesh"].face_normals), v["depth"],
                               v["K"], v["cam_to_world"])
  return sgcr.SgcrInputs(
      mask=jnp.asarray(scene["mask"] if mask is None else mask),
      confidence=jnp.asarray(scene["conf"]), box_area=jnp.asarray(scene["box_area"]),
      depth=jnp.asarray(v["depth"]), K=jnp.asarray(v["K"]),
      world_to_cam=jnp.asarray(v["world_to_cam"]),
      cam_to_world=jnp.asarray(v["cam_to_world"]), normals=normals,
      volume=volume.Volume(*map(jnp.asarray, scene["vol"])))


def _support_np(mask, depth, K, w2c, c2w, tau):
  """float64 loop reference of cross_view_support."""
  n, h, w = mask.shape
  out = np.zeros((n, n, h, w), bool)
  for i in range(n):
    pts = camera.backproject_np(depth[i].astype(np.float64), K[i].astype(np.float64),
                                c2w[i].astype(np.float64))
    for j in range(n):
      uv, z = camera.project_np(pts, K[j].astype(np.float64), w2c[j].astype(np.float64))
      pix = np.round(uv).astype(int)
      inside = (pix[..., 0] >= 0) & (pix[..., 0] < w) & (pix[..., 1] >= 0) & (
          pix[..., 1] < h)
      pu, pv = np.clip(pix[..., 0], 0, w - 1), np.clip(pix[..., 1], 0, h - 1)
      d_j = np.where(inside, depth[j][pv, pu], 0.0)
      m_j = inside & mask[j][pv, pu]
      out[i, j] = (mask[i] & (depth[i] > 0) & inside & (z > 0) & (d_j > 0) &
                   (np.abs(d_j - z) < tau) & m_j)
  return out


def test_calibrate_confidence_matches_numpy():
  rng = np.random.default_rng(1)
  mask = rng.random((3, 4, 8, 8)) < 0.3
  conf = rng.random((3, 4))
  box = rng.uniform(10, 60, (3, 4))
  box[0, 1] = 0.0  # no box in that view
  got = sgcr.calibrate_confidence(jnp.asarray(conf, jnp.float32), jnp.asarray(mask),
                                  jnp.asarray(box, jnp.float32), 0.25, 0.1)
  rho = mask.sum((2, 3)) / np.where(box > 0, box, 1)
  want = conf / (1 + np.exp(-(rho - 0.25) / 0.1))
  want[0, 1] = 0.0
  np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-6)
  s0 = sgcr.initial_scores(got, jnp.asarray(mask))
  np.testing.assert_allclose(np.asarray(s0), want[..., None, None] * mask, rtol=1e-5,
                             atol=1e-6)


def test_cross_view_support_matches_numpy(scene):
  v, tau = scene["views"], 0.003
  got = np.asarray(sgcr.cross_view_support(
      jnp.asarray(scene["mask"]), v["depth"], v["K"], v["world_to_cam"],
      v["cam_to_world"], tau))
  want = _support_np(scene["mask"], v["depth"], v["K"], v["world_to_cam"],
                     v["cam_to_world"], tau)
  # float32 vs float64 may round a pixel differently right at a half-pixel or at
  # |delta| = tau; allow a handful of such pixels, and require real support.
  assert want[0, 2].sum() > 20 and want[2, 0].sum() > 20
  assert (got != want).sum() <= max(3, 0.01 * want.sum())
  # Only the neighbour pairs: the same values there, False elsewhere.
  nbr = sgcr.params_from_config().neighbours
  only = np.asarray(sgcr.cross_view_support(
      jnp.asarray(scene["mask"]), v["depth"], v["K"], v["world_to_cam"],
      v["cam_to_world"], tau, nbr))
  np.testing.assert_array_equal(only, got & (np.asarray(nbr) > 0)[:, :, None, None])
  # A view supports itself on its whole valid mask.
  for i in range(4):
    np.testing.assert_array_equal(got[i, i], scene["mask"][i] & (v["depth"][i] > 0))


def test_refine_and_normalise_match_numpy():
  rng = np.random.default_rng(2)
  s0 = rng.random((4, 6, 5)) * (rng.random((4, 6, 5)) < 0.5)
  support = rng.random((4, 4, 6, 5)) < 0.4
  cbar = rng.random(4)
  nbr = sgcr.neighbour_matrix(camera.VIEW_NAMES, "adjacent")
  got = sgcr.refine_semantic(jnp.asarray(s0, jnp.float32), jnp.asarray(support),
                             jnp.asarray(cbar, jnp.float32), jnp.asarray(nbr), 0.5)
  want = s0.copy()
  for i in range(4):
    for j in camera.VIEW_NEIGHBOURS[i]:
      want[i] += 0.5 * cbar[j] * support[i, j]
  np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(np.asarray(sgcr.normalize_scores(got)), want / want.max(),
                             rtol=1e-5, atol=1e-6)
  assert float(sgcr.normalize_scores(jnp.zeros((2, 3, 3))).sum()) == 0.0


def test_neighbour_matrix():
  adj = sgcr.neighbour_matrix(camera.VIEW_NAMES, "adjacent")
  for i, nbs in camera.VIEW_NEIGHBOURS.items():
    assert sorted(np.flatnonzero(adj[i])) == sorted(nbs)
  np.testing.assert_array_equal(sgcr.neighbour_matrix(camera.VIEW_NAMES, "all"),
                                1 - np.eye(4))
  with pytest.raises(ValueError, match="neighbours"):
    sgcr.neighbour_matrix(camera.VIEW_NAMES, "nearest")


def test_select_seeds_matches_numpy_and_ignores_padding():
  rng = np.random.default_rng(3)
  scores = rng.random(50).astype(np.float32)
  valid = rng.random(50) < 0.7
  idx, ok = sgcr.select_seeds(jnp.asarray(scores), jnp.asarray(valid), 0.1)
  n_valid = valid.sum()
  k = int(np.ceil(0.1 * n_valid))
  want = np.argsort(-np.where(valid, scores, -np.inf), kind="stable")[:k]
  assert int(ok.sum()) == k and len(idx) == 5
  assert set(np.asarray(idx)[np.asarray(ok)]) == set(want)
  # Padding with invalid entries changes nothing.
  idx2, ok2 = sgcr.select_seeds(jnp.asarray(np.r_[scores, np.ones(30, np.float32)]),
                                jnp.asarray(np.r_[valid, np.zeros(30, bool)]), 0.1)
  assert set(np.asarray(idx2)[np.asarray(ok2)]) == set(want)


def test_volume_agrees_with_trimesh_contains():
  mesh = _l_shape()
  vol = volume.build_volume(mesh, 40, 3)
  rng = np.random.default_rng(4)
  pts = rng.uniform(mesh.bounds[0] - 0.01, mesh.bounds[1] + 0.01, (4000, 3))
  truth = np.zeros(len(pts), bool)
  for body in mesh.split(only_watertight=False):
    truth |= body.contains(pts)
  sdf = np.asarray(volume.sdf_lookup(vol, jnp.asarray(pts, jnp.float32)))
  np.testing.assert_allclose(sdf, volume.sdf_lookup_np(vol, pts), atol=1e-6)
  # Exact distance to the surface: the grid is the object dilated by up to
  # sqrt(3)/2 voxel (surface voxels count as occupied), so only points within
  # ~1.4 voxels of the surface may disagree.
  dist = np.min([np.abs(trimesh.proximity.signed_distance(b, pts))
                 for b in mesh.split(only_watertight=False)], axis=0)
  far = dist > 1.5 * float(vol.spacing)
  assert far.sum() > 2000
  np.testing.assert_array_equal(sdf[far] <= 0, truth[far])
  # The grid's distances are close to the true ones.
  assert np.median(np.abs(np.abs(sdf[far]) - dist[far])) < float(vol.spacing)
  # Points on the surface are inside.
  surf, _ = trimesh.sample.sample_surface(mesh, 500, seed=1)
  assert np.all(np.asarray(volume.sdf_lookup(vol, jnp.asarray(surf, jnp.float32))) <= 0)


def test_volume_keeps_thin_parts():
  plate = trimesh.creation.box((0.2, 0.05, 0.002))  # far thinner than a voxel
  vol = volume.build_volume(plate, 32, 2)
  assert float(vol.spacing) > 0.003
  pts = np.array([[0.05, 0.0, 0.0], [-0.08, 0.01, 0.0005], [0.0, 0.0, 0.02]])
  np.testing.assert_array_equal(
      np.asarray(volume.sdf_lookup(vol, jnp.asarray(pts, jnp.float32))) <= 0,
      [True, True, False])


def _convex_np(points, valid, seeds, seed_valid, vol, m, tol):
  lam = np.arange(1, m + 1) / (m + 1)
  keep = np.zeros(len(points), bool)
  for n, q in enumerate(points):
    if not valid[n]:
      continue
    for s, ok in zip(seeds, seed_valid):
      seg = q[None] * (1 - lam[:, None]) + s[None] * lam[:, None]
      if ok and np.all(volume.sdf_lookup_np(vol, seg) <= tol):
        keep[n] = True
        break
  return keep


def test_convex_pairs_two_separated_boxes():
  mesh = _two_boxes()
  vol = volume.build_volume(mesh, 40, 3)
  pts, _ = trimesh.sample.sample_surface(mesh, 200, seed=5)
  pts = pts.astype(np.float32)
  on_a = pts[:, 0] < 0
  seeds = pts[on_a][:6]
  tol = 0.25 * float(vol.spacing)
  valid = np.ones(len(pts), bool)
  valid[-10:] = False  # padding
  got = np.asarray(sgcr.convex_pair_keep(
      jnp.asarray(pts), jnp.asarray(valid), jnp.asarray(seeds),
      jnp.ones(6, bool), volume.Volume(*map(jnp.asarray, vol)), 12, tol, 4))
  # Known answer: every surface point of box A pairs with a seed on A (a box is
  # convex), none of box B does, padding never does.
  np.testing.assert_array_equal(got, on_a & valid)
  want = _convex_np(pts, valid, seeds, np.ones(6, bool), vol, 12, tol)
  np.testing.assert_array_equal(got, want)
  # Invalid (padded) seeds change nothing.
  got2 = sgcr.convex_pair_keep(
      jnp.asarray(pts), jnp.asarray(valid),
      jnp.asarray(np.r_[seeds, pts[~on_a][:5]]), jnp.asarray(np.r_[np.ones(6, bool),
                                                                   np.zeros(5, bool)]),
      volume.Volume(*map(jnp.asarray, vol)), 12, tol, 4)
  np.testing.assert_array_equal(np.asarray(got2), got)


def test_convex_pairs_l_shape():
  mesh = _l_shape()
  vol = volume.build_volume(mesh, 48, 3)
  tol = 0.25 * float(vol.spacing)
  # A seed at the tip of the horizontal arm's top face; candidates on the same face
  # (convex pair: the segment runs along the face), on the vertical arm's top
  # (segment crosses the concave corner outside) and on the vertical arm's
  # right face above the joint (outside).
  seed = np.array([[0.065, 0.0, -0.02]], np.float32)
  cand = np.array([[0.03, 0.0, -0.02], [0.015, 0.005, -0.02], [0.0, 0.0, 0.04],
                   [0.01, 0.0, 0.02]], np.float32)
  got = np.asarray(sgcr.convex_pair_keep(
      jnp.asarray(cand), jnp.ones(4, bool), jnp.asarray(seed), jnp.ones(1, bool),
      volume.Volume(*map(jnp.asarray, vol)), 16, tol, 8))
  np.testing.assert_array_equal(got, [True, True, False, False])


def test_normals_from_depth_match_face_normals(scene):
  mesh = trimesh.creation.box((0.05, 0.04, 0.03))
  v = _render(mesh)
  got = np.asarray(jax.vmap(sgcr.normals_from_depth)(v["depth"], v["K"],
                                                      v["cam_to_world"]))
  want = np.asarray(mesh.face_normals)[np.maximum(v["face_index"], 0)]
  ok = v["mask"] & (np.linalg.norm(got, axis=-1) > 0)
  assert ok.sum() > 0.9 * v["mask"].sum()
  cos = (got * want).sum(-1)[ok]
  assert np.median(cos) > 0.99 and np.mean(cos > 0.9) > 0.9


@pytest.fixture(scope="module")
def params():
  cfg = sgcr.default_config()
  cfg.num_points = 128
  cfg.tau = 0.003
  cfg.seed_component, cfg.pair_max_distance = "all", 1.0  # the main text's form
  return sgcr.params_from_config(cfg)


def test_sgcr_end_to_end_matches_steps(scene, params):
  inp = _inputs(scene)
  out = sgcr.sgcr(inp, jax.random.key(0), params)
  v = scene["views"]
  # Recompute the normalised scores with the NumPy reference of each step.
  mask = scene["mask"] & (v["depth"] > 0)
  rho = mask.sum((1, 2)) / scene["box_area"]
  cbar = scene["conf"] / (1 + np.exp(-(rho - 0.25) / 0.1))
  support = _support_np(mask, v["depth"], v["K"], v["world_to_cam"],
                        v["cam_to_world"], 0.003)
  s = cbar[:, None, None] * mask
  nbr = np.asarray(params.neighbours)
  s = s + 0.5 * np.einsum("ij,ijhw->ihw", nbr * cbar[None], support)
  s = np.where(mask, s, 0) / s.max()
  valid = np.asarray(out.valid_raw)
  src = np.asarray(out.source_pixel)[valid]
  assert valid.sum() == 128 and np.all(mask.reshape(-1)[src])
  close = np.isclose(np.asarray(out.scores_semantic)[valid], s.reshape(-1)[src],
                     atol=1e-4)
  assert close.mean() > 0.97
  # Points are the lifted pixels and lie on the surface.
  d = np.abs(trimesh.proximity.signed_distance(scene["mesh"], np.asarray(out.points)))
  assert d.max() < 1e-4
  # Seeds: top 10 % of the valid points by score, kept.
  seed = np.asarray(out.seed)
  assert seed.sum() == 13 and np.all(np.asarray(out.valid)[seed])
  sc = np.asarray(out.scores_semantic)
  assert sc[seed].min() >= np.sort(sc[valid])[::-1][12] - 1e-6
  # Capsule: convex, so every valid point is kept.
  np.testing.assert_array_equal(np.asarray(out.valid), valid)


def test_sgcr_jit_vmap_match_unbatched(scene, params):
  inp = _inputs(scene)
  keys = jax.random.split(jax.random.key(7), 2)
  other = inp._replace(mask=jnp.asarray(scene["views"]["mask"]))
  batch = jax.tree.map(lambda a, b: jnp.stack([a, b]), inp, other)
  got = sgcr.sgcr_batch(batch, keys, params)
  for b, single in enumerate((inp, other)):
    want = sgcr.sgcr(single, keys[b], params)
    for name, x, y in zip(want._fields, got, want):
      np.testing.assert_allclose(np.asarray(x[b]), np.asarray(y), atol=1e-5,
                                 err_msg=name)
  manual = jax.vmap(functools.partial(sgcr.sgcr, params=params))(batch, keys)
  np.testing.assert_allclose(np.asarray(manual.scores), np.asarray(got.scores),
                             atol=1e-6)


def test_sgcr_padding_of_points_changes_nothing(scene):
  # 40 mask pixels only: with N = 64 or 96 (random subsampling) every pixel is
  # taken, and per pixel the results agree.
  v = scene["views"]
  mask = np.zeros_like(scene["mask"])
  rows, cols = np.nonzero(v["mask"][0])
  mask[0, rows[:40], cols[:40]] = True
  results = []
  for n in (64, 96):
    cfg = sgcr.default_config()
    cfg.num_points, cfg.subsample = n, "random"
    out = sgcr.sgcr(_inputs(scene, mask), jax.random.key(0),
                    sgcr.params_from_config(cfg))
    ok = np.asarray(out.valid_raw)
    assert ok.sum() == 40 and not np.asarray(out.valid)[~ok].any()
    order = np.argsort(np.asarray(out.source_pixel)[ok])
    results.append({k: np.asarray(getattr(out, k))[ok][order]
                    for k in ("source_pixel", "scores", "valid", "seed", "points")})
  for k in results[0]:
    np.testing.assert_allclose(results[0][k], results[1][k], atol=1e-6, err_msg=k)
  assert results[0]["seed"].sum() == 4


def test_sgcr_bad_inputs_raise(scene, params):
  inp = _inputs(scene)
  with pytest.raises(ValueError, match="confidence"):
    sgcr.sgcr(inp._replace(confidence=jnp.ones(3)), jax.random.key(0), params)
  cfg = sgcr.default_config()
  cfg.seed_fraction = 0.0
  with pytest.raises(ValueError, match="seed_fraction"):
    sgcr.params_from_config(cfg)


def test_largest_component_matches_scipy():
  from scipy.sparse import csgraph
  from scipy.spatial import distance_matrix
  rng = np.random.default_rng(8)
  pts = np.concatenate([rng.normal(0, 0.01, (12, 3)), rng.normal(0.2, 0.01, (20, 3)),
                        rng.normal(-0.3, 0.01, (5, 3))]).astype(np.float32)
  valid = rng.random(len(pts)) < 0.9
  weights = rng.random(len(pts)).astype(np.float32)
  weights[32:] = 5.0  # the small cluster carries the largest total weight
  r = 0.04
  got = np.asarray(sgcr.largest_component(jnp.asarray(pts), jnp.asarray(valid),
                                          jnp.asarray(weights), r))
  adj = (distance_matrix(pts, pts) <= r) & valid[:, None] & valid[None]
  _, labels = csgraph.connected_components(adj, directed=False)
  totals = {l: weights[(labels == l) & valid].sum() for l in set(labels[valid])}
  best = max(totals, key=totals.get)
  np.testing.assert_array_equal(got, (labels == best) & valid)
  assert got[32:].any() and not got[:32].any()


def test_convex_pairs_max_distance(scene):
  mesh = trimesh.creation.box((0.1, 0.02, 0.02))
  vol = volume.Volume(*map(jnp.asarray, volume.build_volume(mesh, 32, 2)))
  pts = np.array([[-0.05, 0, 0.01], [-0.03, 0, 0.01], [0.0, 0, 0.01],
                  [0.05, 0, 0.01]], np.float32)
  seed = pts[:1]
  keep = sgcr.convex_pair_keep(jnp.asarray(pts), jnp.ones(4, bool), jnp.asarray(seed),
                               jnp.ones(1, bool), vol, 8, 0.0, 4, 0.04)
  np.testing.assert_array_equal(np.asarray(keep), [True, True, False, False])


def test_sgcr_appendix_seed_component_is_compact(scene):
  cfg = sgcr.default_config()
  cfg.num_points = 128
  cfg.seed_component, cfg.pair_max_distance = "largest", 0.3
  out = sgcr.sgcr(_inputs(scene), jax.random.key(0), sgcr.params_from_config(cfg))
  valid, keep, seed = (np.asarray(out.valid_raw), np.asarray(out.valid),
                       np.asarray(out.seed))
  pts = np.asarray(out.points)
  assert 0 < seed.sum() <= 13 and np.all(keep[seed]) and np.all(valid[keep])
  # Every kept point lies within pair_max_distance of a seed.
  size = np.linalg.norm(pts[valid].max(0) - pts[valid].min(0))
  d = np.linalg.norm(pts[keep][:, None] - pts[seed][None], axis=-1).min(1)
  assert d.max() <= cfg.pair_max_distance * size + 1e-5
