"""Hand models: structure, frames, and MJX kinematics against MuJoCo's C code."""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from second_grasp_jax import hands


@pytest.fixture(scope="module", params=hands.HAND_NAMES)
def hand(request):
  spec = hands.load(request.param)
  return spec, spec.model()


def test_unknown_hand_names_the_input():
  with pytest.raises(ValueError, match="robonaut"):
    hands.load("robonaut")


def test_structure(hand):
  spec, m = hand
  assert spec.wrist_joints == hands.WRIST_JOINTS
  assert m.nq == m.nv == m.nu == 6 + spec.n_joints
  assert spec.joint_names == tuple(m.joint(j).name for j in range(m.njnt))
  np.testing.assert_array_equal(spec.actuator_mapping, np.arange(m.nu))
  np.testing.assert_allclose(spec.ctrl_range, spec.joint_range, atol=1e-6)
  assert len(spec.fingertip_sites) == spec.n_fingers
  assert spec.finger_names[spec.thumb_index] == "thumb"
  lo, hi = spec.finger_joint_range.T
  assert np.all(spec.open_pose >= lo) and np.all(spec.open_pose <= hi)
  # No hand-hand collision: contype & conaffinity are disjoint for all hand geoms.
  assert np.all(m.geom_contype & m.geom_conaffinity == 0)
  assert np.all(m.geom_type != mujoco.mjtGeom.mjGEOM_MESH)


def test_palm_frame_is_root_frame_and_pads_face_the_palm(hand):
  spec, m = hand
  d = mujoco.MjData(m)
  d.qpos[:] = spec.default_qpos
  mujoco.mj_kinematics(m, d)
  s = m.site(spec.palm_site).id
  np.testing.assert_allclose(d.site_xpos[s], 0.0, atol=1e-6)
  np.testing.assert_allclose(d.site_xmat[s].reshape(3, 3), np.eye(3), atol=1e-6)
  for site in spec.fingertip_sites:
    tip = d.site_xpos[m.site(site).id]
    assert tip[2] > 0.0, f"{spec.name}:{site} is behind the palm"
    assert tip[0] > -0.03, f"{spec.name}:{site} points backwards"


def test_wrist_moves_palm_as_documented(hand):
  spec, m = hand
  d = mujoco.MjData(m)
  rng = np.random.default_rng(0)
  d.qpos[:] = spec.default_qpos
  d.qpos[:3] = rng.uniform(-0.2, 0.2, 3)
  d.qpos[3:6] = rng.uniform(-1.0, 1.0, 3)
  mujoco.mj_kinematics(m, d)
  a, b, c = d.qpos[3:6]
  rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
  ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
  rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
  s = m.site(spec.palm_site).id
  np.testing.assert_allclose(d.site_xpos[s], d.qpos[:3], atol=1e-9)
  np.testing.assert_allclose(d.site_xmat[s].reshape(3, 3), rx @ ry @ rz, atol=1e-9)


def test_mjx_kinematics_matches_c(hand):
  spec, m = hand
  mx = mjx.put_model(m, impl="jax")
  dx = mjx.make_data(mx)
  kin = jax.jit(lambda q: mjx.kinematics(mx, dx.replace(qpos=q)).site_xpos)
  d = mujoco.MjData(m)
  rng = np.random.default_rng(1)
  lo, hi = spec.joint_range.T
  lo, hi = np.maximum(lo, -1.0), np.minimum(hi, 1.0)
  for _ in range(3):
    q = rng.uniform(lo, hi)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(np.asarray(kin(q.astype(np.float32))), d.site_xpos,
                               atol=1e-5)
