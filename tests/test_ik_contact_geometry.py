"""IK options about how the hand meets the object: fingertip cores and the
pad-facing rows, contact maps moved onto the collision proxies, and the
clearance rows that keep the hand's geoms out of those proxies."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from second_grasp_jax import io
from second_grasp_jax.ik import kinematics, pipeline, proxy_surface, solver
from test_ik_solver import _c_points  # all tracked points by MuJoCo C (float64)


@pytest.mark.parametrize("hand", ["shadow", "allegro", "leap"])
def test_fingertip_cores_lie_depth_below_the_pads_inside_the_tip_geom(hand):
  kin = kinematics.load_kinematics(hand)
  q = np.clip(np.asarray(kin.spec.default_qpos, np.float64) + 0.2, kin.lower, kin.upper)
  p, d = _c_points(kin, q)
  tips, cores = p[kin.tip_slice], p[kin.core_slice]
  np.testing.assert_allclose(np.linalg.norm(tips - cores, axis=1), kin.tip_depth,
                             atol=1e-6)
  assert np.all(kin.tip_depth > 0.004) and np.all(kin.tip_depth < 0.02)
  # the core is inside a collision geom of the pad's body: MuJoCo's distance
  # from a tiny sphere there to that body's geoms is negative
  m = kin.model
  for f, s in enumerate(kin.spec.fingertip_sites):
    b = m.site_bodyid[m.site(s).id]
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b
             and (m.geom_contype[g] or m.geom_conaffinity[g])]
    inside = []
    for g in geoms:
      xg = d.geom_xmat[g].reshape(3, 3).T @ (cores[f] - d.geom_xpos[g])
      size = m.geom_size[g]
      if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        inside.append(np.all(np.abs(xg) <= size + 1e-6))
      else:  # sphere / capsule about its z axis
        half = size[1] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        axis = np.array([0.0, 0.0, np.clip(xg[2], -half, half)])
        inside.append(np.linalg.norm(xg - axis) <= size[0] + 1e-6)
    assert any(inside), (hand, s)


def test_pad_facing_turns_the_pads_to_face_the_surface():
  # Targets at reachable pad positions, with surface normals 40 degrees off the
  # pads' facing there: the paper's objective leaves the pads where they are
  # (the targets are met); the facing rows turn them towards the normals.
  kin = kinematics.load_kinematics("allegro")
  rng = np.random.default_rng(3)
  q = np.asarray(kin.spec.default_qpos, np.float64).copy()
  q[6:] += rng.uniform(0.1, 0.4, kin.nq - 6)
  q = np.clip(q, kin.lower + 0.05, kin.upper - 0.05)
  p, _ = _c_points(kin, q)
  f = kin.n_fingers
  facing = (p[kin.tip_slice] - p[kin.core_slice]) / kin.tip_depth[:, None]
  axis = np.cross(facing, rng.normal(size=(f, 3)))
  axis /= np.linalg.norm(axis, axis=1, keepdims=True)
  normals = -(np.cos(0.7) * facing + np.sin(0.7) * axis)   # outward, 40 deg off
  pts = jnp.asarray(p[kin.tip_slice], jnp.float32)
  nrm = jnp.asarray(normals, jnp.float32)
  masks = jnp.eye(f, dtype=bool)
  valid = jnp.ones(f, bool)

  def cos_facing(w):
    params = solver.SolverParams(iterations=50, pad_facing_weight=w)
    h = jax.jit(lambda h0: solver.solve(kin, h0, pts, nrm, valid, masks, params)["h"])(
        jnp.asarray(q, jnp.float32))
    got, _ = _c_points(kin, np.asarray(h, np.float64))
    pad = (got[kin.tip_slice] - got[kin.core_slice]) / kin.tip_depth[:, None]
    err = np.linalg.norm(got[kin.tip_slice] - p[kin.tip_slice], axis=1)
    return -np.sum(pad * normals, axis=1), err

  before, err0 = cos_facing(0.0)
  after, err1 = cos_facing(1.0)
  np.testing.assert_allclose(before, np.cos(0.7), atol=1e-3)
  assert np.all(err0 < 1e-4)
  assert np.mean(after) > 0.9 and np.all(after > before + 0.05), after
  assert np.all(err1 < 5e-3)                  # the pads stay near their targets


def _np_box_sdf(x, c, rot, h):
  q = rot.T @ (x - c)
  d = np.abs(q) - h
  return np.linalg.norm(np.maximum(d, 0)) + min(d.max(), 0.0)


def test_push_onto_boxes_moves_inside_points_out_along_their_normals():
  from scipy.spatial.transform import Rotation
  c = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.12]])
  quat_xyzw = Rotation.from_euler("z", [[0.3], [0.0]]).as_quat()
  quat = quat_xyzw[:, [3, 0, 1, 2]]
  h = np.array([[0.03, 0.03, 0.05], [0.01, 0.01, 0.02]])
  rots = Rotation.from_quat(quat_xyzw).as_matrix()
  rng = np.random.default_rng(0)
  # a cylinder of radius 0.03 inside box 0: its side points are inside the box
  phi = rng.uniform(0, 2 * np.pi, 40)
  pts = np.stack([0.03 * np.cos(phi), 0.03 * np.sin(phi), rng.uniform(0.01, 0.09, 40)], 1)
  nrm = np.stack([np.cos(phi), np.sin(phi), np.zeros(40)], 1)
  pts[0], nrm[0] = [0.2, 0.0, 0.05], [1.0, 0.0, 0.0]        # outside: unchanged
  pts[1], nrm[1] = [0.0, 0.0, 0.05], [0.0, 0.0, -1.0]       # centre, normal down
  valid = np.ones(40, bool)
  valid[2] = False
  moved, new_n, push = (np.asarray(a) for a in proxy_surface.push_onto_boxes(
      jnp.float32(pts), jnp.float32(nrm), jnp.asarray(valid), jnp.float32(c),
      jnp.float32(quat), jnp.float32(h), jnp.ones(2, jnp.float32), max_push=0.05))
  sd = np.array([min(_np_box_sdf(x, c[k], rots[k], h[k]) for k in range(2)) for x in moved])
  assert np.all(sd[valid] > -1e-5), sd           # nothing valid is left inside
  np.testing.assert_allclose(moved[[0, 2]], pts[[0, 2]], atol=1e-7)
  np.testing.assert_allclose(new_n[[0, 2]], nrm[[0, 2]], atol=1e-7)
  np.testing.assert_allclose(moved[1], [0.0, 0.0, 0.0], atol=1e-5)   # the bottom face
  np.testing.assert_allclose(new_n[1], [0.0, 0.0, -1.0], atol=1e-5)
  side = np.arange(3, 40)
  # along the normal: moved - pts is parallel to n, and the point is on the box
  offs = moved[side] - pts[side]
  np.testing.assert_allclose(np.linalg.norm(np.cross(offs, nrm[side]), axis=1), 0, atol=1e-5)
  np.testing.assert_allclose(sd[side], 0.0, atol=2e-5)
  np.testing.assert_allclose(push[side], np.linalg.norm(offs, axis=1), atol=1e-6)
  # new normals are the box faces' (unit, axis-aligned in the box frame)
  local = np.einsum("ji,nj->ni", rots[0], new_n[side])
  np.testing.assert_allclose(np.max(np.abs(local), axis=1), 1.0, atol=1e-4)

  # a normal that leaves box 0 into box 1 and stays inside for more than
  # max_push: the nearest surface point instead
  grazing = proxy_surface.push_onto_boxes(
      jnp.float32([[0.002, 0.001, 0.094]]), jnp.float32([[0.0, 0.0, 1.0]]),
      jnp.ones(1, bool), jnp.float32(c), jnp.float32(quat), jnp.float32(h),
      jnp.ones(2, jnp.float32), max_push=0.02)
  got = np.asarray(grazing[0])[0]
  assert min(_np_box_sdf(got, c[k], rots[k], h[k]) for k in range(2)) > -1e-5
  # it moved from the map point itself, by its depth (to box 0's top), not
  # from a point max_push further up inside box 1
  x0 = np.array([0.002, 0.001, 0.094])
  depth = -min(_np_box_sdf(x0, c[k], rots[k], h[k]) for k in range(2))
  np.testing.assert_allclose(np.linalg.norm(got - x0), depth, atol=1e-4)


def test_pipeline_proxy_surface_moves_the_maps_of_each_rows_object(tmp_path, capsys):
  from second_grasp_jax.objects import dataset
  objects_dir = tmp_path / "objects"
  dataset.make_dataset(objects_dir, 1, seed=3, categories=["mug", "bottle"],
                       config_overrides={"collision.method": "parts"})
  recs = dataset.load_manifest(objects_dir).objects
  rng = np.random.default_rng(0)
  object_index = np.array([1, 0, 1], np.int32)
  pts, nrm = [], []
  for i in object_index:
    mesh = recs[i].load_mesh()
    p, f = mesh.sample(32, return_index=True, seed=int(rng.integers(99)))
    pts.append(p)
    nrm.append(mesh.face_normals[f])
  pts, nrm = np.float32(pts), np.float32(nrm)
  maps_dir = tmp_path / "contact"
  io.write_npz(maps_dir / "contact_maps.npz", points=pts, normals=nrm,
               valid=np.ones((3, 32), bool), object_index=object_index,
               intent_index=np.zeros(3, np.int32))
  cfg = pipeline.default_config()
  cfg.update(iterations=4, proxy_surface=True, batch_size=3)
  with pytest.raises(ValueError, match="proxy_surface needs the objects folder"):
    pipeline.run_ik(maps_dir, "allegro", cfg=cfg)
  out = pipeline.run_ik(maps_dir, "allegro", cfg=cfg, objects_dir=objects_dir)
  man = io.read_json(out.parent / "manifest.json")
  assert man["proxy_surface"]["moved_over_2mm_pct"] > 0
  moved, new_n, stats = proxy_surface.proxy_surface_maps(
      objects_dir, object_index, pts, nrm, np.ones((3, 32), bool), show_progress=False)
  assert stats == man["proxy_surface"]
  # rows 0 and 2 are the same object's maps, moved onto that object's boxes
  col = [recs[i].collision() for i in object_index]
  from scipy.spatial.transform import Rotation
  for r in range(3):
    ok = np.all(col[r]["box_half"] > 0, axis=1)
    rots = Rotation.from_quat(col[r]["box_quat"][ok][:, [1, 2, 3, 0]]).as_matrix()
    sd = [min(_np_box_sdf(x, cc, rr, hh) for cc, rr, hh in
              zip(col[r]["box_center"][ok], rots, col[r]["box_half"][ok])) for x in moved[r]]
    # where boxes overlap, a point may stay a fraction of a millimetre inside
    assert np.min(sd) > -1e-3 and np.mean(np.asarray(sd) > -1e-5) > 0.9, (r, np.min(sd))
  ref = pipeline.solve_arrays("allegro", moved, new_n, np.ones((3, 32), bool), cfg,
                              show_progress=False)
  np.testing.assert_allclose(io.read_npz(out)["h"], ref["h"], atol=1e-6)
  # off, the option is not in the fingerprint config; on, it is
  assert "proxy_surface" not in pipeline.fingerprint_config(pipeline.default_config())
  assert pipeline.fingerprint_config(cfg)["proxy_surface"] is True
  # an object whose collision arrays are unreadable keeps its maps
  recs[1].path("collision").write_text("not an npz")
  kept, _, _ = proxy_surface.proxy_surface_maps(
      objects_dir, object_index, pts, nrm, np.ones((3, 32), bool), show_progress=False)
  assert f"object {recs[1].id}" in capsys.readouterr().err
  np.testing.assert_array_equal(kept[[0, 2]], pts[[0, 2]])
  np.testing.assert_allclose(kept[1], moved[1], atol=1e-7)

  # clearance: the proxies are the distance field, the manifest says how deep
  # the hand is in them, and the poses are solve_arrays' with those boxes
  recs[1].path("collision").unlink()
  dataset.make_dataset(objects_dir, 1, seed=3, categories=["mug", "bottle"],
                       config_overrides={"collision.method": "parts"})
  assert proxy_surface.load_boxes(objects_dir, object_index, show_progress=False)[4].all()
  cfg.update(clearance_weight=1.0, proxy_surface=False)
  both = pipeline.default_config()
  both.update(clearance_weight=1.0, object_sdf=True)
  with pytest.raises(ValueError, match="set object_sdf=false"):
    pipeline.run_ik(maps_dir, "allegro", cfg=both, objects_dir=objects_dir)
  out = pipeline.run_ik(maps_dir, "allegro", cfg=cfg, objects_dir=objects_dir,
                        out_dir=tmp_path / "ik_clear")
  man = io.read_json(out.parent / "manifest.json")
  boxes = proxy_surface.load_boxes(objects_dir, object_index, show_progress=False)[:4]
  ref = pipeline.solve_arrays("allegro", pts, nrm, np.ones((3, 32), bool), cfg,
                              show_progress=False, sdf=boxes, field="boxes")
  np.testing.assert_allclose(io.read_npz(out)["h"], ref["h"], atol=1e-6)
  assert man["clearance"] == pipeline.hand_depth_stats("allegro", ref["h"], boxes)
  # in chunks of 2 (a padded last chunk) the figures are the same
  chunked = pipeline.hand_depth_stats("allegro", ref["h"], boxes, batch_size=2)
  for k, v in man["clearance"].items():
    np.testing.assert_allclose(chunked[k], v, atol=1e-4)
  for key in ("clearance_weight", "clearance_slack"):
    bad = pipeline.default_config()
    bad[key] = -0.1
    with pytest.raises(ValueError, match=f"ik.{key}=-0.1: must be >= 0"):
      pipeline.run_ik(maps_dir, "allegro", cfg=bad, objects_dir=objects_dir)
  with pytest.raises(ValueError, match="needs the objects' proxy boxes"):
    pipeline.solve_arrays("allegro", pts, nrm, np.ones((3, 32), bool), cfg,
                          show_progress=False)
  # the fingerprint drops the option and its slack while off
  off = pipeline.fingerprint_config(pipeline.default_config())
  assert "clearance_weight" not in off and "clearance_slack" not in off
  assert pipeline.fingerprint_config(cfg)["clearance_slack"] == 0.001


@pytest.mark.parametrize("hand", ["shadow", "allegro", "leap"])
def test_geom_cores_fill_the_collision_geoms(hand):
  """Every core sphere lies inside its own geom (MuJoCo C frames), and every
  surface sample of a geom is near one of its spheres. (MJX puts tracked points
  where MuJoCo does: test_ik_solver.test_fingertips_match_mj_kinematics.)"""
  kin = kinematics.load_kinematics(hand, clearance=True)
  m = kin.model
  q = np.clip(np.asarray(kin.spec.default_qpos, np.float64) + 0.15, kin.lower, kin.upper)
  p, d = _c_points(kin, q)
  cores, radius = p[kin.clearance_slice], kin.clearance_radius
  _, _, _, geom_of = kinematics.geom_cores(m)
  geoms = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
  assert sorted(set(geom_of)) == geoms
  for g in geoms:
    mine = np.flatnonzero(geom_of == g)
    size, t = m.geom_size[g], m.geom_type[g]
    local = (cores[mine] - d.geom_xpos[g]) @ d.geom_xmat[g].reshape(3, 3)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
      # on the mid-plane across the thinnest side, each sphere inside the box
      r = size.min()
      k = int(np.argmin(size))
      np.testing.assert_allclose(local[:, k], 0.0, atol=1e-6)
      np.testing.assert_allclose(radius[mine], r, rtol=1e-6)
      assert np.all(np.abs(local) + r <= size + 1e-6), (hand, g)
      step = max(r, 0.01) / 2                  # the grid's half spacing, at most
      bound = np.sqrt(2 * max(step, r) ** 2 + r ** 2) - r
    else:  # sphere / capsule: the spheres are its radius, on its axis
      half = size[1] if t == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
      np.testing.assert_allclose(local[:, :2], 0.0, atol=1e-6)
      assert np.all(np.abs(local[:, 2]) <= half + 1e-6), (hand, g)
      np.testing.assert_allclose(radius[mine], size[0], rtol=1e-6)
      bound = np.sqrt(size[0] ** 2 + (size[0] / 2) ** 2) - size[0] if half else 0.0
    # every surface point of the geom is within `bound` of some sphere (the
    # spacing's gaps; a box's rounded corners)
    u = np.random.default_rng(g).normal(size=(64, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
      surf = np.clip(u * 10, -1, 1) * size
    else:
      surf = size[0] * u + np.outer(np.sign(u[:, 2]), [0.0, 0.0, half])
    world = d.geom_xpos[g] + surf @ d.geom_xmat[g].reshape(3, 3).T
    gap = np.min(np.linalg.norm(world[:, None] - cores[mine][None], axis=-1)
                 - radius[mine][None], axis=1)
    assert np.all(gap <= bound + 1e-6), (hand, g, gap.max(), bound)


def test_clearance_rows_pull_the_hand_out_of_the_boxes():
  """Map points on two opposite faces of a box pull Allegro's fingers through
  it; the clearance rows trade fingertip residual for depth, and the depth
  matches float64 NumPy on MuJoCo C's points."""
  kin = kinematics.load_kinematics("allegro", clearance=True)
  rng = np.random.default_rng(0)
  n = 48
  face = np.stack([np.full(n, 0.03), rng.uniform(-0.03, 0.03, n),
                   rng.uniform(-0.05, 0.05, n)], 1)
  pts = np.concatenate([face, face * [-1, 1, 1]]).astype(np.float32)
  nrm = np.zeros_like(pts)
  nrm[:n, 0], nrm[n:, 0] = 1.0, -1.0
  valid = np.ones(2 * n, bool)
  half = np.array([[0.03, 0.03, 0.06]], np.float32)
  boxes = (np.zeros((1, 1, 3), np.float32), np.float32([[[1.0, 0, 0, 0]]]),
           half[None], np.ones((1, 1), np.float32))

  def depth_and_residual(weight):
    params = solver.SolverParams(clearance_weight=weight, min_approach_z=0.3)
    out = solver.batched_solver_boxes(kin, params)(pts[None], nrm[None], valid[None],
                                                   *boxes)
    h = np.asarray(out["h"])
    got = pipeline.hand_depth_stats("allegro", h, boxes)["median_depth_mm"]
    c, _ = _c_points(kin, h[0].astype(np.float64))
    ref = max(0.0, max(-(_np_box_sdf(x, np.zeros(3), np.eye(3), half[0]) - r)
                       for x, r in zip(c[kin.clearance_slice], kin.clearance_radius)))
    np.testing.assert_allclose(got, 1000 * ref, atol=0.02)
    return ref, float(out["residual"][0])

  # an object without proxies reads "far outside": no clearance rows
  none = {"box_center": jnp.zeros((2, 3)), "box_quat": jnp.tile(jnp.float32([1, 0, 0, 0]), (2, 1)),
          "box_half": jnp.zeros((2, 3)), "box_valid": jnp.zeros(2)}
  phi, grad = jax.value_and_grad(lambda x: solver.field_value(none, x))(jnp.zeros(3))
  assert float(phi) == 1.0 and np.all(np.asarray(grad) == 0.0)

  # an empty map keeps h0 with clearance on, even where h0 is in the box
  params = solver.SolverParams(clearance_weight=3.0, min_approach_z=0.3)
  empty = solver.batched_solver_boxes(kin, params)(pts[None], nrm[None],
                                                   np.zeros((1, 2 * n), bool), *boxes)
  np.testing.assert_array_equal(np.asarray(empty["h"]), np.asarray(empty["h0"]))
  # ... and with the keep-out rows reading the boxes too (a box holding the
  # whole hand, so that the palm's row is active)
  params = solver.SolverParams(clearance_weight=3.0, keepout_weight=1.0, min_approach_z=0.3)
  big = boxes[:2] + (np.full((1, 1, 3), 0.3, np.float32),) + boxes[3:]
  empty = solver.batched_solver_boxes(kin, params)(pts[None], nrm[None],
                                                   np.zeros((1, 2 * n), bool), *big)
  np.testing.assert_array_equal(np.asarray(empty["h"]), np.asarray(empty["h0"]))

  deep, res0 = depth_and_residual(0.0)
  clear, res1 = depth_and_residual(3.0)
  assert pipeline.hand_depth_stats("allegro", np.zeros((0, kin.nq)), boxes) == \
      {"rows_over_5mm_pct": 0.0, "median_depth_mm": 0.0}
  assert deep > 0.01 and res0 < 1e-3          # the paper's objective: pads met
  assert clear < 0.5 * deep, (clear, deep)
  assert res1 > res0 and res1 < 0.03
