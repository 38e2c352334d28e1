"""Camera rig and pixel <-> 3D maths: NumPy reference vs JAX, analytic sphere."""

import jax
import numpy as np
import pytest

from second_grasp_jax.contact import camera

SIZE = 48
CENTER = np.array([0.01, -0.02, 0.05])
RADIUS = 0.08


@pytest.fixture(scope="module")
def rig():
  return camera.fixed_views(CENTER, RADIUS, SIZE, SIZE, fov_deg=40.0,
                            elevation_deg=20.0, margin=1.1)


def _sphere_depth(rig, i):
  """Analytic depth of the bounding sphere itself in view i (float64)."""
  K = rig.K[i].astype(np.float64)
  c2w = rig.cam_to_world[i].astype(np.float64)
  v, u = np.mgrid[0:SIZE, 0:SIZE]
  rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1],
                       np.ones_like(u, float)], -1)  # z = 1 rays
  d = rays_cam @ c2w[:3, :3].T
  o = c2w[:3, 3] - CENTER
  a = (d * d).sum(-1)
  b = 2 * (d @ o)
  c = o @ o - RADIUS ** 2
  disc = b * b - 4 * a * c
  t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
  return np.where(disc > 0, t, 0.0)  # t along a z=1 ray is the camera z


def test_rig_is_rigid_and_looks_at_centre(rig):
  assert rig.K.shape == (4, 3, 3) and rig.cam_to_world.shape == (4, 4, 4)
  for i in range(4):
    R = rig.cam_to_world[i, :3, :3].astype(np.float64)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    assert np.linalg.det(R) > 0
    np.testing.assert_allclose(rig.world_to_cam[i] @ rig.cam_to_world[i], np.eye(4),
                               atol=1e-5)
    uv, z = camera.project_np(CENTER[None], rig.K[i], rig.world_to_cam[i])
    np.testing.assert_allclose(uv[0], [(SIZE - 1) / 2] * 2, atol=1e-3)
    assert z[0] > RADIUS
    # Image "up" (-y of the camera) points up in the world.
    assert -R[2, 1] > 0.5


def test_views_look_from_their_named_sides(rig):
  eyes = rig.cam_to_world[:, :3, 3] - CENTER
  assert eyes[0, 1] < 0 and eyes[1, 1] > 0 and eyes[2, 0] < 0 and eyes[3, 0] > 0
  assert np.all(eyes[:, 2] > 0)  # elevated


def test_sphere_fills_image_with_margin(rig):
  depth = _sphere_depth(rig, 0)
  rows = np.where((depth > 0).any(1))[0]
  span = rows.max() - rows.min() + 1
  assert SIZE / 1.1 - 3 <= span <= SIZE


def test_backproject_roundtrip_numpy_and_jax(rig):
  depth = _sphere_depth(rig, 1)
  pts = camera.backproject_np(depth, rig.K[1].astype(np.float64),
                              rig.cam_to_world[1].astype(np.float64))
  on = depth > 0
  dist = np.linalg.norm(pts[on] - CENTER, axis=-1)
  np.testing.assert_allclose(dist, RADIUS, atol=1e-4)
  uv, z = camera.project_np(pts, rig.K[1], rig.world_to_cam[1])
  v, u = np.mgrid[0:SIZE, 0:SIZE]
  np.testing.assert_allclose(uv[on], np.stack([u, v], -1)[on], atol=1e-3)
  np.testing.assert_allclose(z[on], depth[on], rtol=1e-5)
  pts_j = np.asarray(camera.backproject(depth.astype(np.float32), rig.K[1],
                                        rig.cam_to_world[1]))
  np.testing.assert_allclose(pts_j, pts, atol=1e-5)
  uv_j, z_j = camera.project(pts_j, rig.K[1], rig.world_to_cam[1])
  np.testing.assert_allclose(np.asarray(uv_j)[on], uv[on], atol=2e-3)
  np.testing.assert_allclose(np.asarray(z_j), z, atol=1e-5)


def test_reprojection_agrees_with_depth_between_neighbours(rig):
  depths = [_sphere_depth(rig, i) for i in range(4)]
  i, j = 0, 3  # front -> right share a quarter of the sphere
  v, u = np.nonzero(depths[i] > 0)
  uv_i = np.stack([u, v], -1).astype(np.float64)
  args = (uv_i, depths[i], rig.K[i].astype(np.float64),
          rig.cam_to_world[i].astype(np.float64), rig.K[j].astype(np.float64),
          rig.world_to_cam[j].astype(np.float64), depths[j])
  uv_j, z_j, delta, valid = camera.reproject_np(*args)
  pts = camera.backproject_pixels_np(uv_i, depths[i][v, u], *args[2:4])
  cam_j = rig.cam_to_world[j, :3, 3].astype(np.float64)
  # A sphere point is seen from camera j iff its normal faces the camera.
  normal = (pts - CENTER) / RADIUS
  to_cam = (cam_j - pts) / np.linalg.norm(cam_j - pts, axis=-1, keepdims=True)
  facing = (normal * to_cam).sum(-1)
  both = valid & (facing > 0.5)  # well seen by j: depth slope below ~1.7
  assert both.sum() > 50
  # Nearest-pixel depth differs by at most half a pixel of depth slope.
  pix = 2 * RADIUS * 1.1 / SIZE
  assert np.max(delta[both]) < 1.5 * pix
  assert np.median(delta[both]) < 0.5 * pix
  # Points hidden from view j never pass a tight consistency test.
  hidden = valid & (facing < -0.2)
  if hidden.any():
    assert np.mean(delta[hidden] < 0.2 * pix) < 0.05
  # JAX version agrees.
  f32 = [np.asarray(a, np.float32) for a in args]
  out = camera.reproject(*f32)
  np.testing.assert_array_equal(np.asarray(out[3]), valid)
  np.testing.assert_allclose(np.asarray(out[1]), z_j, atol=1e-5)
  np.testing.assert_allclose(np.asarray(out[2])[valid], delta[valid], atol=1e-4)


def test_jax_functions_vmap_over_views(rig):
  depth = np.stack([_sphere_depth(rig, i) for i in range(4)]).astype(np.float32)
  pts = jax.vmap(camera.backproject)(depth, rig.K, rig.cam_to_world)
  assert pts.shape == (4, SIZE, SIZE, 3)
  ref = camera.backproject_np(depth[2], rig.K[2], rig.cam_to_world[2])
  np.testing.assert_allclose(np.asarray(pts[2]), ref, atol=1e-5)


def test_bad_inputs_raise_value_error():
  with pytest.raises(ValueError, match="radius"):
    camera.fixed_views(np.zeros(3), 0.0)
  with pytest.raises(ValueError, match="fov_deg"):
    camera.intrinsics(10, 10, 0.0)
  with pytest.raises(ValueError, match="margin"):
    camera.fixed_views(np.zeros(3), 1.0, margin=0.5)
