"""Coverage metrics (ik/metrics.py) against direct NumPy/trimesh answers."""

import warnings

import numpy as np
import trimesh

from second_grasp_jax.ik import kinematics, metrics


def test_coverage_counts_points_by_signed_distance_and_table():
  box = trimesh.creation.box((0.1, 0.1, 0.1))  # faces at +-0.05, floor z = -0.05
  on_top = np.stack([np.linspace(-0.04, 0.04, 10), np.zeros(10), np.full(10, 0.052)], 1)
  far = np.tile([0.0, 0.0, 0.2], (6, 1))
  deep = np.tile([0.0, 0.0, 0.0], (2, 1))       # 5 cm inside
  under = np.tile([0.0, 0.0, -0.08], (2, 1))    # below the floor, outside
  got = metrics.coverage(box, np.concatenate([on_top, far, deep, under]))
  n = 20
  assert np.isclose(got["cov2"], 100 * 10 / n) and np.isclose(got["cov5"], 100 * 10 / n)
  assert np.isclose(got["inside"], 100 * 2 / n)
  assert np.isclose(got["below_table"], 100 * 2 / n)


def test_coverage_batch_is_the_same_in_a_process_pool():
  meshes = [trimesh.creation.box((0.06, 0.06, 0.1)), trimesh.creation.icosphere(radius=0.04),
            trimesh.creation.cylinder(0.03, 0.1)] * 2
  kin = kinematics.load_kinematics("allegro")
  h = np.tile(np.asarray(kin.spec.default_qpos, np.float32), (len(meshes), 1))
  h[:, 2] += np.linspace(-0.08, 0.08, len(meshes))
  serial = metrics.coverage_batch("allegro", meshes, h, n_surface=256, workers=1)
  # The serial pass built the meshes' spatial indices; the pool must still agree.
  with warnings.catch_warnings():
    warnings.simplefilter("error")  # the serial fallback warns: fail instead
    pooled = metrics.coverage_batch("allegro", meshes, h, n_surface=256, workers=2)
  assert serial["per_row"] == pooled["per_row"]
  assert 0.0 < serial["cov5"] < 100.0
