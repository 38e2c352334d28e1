"""Initial hand pose h0 = (w0, phi0, theta0) for one contact map.

The palm faces the contact region from outside the object:
- orientation: the palm frame (x finger direction, y knuckle line, z palm normal)
  is the assignment's grasp frame: the palm normal points along -n (into the
  object, n = outward mean normal of the region), the fingers run along the
  second principal direction a2 and the knuckle line along the principal axis a1;
- position: the open hand's mean fingertip (palm frame, open pose) is placed over
  the region centroid c, `standoff` metres outside the surface along n:
  w0 = c + n * (standoff + t_z) - x * t_x - y * t_y, where t = mean open-pose
  fingertip in the palm frame;
- joints: theta0 = the hand's open pose.
Wrist angles are the intrinsic X-Y-Z angles of the palm frame (the hands'
convention, R = Rx(a) Ry(b) Rz(c)).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from second_grasp_jax.ik import assign as assign_lib
from second_grasp_jax.ik import kinematics as kin_lib


def euler_xyz_from_matrix(rot: jax.Array) -> jax.Array:
  """Angles (a, b, c) with rot = Rx(a) Ry(b) Rz(c), for a (3, 3) rotation.

  At the gimbal lock (|b| = pi/2) the split between a and c is arbitrary: c = 0.
  """
  sb = jnp.clip(rot[0, 2], -1.0, 1.0)
  b = jnp.arcsin(sb)
  locked = jnp.abs(sb) > 1.0 - 1e-6
  a = jnp.where(locked, jnp.arctan2(rot[2, 1], rot[1, 1]),
                jnp.arctan2(-rot[1, 2], rot[2, 2]))
  c = jnp.where(locked, 0.0, jnp.arctan2(-rot[0, 1], rot[0, 0]))
  return jnp.stack([a, b, c])


def matrix_from_euler_xyz(angles: jax.Array) -> jax.Array:
  """(3, 3) Rx(a) Ry(b) Rz(c) from (3,) angles."""
  a, b, c = angles[0], angles[1], angles[2]
  ca, sa, cb, sb, cc, sc = (jnp.cos(a), jnp.sin(a), jnp.cos(b), jnp.sin(b),
                            jnp.cos(c), jnp.sin(c))
  one, zero = jnp.ones_like(a), jnp.zeros_like(a)
  rx = jnp.array([[one, zero, zero], [zero, ca, -sa], [zero, sa, ca]])
  ry = jnp.array([[cb, zero, sb], [zero, one, zero], [-sb, zero, cb]])
  rz = jnp.array([[cc, -sc, zero], [sc, cc, zero], [zero, zero, one]])
  return rx @ ry @ rz


def open_fingertips_palm_frame(kin: kin_lib.HandKinematics) -> np.ndarray:
  """(F, 3) fingertip pad positions in the palm frame at the open pose.

  Computed with MuJoCo's C kinematics (plain NumPy, safe to call while tracing);
  at zero wrist the palm frame is the world frame.
  """
  m = kin.model
  d = mujoco.MjData(m)
  d.qpos[:] = kin.spec.default_qpos
  mujoco.mj_kinematics(m, d)
  ids = [m.site(s).id for s in kin.spec.fingertip_sites]
  return d.site_xpos[ids].astype(np.float32)


def initial_pose(kin: kin_lib.HandKinematics, a: assign_lib.Assignment,
                 standoff: float = 0.01) -> jax.Array:
  """h0 (nq,) for one assignment (see the module docstring).

  Args:
    kin: the hand tables.
    a: the contact map's finger assignment.
    standoff: fingertip clearance above the surface along the normal (m).

  Returns:
    (nq,) the initial hand configuration, inside the joint limits.
  """
  tips = jnp.asarray(open_fingertips_palm_frame(kin))
  t = jnp.mean(tips, axis=0)
  frame = a.frame
  pos = a.centroid + a.normal * (standoff + t[2]) - frame[:, 0] * t[0] \
      - frame[:, 1] * t[1]
  angles = euler_xyz_from_matrix(frame)
  h = jnp.concatenate([pos, angles, jnp.asarray(kin.spec.open_pose)])
  return jnp.clip(h, kin.lower, kin.upper)
