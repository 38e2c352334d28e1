"""IK: kinematics vs MuJoCo C, Jacobians vs finite differences, DLS convergence,
zero step at a solution, joint limits, finger assignment, fallbacks, pipeline."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from second_grasp_jax import io
from second_grasp_jax.ik import assign, init, kinematics, mink_peer, pipeline, solver


@pytest.fixture(scope="module", params=["shadow", "allegro"])
def kin_fn(request):
  kin = kinematics.load_kinematics(request.param)
  return kin, jax.jit(lambda h: kinematics.points_and_jacobian(kin, h))


def _random_q(kin, rng):
  lo, hi = np.maximum(kin.lower, -1.0), np.minimum(kin.upper, 1.0)
  return rng.uniform(lo, hi)


def _c_points(kin, q):
  m = kin.model
  d = mujoco.MjData(m)
  d.qpos[:] = q
  mujoco.mj_kinematics(m, d)
  xmat = d.xmat.reshape(-1, 3, 3)[kin.point_body]
  return d.xpos[kin.point_body] + np.einsum("pij,pj->pi", xmat, kin.point_local), d


def test_fingertips_match_mj_kinematics(kin_fn):
  kin, fn = kin_fn
  rng = np.random.default_rng(0)
  for _ in range(4):
    q = _random_q(kin, rng)
    p, _ = fn(jnp.asarray(q, jnp.float32))
    ref, d = _c_points(kin, q)
    tips = d.site_xpos[[kin.model.site(s).id for s in kin.spec.fingertip_sites]]
    np.testing.assert_allclose(np.asarray(p[kin.tip_slice]), tips, atol=1e-5)
    np.testing.assert_allclose(np.asarray(p), ref, atol=1e-5)


def test_jacobian_matches_finite_differences(kin_fn):
  kin, fn = kin_fn
  rng = np.random.default_rng(1)
  q = _random_q(kin, rng)
  _, jac = fn(jnp.asarray(q, jnp.float32))
  eps = 1e-6
  fd = np.zeros((jac.shape[0], 3, kin.nq))
  for j in range(kin.nq):
    dq = np.zeros(kin.nq)
    dq[j] = eps
    fd[:, :, j] = (_c_points(kin, q + dq)[0] - _c_points(kin, q - dq)[0]) / (2 * eps)
  np.testing.assert_allclose(np.asarray(jac), fd, atol=2e-5)


def test_euler_roundtrip():
  rng = np.random.default_rng(2)
  for _ in range(5):
    ang = rng.uniform(-3, 3, 3) * np.array([1, 0.5, 1])
    r = init.matrix_from_euler_xyz(jnp.asarray(ang))
    np.testing.assert_allclose(init.matrix_from_euler_xyz(
        init.euler_xyz_from_matrix(r)), r, atol=1e-5)


# --- solver on a reachable target (Allegro: the smaller hand) -------------------

@pytest.fixture(scope="module")
def allegro_problem():
  kin = kinematics.load_kinematics("allegro")
  rng = np.random.default_rng(3)
  h_star = np.asarray(kin.spec.default_qpos, np.float64).copy()
  h_star[6:] += rng.uniform(0.1, 0.4, kin.nq - 6)
  h_star = np.clip(h_star, kin.lower + 0.05, kin.upper - 0.05)
  tips = _c_points(kin, h_star)[0][kin.tip_slice]
  f = kin.n_fingers
  n = 8
  pts = np.zeros((n, 3), np.float32)
  pts[:f] = tips
  valid = np.zeros(n, bool)
  valid[:f] = True
  masks = np.zeros((f, n), bool)
  masks[np.arange(f), np.arange(f)] = True
  params = solver.SolverParams(iterations=50)
  solve = jax.jit(lambda h0, p, m: solver.solve(kin, h0, p, jnp.zeros_like(p),
                                                jnp.asarray(valid), m, params))
  step = jax.jit(lambda h, p, m: solver.dls_step(kin, h, p, jnp.zeros_like(p),
                                                 jnp.asarray(valid), m, params)[0])
  return kin, h_star.astype(np.float32), pts, masks, solve, step


def test_reachable_target_converges_monotonically(allegro_problem):
  kin, h_star, pts, masks, solve, _ = allegro_problem
  rng = np.random.default_rng(4)
  h0 = h_star.copy()
  h0[:3] += rng.uniform(-0.01, 0.01, 3)
  h0[3:6] += rng.uniform(-0.05, 0.05, 3)
  h0[6:] += rng.uniform(-0.15, 0.15, kin.nq - 6)
  h0 = np.clip(h0, kin.lower, kin.upper)
  out = solve(h0, pts, masks)
  hist = np.asarray(out["residual_history"])
  assert hist[0] > 5e-3  # the start is really off target
  assert np.all(np.diff(hist) <= 1e-6), hist
  assert hist[-1] < 1e-3


def test_satisfied_target_gives_zero_step(allegro_problem):
  kin, h_star, pts, masks, _, step = allegro_problem
  h1 = np.asarray(step(h_star, pts, masks))
  np.testing.assert_allclose(h1, h_star, atol=2e-5)


def test_tip_offset_puts_the_pads_out_along_the_normals(allegro_problem):
  # Contact points d inside the reachable tips along random normals: with
  # tip_offset d the pads converge onto the true tips (the points moved out by
  # d n), and the targets are the points plus d n.
  kin, h_star, tips, masks, _, _ = allegro_problem
  f, d = kin.n_fingers, 0.006
  rng = np.random.default_rng(8)
  nrm = rng.normal(size=tips.shape)
  nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
  pts = (tips - d * nrm * (np.arange(len(tips)) < f)[:, None]).astype(np.float32)
  pts, nrm = jnp.asarray(pts), jnp.asarray(nrm, jnp.float32)
  y, has = solver.nearest_targets(jnp.asarray(tips[:f]), pts, masks, nrm, d)
  np.testing.assert_allclose(np.asarray(y), tips[:f], atol=1e-6)
  assert np.all(np.asarray(has))
  params = solver.SolverParams(iterations=50, tip_offset=d)
  valid = jnp.arange(len(tips)) < f
  h0 = h_star.copy()
  h0[6:] = np.clip(h0[6:] - 0.1, kin.lower[6:], kin.upper[6:])
  out = jax.jit(lambda h: solver.solve(kin, h, pts, nrm, valid, masks, params))(h0)
  got = _c_points(kin, np.asarray(out["h"], np.float64))[0][kin.tip_slice]
  assert np.max(np.linalg.norm(got - tips[:f], axis=1)) < 1e-3
  # the paper's objective (offset 0) puts the pads on the points instead
  out0 = jax.jit(lambda h: solver.solve(kin, h, pts, nrm, valid, masks,
                                        solver.SolverParams(iterations=50)))(h0)
  got0 = _c_points(kin, np.asarray(out0["h"], np.float64))[0][kin.tip_slice]
  assert np.max(np.linalg.norm(got0 - np.asarray(pts)[:f], axis=1)) < 1e-3


def test_limits_never_violated(allegro_problem):
  kin, _, pts, masks, solve, _ = allegro_problem
  rng = np.random.default_rng(5)
  far = pts + rng.normal(0, 0.3, pts.shape).astype(np.float32)  # unreachable
  h0 = rng.uniform(kin.lower, kin.upper).astype(np.float32)
  out = solve(h0, far, masks)
  h = np.asarray(out["h"])
  assert np.all(np.isfinite(h))
  assert np.all(h >= kin.lower) and np.all(h <= kin.upper)


def test_mink_peer_reaches_the_same_target(allegro_problem):
  pytest.importorskip("mink")  # bench-only peer: mink==1.3.0, daqp==0.11.0
  kin, h_star, pts, masks, _, _ = allegro_problem
  h0 = h_star.copy()
  h0[6:] = np.clip(h0[6:] - 0.1, kin.lower[6:], kin.upper[6:])
  _, res = mink_peer.solve_row(kin.model, kin.spec.fingertip_sites, h0, pts, masks,
                               iterations=30)
  assert res < 1e-3


# --- finger assignment -----------------------------------------------------------

def test_assignment_splits_thumb_and_orders_fingers():
  rng = np.random.default_rng(6)
  # A 6 cm x 3 cm patch on the plane z = 0.05 (outward normal +z).
  n = 400
  pts = np.stack([rng.uniform(-0.03, 0.03, n), rng.uniform(-0.015, 0.015, n),
                  np.full(n, 0.05)], 1).astype(np.float32)
  nrm = np.tile([0.0, 0.0, 1.0], (n, 1)).astype(np.float32)
  valid = np.ones(n, bool)
  valid[-50:] = False
  a = assign.assign_fingers(pts, nrm, valid, n_fingers=5, thumb_index=0)
  masks = np.asarray(a.masks)
  frame = np.asarray(a.frame)
  assert int(a.status) == assign.OK
  np.testing.assert_allclose(frame[:, 2], [0, 0, -1], atol=1e-5)  # palm faces in
  assert abs(frame[0, 1]) > 0.99   # knuckle line along the principal axis (x)
  assert not masks[:, ~valid].any()
  local = (pts - np.asarray(a.centroid)) @ frame
  assert np.all(local[masks[0], 0] < 0) and np.all(local[masks[1], 0] >= 0)
  centres = [local[masks[f], 1].mean() for f in range(1, 5)]
  assert np.all(np.diff(centres) > 0)
  assert masks[1:].sum() + masks[0].sum() == valid.sum()


# --- pipeline + fallbacks (one compiled batched solver) ---------------------------

@pytest.fixture(scope="module")
def pipeline_run(tmp_path_factory):
  root = tmp_path_factory.mktemp("ikrun")
  maps_dir = root / "contact"
  rng = np.random.default_rng(7)
  m, n = 5, 16
  pts = np.zeros((m, n, 3), np.float32)
  nrm = np.zeros((m, n, 3), np.float32)
  nrm[..., 2] = 1.0
  valid = np.zeros((m, n), bool)
  pts[0] = rng.uniform(-0.03, 0.03, (n, 3)) * [1, 1, 0.1] + [0, 0, 0.05]
  valid[0] = True                                   # ok
  valid[1] = False                                  # empty
  pts[2, :4] = [0.0, 0.0, 0.05]                     # single point (4 copies)
  valid[2, :4] = True
  pts[3, :, 0] = np.linspace(-0.03, 0.03, n)        # collinear
  pts[3, :, 2] = 0.05
  valid[3] = True
  pts[4] = pts[0]
  valid[4] = True
  pts[4, 3] = np.nan                                # a NaN point is dropped
  io.write_npz(maps_dir / "contact_maps.npz", points=pts, normals=nrm,
               valid=valid, object_index=np.arange(m, dtype=np.int32),
               intent_index=np.zeros(m, np.int32))
  cfg = pipeline.default_config()
  cfg.iterations = 3
  cfg.batch_size = 5
  out = pipeline.run_ik(maps_dir, "allegro", cfg=cfg)
  return out, maps_dir, cfg


def test_pipeline_outputs_and_fallbacks(pipeline_run):
  out, maps_dir, _ = pipeline_run
  assert out == maps_dir.parent / "ik" / "allegro" / "pseudo_poses.npz"
  z = io.read_npz(out)
  kin = kinematics.load_kinematics("allegro")
  m = 5
  assert z["h"].shape == (m, kin.nq) and z["theta"].shape == (m, kin.nq - 6)
  assert z["wrist_pos"].shape == (m, 3) and z["wrist_rot"].shape == (m, 3)
  assert z["fingertip_targets"].shape == (m, kin.n_fingers, 3)
  for k, v in z.items():
    assert np.all(np.isfinite(v)), k
  np.testing.assert_array_equal(
      z["status"], [assign.OK, assign.EMPTY, assign.SINGLE, assign.COLLINEAR,
                    assign.OK])
  np.testing.assert_allclose(z["h"][1], z["h0"][1])   # empty map: no step
  assert np.all(z["h"] >= kin.lower) and np.all(z["h"] <= kin.upper)
  assert z["residual"][1] == 0.0
  man = io.read_json(out.parent / "manifest.json")
  assert man["status_counts"]["empty"] == 1
  assert [r["row"] for r in man["fallback_rows"]] == [1, 2, 3]


def test_pipeline_resumes_and_cli(pipeline_run, capsys):
  out, maps_dir, cfg = pipeline_run
  mtime = out.stat().st_mtime_ns
  assert pipeline.run_ik(maps_dir, "allegro", cfg=cfg) == out
  assert out.stat().st_mtime_ns == mtime              # finished output kept
  from second_grasp_jax import cli
  rc = cli.main(["ik", "--maps", str(maps_dir), "--hand", "allegro",
                 "--set", "iterations=3", "--set", "batch_size=5"])
  assert rc == 0 and "pseudo poses" in capsys.readouterr().out
  assert cli.main(["ik", "--maps", str(maps_dir / "nope"), "--hand", "allegro"]) == 2
  assert cli.main(["ik", "--maps", str(maps_dir), "--hand", "robonaut"]) == 2


def test_sdf_grid_and_trilinear_lookup():
  import trimesh
  from second_grasp_jax.ik import metrics
  # Trilinear interpolation reproduces a linear field exactly.
  g = 6
  origin = np.array([-0.1, -0.05, 0.0], np.float32)
  spacing = np.float32(0.02)
  idx = np.stack(np.meshgrid(*[np.arange(g)] * 3, indexing="ij"), -1)
  coef = np.array([0.3, -0.7, 1.1], np.float32)
  grid = ((origin + spacing * idx) @ coef + 0.01).astype(np.float32)
  sdf = {"grid": jnp.asarray(grid), "origin": jnp.asarray(origin),
         "spacing": jnp.asarray(spacing)}
  x = np.array([-0.031, 0.013, 0.047], np.float32)
  np.testing.assert_allclose(float(solver.sdf_value(sdf, jnp.asarray(x))),
                             x @ coef + 0.01, atol=1e-6)
  # The mesh grid: negative inside, positive outside, ~distance to the surface.
  box = trimesh.creation.box(extents=[0.06, 0.06, 0.06])
  s = metrics.sdf_grid(box, resolution=16)
  lookup = {k: jnp.asarray(v) for k, v in s.items()}
  assert float(solver.sdf_value(lookup, jnp.zeros(3))) < -0.025
  assert abs(float(solver.sdf_value(lookup, jnp.array([0.05, 0.0, 0.0]))) - 0.02) < 4e-3


def test_limit_touching_target_converges_in_12_iterations():
  # A reachable pose with many finger joints exactly at a limit, started from
  # a perturbed pose: the DLS step pushes those joints past their limits.
  # Clip-after-step with a fixed lambda stalls here (the motion assigned to a
  # clipped joint is lost); the active-set step with the LM schedule does not.
  kin = kinematics.load_kinematics("allegro")
  rng = np.random.default_rng(7)
  h_star = np.asarray(kin.spec.default_qpos, np.float64).copy()
  h_star[6:] += rng.uniform(0.1, 0.4, kin.nq - 6)
  h_star = np.clip(h_star, kin.lower, kin.upper)
  at_limit = np.arange(6, kin.nq)[rng.random(kin.nq - 6) < 0.5]
  h_star[at_limit] = np.where(rng.random(len(at_limit)) < 0.5,
                              kin.lower[at_limit], kin.upper[at_limit])
  tips = jnp.asarray(_c_points(kin, h_star)[0][kin.tip_slice], jnp.float32)
  f = kin.n_fingers
  masks = jnp.eye(f, dtype=bool)
  h0 = h_star.copy()
  h0[:3] += rng.uniform(-0.01, 0.01, 3)
  h0[3:6] += rng.uniform(-0.1, 0.1, 3)
  h0[6:] += rng.uniform(-0.3, 0.3, kin.nq - 6)
  h0 = np.clip(h0, kin.lower, kin.upper).astype(np.float32)

  def final_residual(params):
    out = jax.jit(lambda h: solver.solve(kin, h, tips, jnp.zeros_like(tips),
                                         jnp.ones(f, bool), masks, params))(h0)
    h = np.asarray(out["h"])
    assert np.all(h >= kin.lower) and np.all(h <= kin.upper)
    return float(out["residual"]), np.asarray(out["residual_history"])

  res, hist = final_residual(solver.SolverParams(iterations=12))
  old, _ = final_residual(solver.SolverParams(iterations=12, limit_passes=0,
                                              adaptive_damping=False))
  assert hist[0] > 5e-3
  assert np.all(np.diff(hist) <= 1e-6), hist     # LM keeps only improvements
  assert res < 1e-5, (res, old)
  assert old > 1e-5, old          # the stall this test guards against (0.14 mm)


def test_limit_approach_tilts_downward_normals_only():
  down_and_out = jnp.array([0.6, 0.0, -0.8])
  t = np.asarray(assign.limit_approach(down_and_out, 0.3))
  np.testing.assert_allclose(t, [np.sqrt(1 - 0.09), 0.0, 0.3], atol=1e-6)  # heading kept
  np.testing.assert_allclose(np.asarray(assign.limit_approach(jnp.array([0.0, 0.0, -1.0]), 0.0)),
                             [1.0, 0.0, 0.0], atol=1e-6)  # straight down: side, along +x
  up = jnp.array([0.0, 0.6, 0.8])
  np.testing.assert_allclose(np.asarray(assign.limit_approach(up, 0.3)), up)
  np.testing.assert_allclose(np.asarray(assign.limit_approach(down_and_out, -1.0)),
                             down_and_out)


def test_a_bottom_region_is_not_approached_from_below():
  # The underside of a 6 cm disc at z = 0 (outward normal -z).
  rng = np.random.default_rng(7)
  r, phi = 0.03 * np.sqrt(rng.uniform(size=200)), rng.uniform(0, 2 * np.pi, 200)
  pts = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros(200)], 1).astype(np.float32)
  nrm = np.tile([0.0, 0.0, -1.0], (200, 1)).astype(np.float32)
  valid = np.ones(200, bool)
  for min_z, palm_up in ((-1.0, True), (0.3, False)):
    a = assign.assign_fingers(pts, nrm, valid, 5, 0, min_approach_z=min_z)
    palm_normal_z = float(np.asarray(a.frame)[2, 2])  # palm normal = -approach normal
    assert (palm_normal_z > 0.99) == palm_up, (min_z, palm_normal_z)
  kin = kinematics.load_kinematics("allegro")
  params = solver.SolverParams(iterations=3, min_approach_z=0.3)
  out = jax.jit(lambda p, n, v: solver.solve_map(kin, p, n, v, params))(pts, nrm, valid)
  assert np.all(np.isfinite(np.asarray(out["h"])))
  assert float(np.asarray(out["h0"])[2]) > 0.0  # the wrist starts above the region


def test_pipeline_config_keeps_the_solver_defaults():
  """ik.pipeline's config lists the solver's settings by value (so building a
  config imports no solver); it may differ only where it says so (min_approach_z;
  batch_size and the object-SDF keys are the stage's own)."""
  import dataclasses
  defaults = {f.name: f.default for f in dataclasses.fields(solver.SolverParams)}
  cfg = pipeline.default_config().to_dict()
  assert set(cfg) - set(defaults) == set(pipeline._NOT_SOLVER)
  assert {k for k in defaults if cfg[k] != defaults[k]} == {"min_approach_z"}


def test_finish_iterations_run_the_fingertip_objective_after_the_surface_terms():
  # A sphere's upper half as the contact map; the surface phase pulls palm and
  # phalanges onto it, the finish phase is the paper's fingertip-only LM step.
  kin = kinematics.load_kinematics("allegro", n_contact=16)
  rng = np.random.default_rng(11)
  n = rng.normal(size=(64, 3))
  n[:, 2] = np.abs(n[:, 2])
  n /= np.linalg.norm(n, axis=1, keepdims=True)
  normals = jnp.asarray(n, jnp.float32)
  points = 0.04 * normals
  valid = jnp.ones(64, bool)
  surface = dict(contact_weight=0.5, contact_points=16, keepout_weight=1.0,
                 damping=0.02, wrist_weight=1.0)
  two_phase = solver.SolverParams(iterations=12, finish_iterations=4, **surface)
  out = jax.jit(lambda p, q, v: solver.solve_map(kin, p, q, v, two_phase))(
      points, normals, valid)
  first = jax.jit(lambda p, q, v: solver.solve_map(
      kin, p, q, v, solver.SolverParams(iterations=8, **surface)))(points, normals, valid)
  finish = solver.SolverParams(iterations=4)  # fingertips only, LM, 0.05 / 0.5
  second = jax.jit(lambda h: solver.solve(kin, h, points, normals, valid,
                                          first["masks"], finish))(first["h"])
  np.testing.assert_allclose(out["h"], second["h"], atol=1e-6)
  hist = np.asarray(out["residual_history"])
  assert hist.shape == (13,)
  np.testing.assert_allclose(hist[:9], first["residual_history"], atol=1e-7)
  assert np.all(np.diff(hist[8:]) <= 1e-6), hist   # LM keeps only improvements
  assert float(out["residual"]) <= float(first["residual"])
  with pytest.raises(ValueError, match="finish_iterations"):
    solver.solve_map(kin, points, normals, valid,
                     solver.SolverParams(iterations=4, finish_iterations=5, **surface))


def test_pipeline_object_sdf_uses_each_rows_own_object(tmp_path, capsys):
  """`object_sdf`: rows get their own object's grid (object_index), the poses equal
  batched_solver_sdf on those grids, a broken mesh only loses its rows'
  surface terms (a warning names it), and a fully cached run builds no grid."""
  import trimesh
  from second_grasp_jax.ik import metrics
  from second_grasp_jax.objects import dataset
  objects_dir = tmp_path / "objects"
  dataset.make_dataset(objects_dir, 1, seed=3, categories=["mug", "bottle"],
                       config_overrides={"collision.method": "parts"})
  recs = dataset.load_manifest(objects_dir).objects
  meshes = [r.load_mesh() for r in recs]
  rng = np.random.default_rng(0)
  object_index = np.array([1, 0, 1], np.int32)   # rows out of object order
  pts, nrm = [], []
  for i in object_index:
    p, f = trimesh.sample.sample_surface(meshes[i], 32, seed=int(rng.integers(99)))
    pts.append(p)
    nrm.append(meshes[i].face_normals[f])
  maps_dir = tmp_path / "contact"
  io.write_npz(maps_dir / "contact_maps.npz", points=np.float32(pts),
               normals=np.float32(nrm), valid=np.ones((3, 32), bool),
               object_index=object_index, intent_index=np.zeros(3, np.int32))
  cfg = pipeline.default_config()
  cfg.update(iterations=6, finish_iterations=2, contact_weight=0.5,
             contact_points=16, keepout_weight=1.0, damping=0.02, wrist_weight=1.0,
             object_sdf=True, sdf_resolution=12, batch_size=3)
  with pytest.raises(ValueError, match="object_sdf needs the objects folder"):
    pipeline.run_ik(maps_dir, "allegro", cfg=cfg)
  out = pipeline.run_ik(maps_dir, "allegro", cfg=cfg, objects_dir=objects_dir)
  h = io.read_npz(out)["h"]

  grids = [metrics.sdf_grid(m, resolution=12) for m in meshes]
  args = tuple(np.stack([grids[i][k] for i in object_index])
               for k in ("grid", "origin", "spacing"))
  kin = kinematics.load_kinematics("allegro", n_contact=16)
  ref = solver.batched_solver_sdf(kin, pipeline.solver_params(cfg))(
      np.float32(pts), np.float32(nrm), np.ones((3, 32), bool), *args)
  np.testing.assert_allclose(h, np.asarray(ref["h"]), atol=1e-5)

  recs[1].path("mesh").write_text("not a mesh")   # the bottle
  grid, _, _ = pipeline.object_sdf_grids(objects_dir, object_index, 12,
                                         show_progress=False)
  assert f"object {recs[1].id}" in capsys.readouterr().err
  assert np.all(grid[[0, 2]] == 1.0)              # far outside: no surface rows
  np.testing.assert_allclose(grid[1], grids[0]["grid"])
  with pytest.raises(ValueError, match="object_index spans"):
    pipeline.object_sdf_grids(objects_dir, np.array([0, 5]), 12)

  # a resumed run whose chunks are all cached builds no SDF grid
  nq = h.shape[1]
  io.write_npz(tmp_path / "chunks" / "chunk_00000000_t.npz", h=h, h0=h,
               residual=np.zeros(3, np.float32),
               targets=np.zeros((3, 4, 3), np.float32),
               status=np.zeros(3, np.int8),
               fingertips=np.zeros((3, 4, 3), np.float32))
  def no_grids():
    raise AssertionError("SDF grids built although every chunk is cached")
  again = pipeline.solve_arrays("allegro", np.float32(pts), np.float32(nrm),
                                np.ones((3, 32), bool), cfg,
                                chunk_dir=tmp_path / "chunks", fingerprint="t",
                                show_progress=False, sdf=no_grids)
  np.testing.assert_array_equal(again["h"], h)
  assert again["theta"].shape == (3, nq - 6)
